#pragma once

// A small results store for the dashboard's hostile-request test and its fuzz target
// (docs/dashboard.md "Security"): one sweep of two experiments with done, running and failed jobs,
// figure groups of every kind, and text that comes from untrusted peers — a worker name, host and
// failure reason that are not UTF-8 and carry markup, CSV and JSON metacharacters.

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include "gps/base/status.h"
#include "gps/store/writer.h"

namespace gps::testing {

inline constexpr const char* kDashboardSweepName = "mini";
inline constexpr const char* kDashboardSweepText = R"(name: mini
seeds: 2
defaults:
  iterations: 3
experiments:
  CTRL:
    paper: E1
    label: "control <b>&amp;</b>"
  RAND:
    set:
      demonstrations.sub_policy.kind: random
figures:
  f1:
    title: "Cost <&> \"quoted\", ünïcode"
    kind: [cost, unstable]
    experiments: [CTRL, RAND]
  f2:
    kind: distance
    experiments: [CTRL, RAND]
    iterations: [1, 3]
)";

/// Job id of (experiment, seed) in the store below.
inline std::string DashboardJobId(int experiment, int seed) {
  char buffer[17];
  std::snprintf(buffer, sizeof buffer, "%08x%08x", 0xd0000000u + experiment,
                static_cast<unsigned>(seed));
  return buffer;
}

/// A worker's name as an untrusted peer may report it (not UTF-8, markup, quotes, CSV commas).
inline std::string HostileWorkerName() { return "w\xff\xfe<script>\",=1;\x01"; }

/// Writes the store at `db_path` (which must not exist).
inline Status WriteDashboardStore(const std::string& db_path) {
  using store::TimeMs;
  constexpr TimeMs kT0 = 1'700'000'000'000;
  std::unique_ptr<store::StoreWriter> writer;
  if (Status s = store::StoreWriter::Open(db_path, {}, &writer); !s.ok()) return s;
  store::SweepSubmission submission;
  submission.name = kDashboardSweepName;
  submission.file_text = kDashboardSweepText;
  submission.spec_hash = "mini";
  submission.max_attempts = 1;
  const char* const experiments[] = {"CTRL", "RAND"};
  for (int e = 0; e < 2; ++e) {
    store::ExperimentSubmission x;
    x.name = experiments[e];
    x.config_text = std::string("config of ") + x.name;
    x.config_hash = std::string("hash of ") + x.name;
    for (int seed = 0; seed < 2; ++seed) x.jobs.push_back({DashboardJobId(e, seed), seed});
    submission.experiments.push_back(x);
  }
  store::AddSweepResult added;
  if (Status s = writer->AddSweep(submission, kT0, &added); !s.ok()) return s;
  const std::string worker = HostileWorkerName();
  if (Status s = writer->TouchWorker(worker, "h\xc0\xaf</svg>", 2, kT0, "v\xed\xa0\x80"); !s.ok()) {
    return s;
  }
  const auto append = [&](int e, int seed, int last) {
    store::IterationBatch batch{DashboardJobId(e, seed), 1, {}};
    for (int i = 1; i <= last; ++i) {
      // Two training conditions of two samples, one held-out condition.
      farm::IterationResult& r = batch.iterations.emplace_back();
      r.set_iteration(i);
      r.set_sampler("sub");
      r.set_anchor("sub");
      for (int c = 0; c < 2; ++c) {
        farm::ConditionResult* condition = r.add_conditions();
        for (int j = 2 * c; j < 2 * c + 2; ++j) {
          condition->add_sample_cost((1.0 + 0.1 * j + seed) / i);
          condition->add_sample_unstable(j == 0 && (i + seed) % 2 == 1);
          farm::DistanceCurve* curve = condition->add_sample_distance();
          for (int t = 0; t < 6; ++t) curve->add_distance_m((1.0 + 0.2 * j) / (1.0 + t * i));
        }
        condition->set_policy_cost((c == 0 ? 0.7 : 0.9) / i);
        condition->set_policy_unstable(false);
        condition->set_actual_improvement(i == 1 ? std::nan("") : 0.4 * i);
        condition->set_step_mult(0.0);
        condition->set_epsilon(0.5);
        condition->set_c_step_status("converged");
      }
      farm::HeldOutResult* test = r.add_test();
      test->set_cost(1.1 / i);
      test->set_unstable(false);
      farm::PhaseSeconds* phase = r.add_seconds();
      phase->set_phase("sampling");
      phase->set_seconds(0.5);
    }
    return writer->AppendIterations(batch, kT0 + 2'000 + last);
  };
  // CTRL: both seeds done. RAND: seed 0 running at iteration 2, seed 1 failed with a reason that is
  // not UTF-8.
  for (int seed = 0; seed < 2; ++seed) {
    if (Status s = writer->Grant(DashboardJobId(0, seed), 1, worker, kT0 + 60'000, kT0 + 1'000);
        !s.ok()) {
      return s;
    }
    if (Status s = append(0, seed, 3); !s.ok()) return s;
    if (Status s = writer->Complete(DashboardJobId(0, seed), 1, kT0 + 5'000); !s.ok()) return s;
  }
  for (int seed = 0; seed < 2; ++seed) {
    if (Status s = writer->Grant(DashboardJobId(1, seed), 1, worker, kT0 + 60'000, kT0 + 1'000);
        !s.ok()) {
      return s;
    }
    if (Status s = append(1, seed, 2 - seed); !s.ok()) return s;
  }
  return writer->Fail(DashboardJobId(1, 1), 1, store::AttemptOutcome::kFailed,
                      "NaN \xff\xfe in the C-step <img src=x>, \"quoted\"\n=cmd|", kT0 + 9'000);
}

}  // namespace gps::testing
