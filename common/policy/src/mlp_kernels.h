#pragma once

// The policy network's kernels, one copy per compute level (gps/base/compute_level.h), behind a
// plain-pointer interface. Each copy is one translation unit, mlp_kernels_<level>.cc, compiled for
// its level; it includes mlp_kernels_impl.h with the Eigen namespace renamed to gps_eigen_<level>
// and its functions in namespace gps::policy::kernels::<level>. So every symbol a level's object
// defines carries the level's name — Eigen's weak template instantiations included — and the
// linker can never let one level's (or the rest of the program's) code call another level's copy
// of an inline function. tests/policy/check_level_symbols.sh checks exactly that on the objects.
//
// This header must stay free of inline code and of Eigen: it is included by every level.
//
// Buffers are column-major doubles. The network has num_layers affine layers; layer l maps
// layer_sizes[l] inputs to layer_sizes[l + 1] outputs, with W_l at theta + weight_offsets[l]
// (layer_sizes[l+1] × layer_sizes[l]) followed by b_l (gps/policy/mlp.h).

namespace gps::policy::kernels {

struct Network {
  const int* layer_sizes;     // num_layers + 1 entries
  const int* weight_offsets;  // num_layers entries
  int num_layers;
  const double* theta;
};

// activations[l] and deltas[l]: layer_sizes[l] (resp. layer_sizes[l + 1]) × batch, contiguous
// columns (leading dimension = rows), each starting on a 64-byte boundary.
struct Batch {
  double* const* activations;
  double* const* deltas;
  int batch;
};

}  // namespace gps::policy::kernels

// The functions every level provides (declared once per level namespace):
//   Prepare()        once before the first use (fixes Eigen's blocking, see mlp_kernels_impl.h)
//   Forward          activations[0] = inputs (stride = leading dimension), then every layer
//   Backward         deltas[L−1] = output_gradient, then dL/dθ into gradient (every entry written)
//   InputGradient    dL/dinputs = W_0ᵀ deltas[0] into out (stride)
//   AdamUpdate       m ← β₁m + (1−β₁)g, v ← β₂v + (1−β₂)g², θ ← θ − step·m/(√v + ε), n entries
#define GPS_POLICY_DECLARE_LEVEL_KERNELS(level)                                                  \
  namespace gps::policy::kernels::level {                                                        \
  void Prepare();                                                                                \
  void Forward(const Network& net, const double* inputs, long input_stride, const Batch& batch); \
  void Backward(const Network& net, const double* output_gradient, long gradient_stride,         \
                const Batch& batch, double* gradient);                                           \
  void InputGradient(const Network& net, const Batch& batch, double* out, long out_stride);      \
  void AdamUpdate(long n, double beta1, double beta2, double step, double epsilon,               \
                  const double* gradient, double* m, double* v, double* theta);                  \
  }

GPS_POLICY_DECLARE_LEVEL_KERNELS(baseline)
#if defined(GPS_POLICY_X86_LEVELS)
GPS_POLICY_DECLARE_LEVEL_KERNELS(x86_64_v3)
GPS_POLICY_DECLARE_LEVEL_KERNELS(x86_64_v4)
#endif
