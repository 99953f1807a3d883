#pragma once

// Exploration noise as the reference implementation the thesis used (cbfinn/gps, its agent's
// generate_noise) shapes it: standard normal per step and action dimension,
// optionally smoothed in time with a Gaussian filter and renormalised to unit variance per
// dimension. Used for the MD-GPS samples and for the `smoothed` reading of squiggly
// demonstrations (docs/reproduction.md, "squiggly demonstrations").

#include <string>

#include <Eigen/Core>

#include "gps/base/random.h"

namespace gps {

/// How exploration noise is shaped: noise.* of proto/experiment.proto under the schema's names
/// (its defaults are the reference implementation's agent's). No defaults here: the schema holds
/// them (mdgps::DefaultOptions().noise); a default-constructed struct fails IsValid.
struct NoiseOptions {
  /// Smooth each action dimension in time with a Gaussian filter (scipy gaussian_filter1d: 'reflect'
  /// boundary, kernel truncated at 4 σ).
  bool smooth{};
  /// Standard deviation of the filter, in time steps. > 0.
  double smooth_sigma_steps{};
  /// After smoothing, divide each dimension by its population standard deviation over the T steps.
  bool renormalise{};
  /// Kernel half-width in standard deviations (scipy's `truncate`). > 0.
  double truncate_sigmas{};

  /// True if smooth_sigma_steps > 0 and truncate_sigmas > 0 (the schema's bounds, also when
  /// `smooth` is off); otherwise false and the reason in *why (if non-null).
  bool IsValid(std::string* why) const;
};

/// Generates T × dU noise matrices. Sized once; Generate() does not allocate.
class NoiseGenerator {
 public:
  /// REQUIRES T ≥ 1, dU ≥ 1. @throws std::invalid_argument unless options.IsValid().
  NoiseGenerator(int T, int dU, const NoiseOptions& options);

  /// Fills `noise` (T × dU) with standard normals from `stream` (row-major order: step t, then
  /// dimension j) and shapes them as the options say.
  void Generate(RandomStream* stream, Eigen::Ref<Eigen::MatrixXd> noise);

  /// The normalised filter weights w_{−r..r}, r = ⌊truncate·σ + ½⌋ (as scipy).
  const Eigen::VectorXd& kernel() const { return kernel_; }

 private:
  int T_;
  int dU_;
  NoiseOptions options_;
  Eigen::VectorXd kernel_;
  Eigen::VectorXd column_;
};

/// One-dimensional Gaussian filter of every column of `data` in place: the result of
/// scipy.ndimage.gaussian_filter1d(column, sigma, mode='reflect', truncate=4.0) (up to rounding) when
/// `kernel` = GaussianKernel(sigma). `scratch` must have data.rows() entries.
void GaussianFilterColumns(const Eigen::VectorXd& kernel, Eigen::Ref<Eigen::MatrixXd> data,
                           Eigen::Ref<Eigen::VectorXd> scratch);

/// The Gaussian filter weights for `sigma_steps` (normalised, length 2r + 1,
/// r = ⌊truncate_sigmas·σ + ½⌋, as scipy.ndimage). REQUIRES sigma_steps > 0, truncate_sigmas > 0.
Eigen::VectorXd GaussianKernel(double sigma_steps, double truncate_sigmas = 4.0);

}  // namespace gps
