#pragma once

// Shared by the fuzz targets that load sweep files (sweep_fuzz, coordinator_fuzz).
//
// Refusing a sweep whose grid product or seed count is huge before expanding it is item 1 of issue
// 11 (branch hardening-limits). Until the loader bounds it, the targets skip inputs that would
// expand to more than kMaxExpandedJobs jobs, so that the fuzzer explores everything else instead
// of running out of memory on those.

#include <yaml-cpp/yaml.h>

#include <cstdlib>
#include <exception>
#include <string>

namespace gps::fuzz {

inline constexpr double kMaxExpandedJobs = 2000;

/// (experiments after grid expansion) × seeds as the text asks for, counted without expanding;
/// 0 for text that is no YAML map (the loader reports it).
inline double ExpandedJobs(const std::string& text) {
  try {
    const YAML::Node root = YAML::Load(text);
    if (!root.IsMap()) return 0;
    double seeds = 1;
    if (const YAML::Node s = root["seeds"]; s && s.IsSequence()) {
      seeds = static_cast<double>(s.size());
    } else if (s && s.IsScalar()) {
      seeds = std::strtod(s.Scalar().c_str(), nullptr);
    }
    double experiments = 0;
    if (const YAML::Node e = root["experiments"]; e && e.IsMap()) {
      for (const auto& entry : e) {
        double points = 1;
        if (entry.second.IsMap()) {
          if (const YAML::Node grid = entry.second["grid"]; grid && grid.IsMap()) {
            for (const auto& axis : grid) {
              if (axis.second.IsSequence()) points *= static_cast<double>(axis.second.size());
            }
          }
        }
        experiments += points;
      }
    }
    return experiments * seeds;
  } catch (const std::exception&) {
    return 0;
  }
}

}  // namespace gps::fuzz
