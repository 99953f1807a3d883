#include "gps/base/compute_level.h"

#include <string>

namespace gps {

const char* ComputeLevelName(ComputeLevel level) {
  switch (level) {
    case ComputeLevel::kBaseline: return "baseline";
    case ComputeLevel::kX86_64_v3: return "x86-64-v3";
    case ComputeLevel::kX86_64_v4: return "x86-64-v4";
  }
  return "unknown";
}

bool ParseComputeLevel(std::string_view text, ComputeLevel* level) {
  for (ComputeLevel candidate :
       {ComputeLevel::kBaseline, ComputeLevel::kX86_64_v3, ComputeLevel::kX86_64_v4}) {
    if (text == ComputeLevelName(candidate)) {
      *level = candidate;
      return true;
    }
  }
  return false;
}

Status CheckComputeLevel(ComputeLevel level) {
  if (level == ComputeLevel::kBaseline) return Status::Ok();
  const std::string name = ComputeLevelName(level);
  if (level != ComputeLevel::kX86_64_v3 && level != ComputeLevel::kX86_64_v4) {
    return Status::InvalidArgument("unknown compute level " +
                                   std::to_string(static_cast<int>(level)));
  }
#if defined(GPS_X86_LEVELS)
  // The features of the level (x86-64 psABI micro-architecture levels) that its kernels may use
  // and that the CPU reports; libgcc's cpuid probe also requires the operating system to save the
  // AVX / AVX-512 register state (XCR0), so a feature the kernel cannot use counts as missing.
  __builtin_cpu_init();
  std::string missing;
#define GPS_NEED(feature) \
  if (!__builtin_cpu_supports(feature)) missing += " " feature
  GPS_NEED("avx");
  GPS_NEED("avx2");
  GPS_NEED("fma");
  GPS_NEED("bmi");
  GPS_NEED("bmi2");
  if (level == ComputeLevel::kX86_64_v4) {
    GPS_NEED("avx512f");
    GPS_NEED("avx512bw");
    GPS_NEED("avx512cd");
    GPS_NEED("avx512dq");
    GPS_NEED("avx512vl");
  }
#undef GPS_NEED
  if (!missing.empty()) {
    return Status::InvalidArgument("compute level " + name + " cannot run on this CPU: it lacks" +
                                   missing);
  }
  return Status::Ok();
#else
  return Status::InvalidArgument("compute level " + name +
                                 " is not built into this binary: the x86-64 levels exist only "
                                 "in x86-64 builds; use baseline");
#endif
}

}  // namespace gps
