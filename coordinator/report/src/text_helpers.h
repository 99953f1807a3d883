#pragma once

// Internal helpers shared by the report's writers (report.cc, figures.cc, gnuplot.cc): CSV
// quoting (RFC 4180) and the finite value range of a figure's axis.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

#include "gps/base/text.h"

namespace gps::report::internal {

/// `raw` as one CSV field: made UTF-8 (a CSV file of the report is, whatever the rows hold), and
/// quoted (with doubled quotes) only if it holds a comma, quote or newline.
inline std::string CsvField(const std::string& raw) {
  const std::string text = gps::ToUtf8(raw);
  if (text.find_first_of(",\"\n\r") == std::string::npos) return text;
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

/// One CSV line of `fields`.
inline void CsvRow(std::ostream& out, const std::vector<std::string>& fields) {
  for (std::size_t i = 0; i < fields.size(); ++i) out << (i ? "," : "") << CsvField(fields[i]);
  out << "\n";
}

/// The smallest and largest finite values added (an axis range); empty until one is added.
struct Range {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  void Add(double v) {
    if (std::isfinite(v)) {
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  void AddPositive(double v) {
    if (v > 0) Add(v);
  }
  bool empty() const { return lo > hi; }
};

}  // namespace gps::report::internal
