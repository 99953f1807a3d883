#include "gps/base/statistics.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "gps/base/check.h"

namespace gps {

double QuantileOfSorted(const std::vector<double>& sorted, double p) {
  GPS_DEMAND(!sorted.empty());
  GPS_DEMAND(p >= 0.0 && p <= 1.0);
  const double h = (static_cast<double>(sorted.size()) - 1.0) * p;
  const auto lo = static_cast<std::size_t>(std::floor(h));
  const double frac = h - static_cast<double>(lo);
  if (frac == 0.0 || lo + 1 >= sorted.size()) return sorted[lo];
  const double a = sorted[lo];
  const double b = sorted[lo + 1];
  // Equal neighbours (also two +inf) need no interpolation; avoids inf − inf = NaN.
  if (a == b) return a;
  return a + frac * (b - a);
}

double Quantile(std::vector<double> values, double p) {
  values.erase(std::remove_if(values.begin(), values.end(), [](double v) { return std::isnan(v); }),
               values.end());
  if (values.empty()) return std::nan("");
  std::sort(values.begin(), values.end());
  return QuantileOfSorted(values, p);
}

}  // namespace gps
