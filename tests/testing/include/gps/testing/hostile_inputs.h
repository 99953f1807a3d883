#pragma once

// Inputs a hostile or careless user sends, shared by the command-line and the farm tests
// (docs/farm-guide.md "Limits").

#include <string>

namespace gps::testing {

/// The sweep file: 1.5 kB, six settings of 50 values, a grid of 1.6e10 points.
inline std::string GridBombSweepText() {
  const char* const keys[] = {"step.adaptation_factor", "iterations",
                              "samples_per_condition",  "conditions.training",
                              "conditions.held_out",    "policy.iterations"};
  std::string text = "name: bomb\nseeds: 1\nexperiments:\n  A:\n    grid:\n";
  for (int a = 0; a < 6; ++a) {
    text += std::string("      ") + keys[a] + ": [";
    for (int v = 0; v < 50; ++v) {
      text += (v ? ", " : "") + (a == 0 ? "1." + std::to_string(v + 1) : std::to_string(v + 2));
    }
    text += "]\n";
  }
  return text;
}

}  // namespace gps::testing
