#include "gps/app/args.h"

#include <charconv>
#include <cmath>

namespace gps::app {

double ParseNumber(const std::string& text, const std::string& what) {
  double value = 0.0;
  const char* first = text.data();
  const char* last = text.data() + text.size();
  if (!text.empty() && *first == '+') ++first;  // from_chars rejects a leading '+'
  const auto [end, error] = std::from_chars(first, last, value);
  if (text.empty() || error != std::errc() || end != last || !std::isfinite(value)) {
    throw UsageError(what + ": '" + text + "' is not a finite number");
  }
  return value;
}

std::int64_t ParseCount(const std::string& text, const std::string& what, bool allow_zero) {
  std::int64_t value = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || error != std::errc() || end != text.data() + text.size()) {
    throw UsageError(what + ": '" + text + "' is not a whole number");
  }
  if (value < 0 || (!allow_zero && value == 0)) {
    throw UsageError(what + ": must be " + (allow_zero ? "non-negative" : "positive") + ", got " +
                     text);
  }
  return value;
}

void ThrowIfUsageError(const Status& status) {
  if (!status.ok()) throw UsageError(status.message());
}

}  // namespace gps::app
