#include <algorithm>
#include <cstdio>
#include <ostream>
#include <vector>

#include "gps/config/sweep.h"
#include "yaml_config.h"

namespace gps::config {

int RunSweepShow(const std::string& path, const std::string& experiment, bool resolved,
                 std::ostream& out, std::ostream& err) {
  Sweep sweep;
  try {
    sweep = LoadSweepFile(path);
  } catch (const SweepError& e) {
    err << e.what() << '\n';
    return 2;
  }
  std::vector<const SweepExperiment*> selected;
  for (const SweepExperiment& e : sweep.experiments) {
    if (experiment.empty() || e.name == experiment || e.base_name == experiment) {
      selected.push_back(&e);
    }
  }
  if (selected.empty()) {
    std::vector<std::string> names;
    for (const SweepExperiment& e : sweep.experiments) {
      if (names.empty() || names.back() != e.base_name) names.push_back(e.base_name);
      if (e.name != e.base_name) names.push_back(e.name);
    }
    err << path << ": " << internal::UnknownKeyMessage("experiment", experiment, names)
        << " in sweep '" << sweep.name << "'\n";
    return 2;
  }
  if (resolved) {
    for (std::size_t i = 0; i < selected.size(); ++i) {
      const SweepExperiment& e = *selected[i];
      if (i) out << '\n';
      out << "# experiment " << e.name;
      for (const std::string& code : e.paper_codes) out << ' ' << code;
      out << " (sweep " << sweep.name << ")\n" << ResolvedConfigText(e.config);
    }
    return 0;
  }
  std::size_t width = 0;
  for (const SweepExperiment* e : selected) width = std::max(width, e->name.size());
  std::size_t seed_width = 1;
  for (std::uint64_t s : sweep.seeds) seed_width = std::max(seed_width, std::to_string(s).size());
  for (const SweepExperiment* e : selected) {
    for (std::uint64_t seed : sweep.seeds) {
      std::string name = e->name;
      name.resize(width, ' ');
      std::string seed_text = std::to_string(seed);
      seed_text.insert(0, seed_width - seed_text.size(), ' ');
      out << name << "  " << seed_text << "  " << JobId(e->config, seed) << '\n';
    }
  }
  return 0;
}

}  // namespace gps::config
