#pragma once

// Seeded random streams. Every random quantity in gpsfarm is drawn from a stream named after what it
// is for ("conditions", "sample/3/2", ...) and derived from the job seed alone, so a result depends on
// nothing but (configuration, seed): not on the worker, the thread count or the order of other draws.
// The engine (xoshiro256**) and the transformations to uniform and normal variates are written out
// here rather than taken from <random>, whose distributions differ between standard libraries.

#include <cstdint>
#include <string_view>

#include <Eigen/Core>

namespace gps {

/// 64-bit FNV-1a of a byte string (stable across platforms; used to name streams).
std::uint64_t Fnv1a64(std::string_view bytes);

/// A deterministic pseudo-random stream: xoshiro256** seeded through SplitMix64.
class RandomStream {
 public:
  /// The stream for (seed, name). Equal arguments give bit-identical streams.
  RandomStream(std::uint64_t seed, std::string_view name);
  /// A stream from a raw 64-bit seed.
  explicit RandomStream(std::uint64_t raw_seed);

  /// Next raw 64-bit value.
  std::uint64_t NextU64();
  /// Uniform in [0, 1) with 53 random bits.
  double Uniform();
  /// Uniform in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  /// Uniform integer in [0, n), n > 0 (rejection sampling, no modulo bias).
  std::uint64_t UniformInt(std::uint64_t n);
  /// Standard normal (Marsaglia polar method; caches the second variate).
  double Normal();
  /// Fills `out` with independent standard normals.
  void FillNormal(Eigen::Ref<Eigen::MatrixXd> out);

  /// A child stream named `name`, independent of this one's position.
  RandomStream Derive(std::string_view name) const;

 private:
  std::uint64_t s_[4];
  std::uint64_t origin_;  // the seed this stream started from, so Derive() is position independent
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace gps
