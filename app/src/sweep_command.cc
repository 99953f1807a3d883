// `gpsfarm sweep show`: a sweep file's jobs with their ids, or one experiment's configuration.

#include <CLI/CLI.hpp>

#include <algorithm>
#include <iostream>
#include <string>
#include <vector>

#include "gps/app/args.h"
#include "gps/app/commands.h"
#include "gps/app/exit_codes.h"
#include "gps/config/experiment.h"
#include "gps/config/sweep.h"

namespace gps::app {

int RunSweepShow(const std::string& path, const std::string& experiment, bool resolved,
                 std::ostream& out, std::ostream& err, const config::SweepLimits& limits) {
  config::Sweep sweep;
  if (const Status s = config::LoadSweep(path, {}, &sweep, limits); !s.ok()) {
    err << s.message() << '\n';
    return kExitUsage;
  }
  std::vector<const config::SweepExperiment*> selected;
  if (const Status s = config::SelectExperiments(sweep, experiment, &selected); !s.ok()) {
    err << path << ": " << s.message() << " in sweep '" << sweep.name << "'\n";
    return kExitUsage;
  }
  if (resolved) {
    for (std::size_t i = 0; i < selected.size(); ++i) {
      const config::SweepExperiment& e = *selected[i];
      if (i) out << '\n';
      out << "# experiment " << e.name;
      for (const std::string& code : e.paper_codes) out << ' ' << code;
      out << " (sweep " << sweep.name << ")\n" << config::ResolvedConfigText(e.config);
    }
    return kExitOk;
  }
  std::size_t width = 0;
  for (const config::SweepExperiment* e : selected) width = std::max(width, e->name.size());
  std::size_t seed_width = 1;
  for (std::uint64_t s : sweep.seeds) seed_width = std::max(seed_width, std::to_string(s).size());
  for (const config::SweepExperiment* e : selected) {
    const std::string text = config::CanonicalText(e->config);
    for (std::uint64_t seed : sweep.seeds) {
      std::string name = e->name;
      name.resize(width, ' ');
      std::string seed_text = std::to_string(seed);
      seed_text.insert(0, seed_width - seed_text.size(), ' ');
      out << name << "  " << seed_text << "  " << config::JobIdOfCanonicalText(text, seed) << '\n';
    }
  }
  return kExitOk;
}

void AddSweepCommand(CLI::App& app, int* exit_code) {
  static std::string file, experiment;
  static bool resolved = false;
  static config::SweepLimits limits;
  file.clear();
  experiment.clear();
  resolved = false;
  limits = {};
  CLI::App* sweep = app.add_subcommand("sweep", "Inspect sweep files");
  sweep->require_subcommand(1);
  CLI::App* show =
      sweep->add_subcommand("show", "List a sweep's jobs, or one experiment's configuration");
  show->add_option("file", file, "Sweep file (YAML)")->required();
  show->add_option("--experiment", experiment, "Only this experiment");
  show->add_flag("--resolved", resolved, "Print the experiment's full resolved configuration");
  AddSweepLimitOptions(show, &limits);
  show->callback([exit_code] {
    if (resolved && experiment.empty()) throw UsageError("--resolved needs --experiment NAME");
    *exit_code = RunSweepShow(file, experiment, resolved, std::cout, std::cerr, limits);
  });
}

}  // namespace gps::app
