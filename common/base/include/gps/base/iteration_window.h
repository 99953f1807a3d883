#pragma once

// The one rule for iteration windows (sweep keys `structure.supervised`, `anchor_sub_policy`,
// `sample_sub_policy`; docs/algorithm.md "Training structure"), shared by the configuration and
// the algorithm so the two cannot drift apart.

namespace gps {

/// Whether the 1-based `iteration` lies in the window first..last (inclusive): first = 0 means
/// never; last = 0 means through the final iteration.
constexpr bool InIterationWindow(int first, int last, int iteration) {
  return first > 0 && iteration >= first && (last == 0 || iteration <= last);
}

}  // namespace gps
