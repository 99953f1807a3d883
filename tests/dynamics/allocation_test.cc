// No heap allocation in the GMM's EM loop, in GMM inference or in the per-step dynamics and
// policy fits once their workspaces are sized. This binary interposes the C allocator (glibc):
// Eigen allocates with std::malloc and the default operator new calls malloc too, so counting
// malloc/calloc/realloc/memalign catches every heap allocation of the process. Kept in its own
// binary so no other test is affected (same scheme as tests/policy/allocation_test.cc).

#include <cstddef>
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/dynamics/dynamics_fit.h"
#include "gps/dynamics/gmm.h"
#include "gps/dynamics/policy_fit.h"
#include "gps/testing/schema_defaults.h"
#include "test_systems.h"

extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* pointer, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);
}

namespace {
bool g_counting = false;
std::int64_t g_allocations = 0;
void Count() {
  if (g_counting) ++g_allocations;
}
}  // namespace

extern "C" {
void* malloc(std::size_t size) {
  Count();
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) {
  Count();
  return __libc_calloc(count, size);
}
void* realloc(void* pointer, std::size_t size) {
  Count();
  return __libc_realloc(pointer, size);
}
void* memalign(std::size_t alignment, std::size_t size) {
  Count();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) {
  Count();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) {
  Count();
  *out = __libc_memalign(alignment, size);
  return *out == nullptr ? 12 /* ENOMEM */ : 0;
}
}

namespace gps::dynamics {
namespace {

// Counts heap allocations made while `f` runs.
template <typename F>
std::int64_t AllocationsDuring(F&& f) {
  g_allocations = 0;
  g_counting = true;
  f();
  g_counting = false;
  return g_allocations;
}

// The counter itself works: a fresh Eigen matrix allocates.
TEST(AllocationTest, CounterSeesEigenAllocations) {
  const std::int64_t count = AllocationsDuring([] {
    Eigen::MatrixXd m(40, 40);
    m.setZero();
    EXPECT_EQ(m(0, 0), 0.0);
  });
  EXPECT_GE(count, 1);
}

// Thesis sizes (D = 30, N = 790, K = 39): large enough that an unblocked Eigen triangular solve
// or rank update would put its packing buffers on the heap. After one Update with these sizes,
// a warm Update on new data allocates only the EmSummary's objective vector (once, however many
// EM iterations run), and Inference / LogDensity with a sized workspace allocate nothing. At
// every compute level this CPU runs (the levels' kernels block as the baseline's do).
class GmmAllocationTest : public ::testing::TestWithParam<ComputeLevel> {};

TEST_P(GmmAllocationTest, WarmGmmUpdateAndInferenceDoNotAllocateInTheLoop) {
  if (const Status runs = CheckComputeLevel(GetParam()); !runs.ok()) {
    GTEST_SKIP() << runs.message();
  }
  const int D = 30, N = 790, K = 39;
  RandomStream rng(3, "allocation data");
  const Eigen::MatrixXd blob_means = 4.0 * testing::NormalMatrix(&rng, D, 8);
  auto sample = [&](Eigen::MatrixXd* points) {
    points->resize(D, N);
    for (int n = 0; n < N; ++n) {
      Eigen::VectorXd z(D);
      rng.FillNormal(z);
      points->col(n) = blob_means.col(n % 8) + z;
    }
  };
  Eigen::MatrixXd first, second;
  sample(&first);
  sample(&second);
  GmmOptions options = gps::testing::DefaultGmm();
  options.em_max_iterations = 30;
  options.compute_level = GetParam();
  Gmm gmm(options, RandomStream(3, "gmm"));
  gmm.Update(first, K);  // warm-up: sizes every buffer

  EmSummary summary;
  const std::int64_t update_count = AllocationsDuring([&] { summary = gmm.Update(second, K); });
  EXPECT_FALSE(summary.reinitialised);
  EXPECT_GE(summary.iterations, 2);  // the loop ran
  // Moving the summary out of the lambda does not allocate; its objective vector does, once.
  EXPECT_EQ(update_count, 1) << "EM iterations " << summary.iterations;

  const Eigen::MatrixXd query = second.leftCols(5);
  GmmInferenceWorkspace ws;
  NiwPrior prior;
  Eigen::VectorXd log_density(5);
  gmm.Inference(query, &ws, &prior);  // warm-up: sizes ws and prior
  gmm.LogDensity(query, &ws, log_density);
  EXPECT_EQ(AllocationsDuring([&] {
              gmm.Inference(query, &ws, &prior);
              gmm.LogDensity(query, &ws, log_density);
            }),
            0);
  // Many query points (more than one column block) do not allocate either once ws is sized.
  Eigen::VectorXd all_density(N);
  gmm.LogDensity(second, &ws, all_density);
  EXPECT_EQ(AllocationsDuring([&] { gmm.LogDensity(second, &ws, all_density); }), 0);
}

INSTANTIATE_TEST_SUITE_P(EveryLevel, GmmAllocationTest,
                         ::testing::Values(ComputeLevel::kBaseline, ComputeLevel::kX86_64_v3,
                                           ComputeLevel::kX86_64_v4));

// The per-step fits with a GMM prior allocate nothing after their first call.
TEST(AllocationTest, DynamicsAndPolicyFitsDoNotAllocateAfterWarmUp) {
  const int dX = 13, dU = 4, T = 20, N = 5;
  RandomStream rng(5, "allocation fits");
  const testing::LinearSystem sys = testing::MakeSystem(dX, dU, 0.01, &rng);
  GmmPriorOptions prior_options = gps::testing::DefaultGmmPrior();
  prior_options.gmm.em_max_iterations = 10;
  DynamicsPriorGmm dynamics_prior(dX, dU, prior_options, RandomStream(5, "dynamics prior"));
  dynamics_prior.Update(testing::Simulate(sys, 10, T, &rng));
  const traj::TrajectorySamples samples = testing::Simulate(sys, N, T, &rng);
  DynamicsFitter dynamics_fitter(T, dX, dU, gps::testing::DefaultDynamicsFit());
  traj::LinearGaussianDynamics dynamics(T, dX, dU);
  dynamics_fitter.Fit(samples, &dynamics_prior, &dynamics);
  EXPECT_EQ(AllocationsDuring([&] { dynamics_fitter.Fit(samples, &dynamics_prior, &dynamics); }),
            0);

  const Eigen::MatrixXd gain = 0.3 * testing::NormalMatrix(&rng, dU, dX);
  const PolicyMeanFunction policy_mean = [&](const Eigen::Ref<const Eigen::MatrixXd>& x,
                                             Eigen::Ref<Eigen::MatrixXd> u) {
    u.noalias() = x * gain.transpose();
  };
  PolicyPriorGmm policy_prior(dX, dU, prior_options, PolicySampleMode::kAdd,
                              RandomStream(5, "policy prior"));
  policy_prior.Update(samples.X, policy_mean);
  traj::TrajectorySamples states_and_means = samples;
  for (int n = 0; n < N; ++n) policy_mean(samples.X[n], states_and_means.U[n]);
  const Eigen::MatrixXd network_cov = 0.1 * Eigen::MatrixXd::Identity(dU, dU);
  PolicyFitter policy_fitter(T, dX, dU, gps::testing::DefaultPolicyFit());
  traj::LinearGaussianPolicy linearization(T, dX, dU);
  policy_fitter.Fit(states_and_means, network_cov, &policy_prior, &linearization);
  EXPECT_EQ(AllocationsDuring([&] {
              policy_fitter.Fit(states_and_means, network_cov, &policy_prior, &linearization);
            }),
            0);
}

}  // namespace
}  // namespace gps::dynamics
