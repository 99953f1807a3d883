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
#include "gps/store/results_store.h"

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
  std::unique_ptr<store::ResultsStore> writer;
  if (Status s = store::ResultsStore::Open(db_path, {}, &writer); !s.ok()) return s;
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
      store::IterationRecord r;
      r.iteration = i;
      r.sampler = "sub";
      r.anchor = "sub";
      for (int j = 0; j < 4; ++j) r.sample_cost.push_back((1.0 + 0.1 * j + seed) / i);
      r.sample_unstable = (i + seed) % 2;
      r.policy_cost = {0.7 / i, 0.9 / i};
      r.test_cost = {1.1 / i};
      r.test_unstable = 0;
      r.actual_improvement = i == 1 ? std::nan("") : 0.4 * i;
      store::ConditionRecord condition;
      condition.epsilon = 0.5;
      condition.c_step_status = "converged";
      r.conditions.push_back(condition);
      r.phase_seconds = {{"sampling", 0.5}};
      for (int j = 0; j < 4; ++j) {
        store::DistanceCurve curve;
        curve.kind = store::TrajectoryKind::kSample;
        curve.index = j;
        for (int t = 0; t < 6; ++t) curve.distances_m.push_back((1.0 + 0.2 * j) / (1.0 + t * i));
        r.distances.push_back(std::move(curve));
      }
      batch.records.push_back(std::move(r));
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
