#pragma once

// The instruction-set level the numerical kernels that exist per level run at: the policy
// network's (forward, backward, Adam; docs/algorithm.md "S-step") and the GMM's (common/dynamics).
// One binary carries the kernels of every level of its architecture, each compiled for its own
// level (common/policy/CMakeLists.txt, common/dynamics/CMakeLists.txt); the caller picks one explicitly, and
// the default is the baseline the rest of the program is compiled for. Results depend on the
// level (vector width and FMA change the rounding), never on the machine: the same level gives
// the same bits on every CPU that can run it, so a level is a part of a job's configuration, not a
// property of the worker.

#include <string_view>

#include "gps/base/status.h"

namespace gps {

enum class ComputeLevel {
  /// The compiler's baseline for the target (x86-64: SSE2; aarch64: its baseline). Bit-identical
  /// to the network code before levels existed.
  kBaseline,
  /// x86-64-v3: AVX2, FMA, BMI1/2 (Intel Haswell 2013 and later, AMD Excavator / Zen and later).
  kX86_64_v3,
  /// x86-64-v4: AVX-512 F, BW, CD, DQ, VL (Intel Skylake-SP 2017 and later, AMD Zen 4 and later).
  kX86_64_v4,
};

/// "baseline", "x86-64-v3", "x86-64-v4".
const char* ComputeLevelName(ComputeLevel level);

/// Parses a ComputeLevelName(). Returns false for any other text.
bool ParseComputeLevel(std::string_view text, ComputeLevel* level);

/// Ok if this binary carries the kernels of `level` and this CPU (and its operating system) can
/// run them; otherwise an error naming the level and what is missing. kBaseline is always Ok.
Status CheckComputeLevel(ComputeLevel level);

}  // namespace gps
