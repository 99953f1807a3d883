#include "gps/base/smoothed_noise.h"

#include <cmath>
#include <stdexcept>

#include "gps/base/check.h"

namespace gps {

Eigen::VectorXd GaussianKernel(double sigma_steps, double truncate_sigmas) {
  GPS_DEMAND(sigma_steps > 0.0 && truncate_sigmas > 0.0);
  // scipy.ndimage.gaussian_filter1d: radius = int(truncate · σ + 0.5), truncate = 4 by default.
  const int radius = static_cast<int>(truncate_sigmas * sigma_steps + 0.5);
  Eigen::VectorXd w(2 * radius + 1);
  for (int j = -radius; j <= radius; ++j) {
    w(j + radius) = std::exp(-0.5 * j * j / (sigma_steps * sigma_steps));
  }
  w /= w.sum();
  return w;
}

namespace {
// scipy 'reflect' (half-sample symmetric) boundary: … c b a | a b c … x y z | z y x …
int ReflectIndex(int i, int length) {
  const int period = 2 * length;
  int m = i % period;
  if (m < 0) m += period;
  return m < length ? m : period - 1 - m;
}
}  // namespace

void GaussianFilterColumns(const Eigen::VectorXd& kernel, Eigen::Ref<Eigen::MatrixXd> data,
                           Eigen::Ref<Eigen::VectorXd> scratch) {
  const int T = static_cast<int>(data.rows());
  const int radius = static_cast<int>(kernel.size() / 2);
  GPS_DEMAND(scratch.size() == T && kernel.size() == 2 * radius + 1);
  for (Eigen::Index col = 0; col < data.cols(); ++col) {
    for (int i = 0; i < T; ++i) {
      double acc = 0.0;
      for (int j = -radius; j <= radius; ++j) {
        acc += kernel(j + radius) * data(ReflectIndex(i + j, T), col);
      }
      scratch(i) = acc;
    }
    data.col(col) = scratch;
  }
}

bool NoiseOptions::IsValid(std::string* why) const {
  if (!(smooth_sigma_steps > 0.0) || !(truncate_sigmas > 0.0)) {
    if (why != nullptr) *why = "noise: smooth_sigma_steps and truncate_sigmas must be > 0";
    return false;
  }
  return true;
}

NoiseGenerator::NoiseGenerator(int T, int dU, const NoiseOptions& options)
    : T_(T), dU_(dU), options_(options), column_(T) {
  GPS_DEMAND(T >= 1 && dU >= 1);
  std::string why;
  if (!options_.IsValid(&why)) throw std::invalid_argument(why);
  if (options_.smooth) {
    kernel_ = GaussianKernel(options_.smooth_sigma_steps, options_.truncate_sigmas);
  }
}

void NoiseGenerator::Generate(RandomStream* stream, Eigen::Ref<Eigen::MatrixXd> noise) {
  GPS_DEMAND(stream != nullptr && noise.rows() == T_ && noise.cols() == dU_);
  // Row-major draw order (step, then dimension), as numpy's randn(T, dU).
  for (int t = 0; t < T_; ++t) {
    for (int j = 0; j < dU_; ++j) noise(t, j) = stream->Normal();
  }
  if (!options_.smooth) return;
  GaussianFilterColumns(kernel_, noise, column_);
  if (!options_.renormalise) return;
  // Reference (agent_utils.generate_noise): divide by np.std (population, ddof = 0); the mean is not
  // removed. The smoothed noise then has unit sample variance per dimension.
  for (int j = 0; j < dU_; ++j) {
    const double mean = noise.col(j).mean();
    const double variance = (noise.col(j).array() - mean).square().mean();
    if (variance > 0.0) noise.col(j) /= std::sqrt(variance);
  }
}

}  // namespace gps
