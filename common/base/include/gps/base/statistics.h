#pragma once

// The quantile definition used everywhere results are summarised (the report, the dashboard, the
// `train` table): Hyndman & Fan (1996) type 7, the default of R and NumPy. For n sorted values
// x_0 <= ... <= x_{n-1} and probability p in [0, 1]:
//   h = (n - 1) p,  Q(p) = x_floor(h) + (h - floor(h)) (x_floor(h)+1 - x_floor(h)).
// The thesis's band is [Q(kBandLowerQuantile), Q(kBandUpperQuantile)], the central 68.27 %
// interval (Φ(−1), Φ(1) of a standard normal: ±1 σ), around the median Q(0.5).

#include <vector>

namespace gps {

/// Lower end of the central 68.27 % interval: Φ(−1).
inline constexpr double kBandLowerQuantile = 0.158655;
/// Upper end of the central 68.27 % interval: Φ(1).
inline constexpr double kBandUpperQuantile = 0.841345;

/// Type-7 quantile of `sorted` (ascending, no NaN; +inf allowed) at p in [0, 1].
/// REQUIRES: !sorted.empty(), 0 <= p <= 1.
double QuantileOfSorted(const std::vector<double>& sorted, double p);

/// Type-7 quantile of the non-NaN values of `values` (copied and sorted); NaN if there are none.
double Quantile(std::vector<double> values, double p);

}  // namespace gps
