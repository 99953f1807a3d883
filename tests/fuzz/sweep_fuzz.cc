// Fuzz target: sweep-file text -> expanded configurations, through the entry point `gpsfarm sweep
// show`, `submit` and the coordinator's submit handler use (config::LoadSweepText, Sweep::Jobs).
// Beyond "no crash, no leak, no undefined behaviour", two properties: the loader only ever throws
// config::SweepError (the commands catch nothing else), and every experiment's stored text
// (server::StoredConfigText, what the coordinator keeps and hands to workers) reads back to the
// same configuration and job id.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "gps/config/sweep.h"
#include "gps/server/coordinator.h"
#include "sweep_limits.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  if (gps::fuzz::ExpandedJobs(text) > gps::fuzz::kMaxExpandedJobs) return -1;
  gps::config::Sweep sweep;
  try {
    sweep = gps::config::LoadSweepText(text, "fuzz.yaml");
  } catch (const gps::config::SweepError&) {
    return 0;
  }
  const std::vector<gps::config::Job> jobs = sweep.Jobs();
  if (jobs.size() != sweep.experiments.size() * sweep.seeds.size()) std::abort();
  for (const gps::config::SweepExperiment& experiment : sweep.experiments) {
    const std::string stored = gps::server::StoredConfigText(experiment.config);
    gps::config::ExperimentConfig back;
    if (const gps::Status s = gps::server::ParseStoredConfigText(stored, &back); !s.ok()) {
      std::fprintf(stderr, "stored text of %s does not read back: %s\n%s\n",
                   experiment.name.c_str(), s.message().c_str(), stored.c_str());
      std::abort();
    }
    if (gps::config::CanonicalText(back) != gps::config::CanonicalText(experiment.config) ||
        gps::config::JobId(back, 0) != gps::config::JobId(experiment.config, 0)) {
      std::fprintf(stderr, "stored text of %s reads back as another configuration:\n%s\n",
                   experiment.name.c_str(), stored.c_str());
      std::abort();
    }
  }
  return 0;
}
