// Fuzz target: the results store's record validation and its write and read paths. The input
// describes a batch of iteration records of a running attempt (any values: NaN, infinities,
// negative counts, duplicate phases and curves, empty and long strings); the store appends it
// (ResultsStore::AppendIterations, which validates every record first) or refuses it whole. What it
// accepts it must read back exactly (AttemptIterations); what it refuses must leave nothing behind.

#include <fuzzer/FuzzedDataProvider.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "gps/store/results_store.h"

namespace {

namespace fs = std::filesystem;
using gps::store::ConditionRecord;
using gps::store::DistanceCurve;
using gps::store::IterationRecord;

double Real(FuzzedDataProvider& in) {
  switch (in.ConsumeIntegralInRange(0, 7)) {
    case 0: return std::nan("");
    case 1: return INFINITY;
    case 2: return -INFINITY;
    case 3: return 0.0;
    case 4: return in.ConsumeIntegralInRange(-3, 3);
    default: return in.ConsumeFloatingPoint<double>();
  }
}

std::vector<double> Reals(FuzzedDataProvider& in, int max) {
  std::vector<double> v(in.ConsumeIntegralInRange(0, max));
  for (double& x : v) x = Real(in);
  return v;
}

std::optional<int> Count(FuzzedDataProvider& in) {
  if (in.ConsumeBool()) return std::nullopt;
  return in.ConsumeIntegralInRange(-2, 1 << 20);
}

std::string Text(FuzzedDataProvider& in) {
  switch (in.ConsumeIntegralInRange(0, 3)) {
    case 0: return "sub";
    case 1: return "global";
    default: return in.ConsumeRandomLengthString(24);
  }
}

IterationRecord Record(FuzzedDataProvider& in) {
  IterationRecord r;
  r.iteration = in.ConsumeIntegralInRange(-1, 6);
  r.sampler = Text(in);
  r.anchor = Text(in);
  r.sample_cost = Reals(in, 12);
  r.sample_unstable = in.ConsumeIntegralInRange(-1, 13);
  r.policy_cost = Reals(in, 4);
  r.policy_unstable = in.ConsumeIntegralInRange(-1, 5);
  r.test_cost = Reals(in, 4);
  if (in.ConsumeBool()) r.test_unstable = in.ConsumeIntegralInRange(-1, 5);
  r.demonstration_cost = in.ConsumeBool();
  r.step_mult = Real(in);
  r.predicted_improvement = Real(in);
  r.actual_improvement = Real(in);
  r.conditions.resize(in.ConsumeIntegralInRange(0, 4));
  for (ConditionRecord& c : r.conditions) {
    c.epsilon = Real(in);
    c.eta = Real(in);
    c.kl = Real(in);
    c.step_mult = Real(in);
    c.predicted_improvement = Real(in);
    c.actual_improvement = Real(in);
    c.predicted_cost = Real(in);
    if (in.ConsumeBool()) c.dual_converged = in.ConsumeBool();
    c.dual_iterations = Count(in);
    c.pd_fixes = Count(in);
    c.dynamics_repairs = Count(in);
    c.c_step_status = in.ConsumeRandomLengthString(20);
  }
  r.s_step = in.ConsumeBool();
  r.s_step_loss_before = Real(in);
  r.s_step_loss_after = Real(in);
  r.seconds_total = Real(in);
  for (int n = in.ConsumeIntegralInRange(0, 4); n > 0; --n) {
    r.phase_seconds.emplace_back(in.ConsumeRandomLengthString(12), Real(in));
  }
  for (int n = in.ConsumeIntegralInRange(0, 4); n > 0; --n) {
    DistanceCurve curve;
    curve.kind = static_cast<gps::store::TrajectoryKind>(in.ConsumeIntegralInRange(0, 2));
    curve.index = in.ConsumeIntegralInRange(-1, 5);
    curve.distances_m = Reals(in, 16);
    r.distances.push_back(std::move(curve));
  }
  return r;
}

bool Same(double a, double b) { return a == b || (std::isnan(a) && std::isnan(b)); }
bool Same(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (!Same(a[i], b[i])) return false;
  }
  return true;
}

// Field by field; a mismatch names the field (the crash report then says what the store changed).
const char* Difference(const IterationRecord& a, const IterationRecord& b) {
  if (a.iteration != b.iteration) return "iteration";
  if (a.sampler != b.sampler || a.anchor != b.anchor) return "sampler/anchor";
  if (!Same(a.sample_cost, b.sample_cost) || a.sample_unstable != b.sample_unstable)
    return "samples";
  if (!Same(a.policy_cost, b.policy_cost) || a.policy_unstable != b.policy_unstable)
    return "policy";
  if (!Same(a.test_cost, b.test_cost) || a.test_unstable != b.test_unstable) return "test";
  if (a.demonstration_cost != b.demonstration_cost) return "demonstration_cost";
  if (!Same(a.step_mult, b.step_mult)) return "step_mult";
  if (!Same(a.predicted_improvement, b.predicted_improvement) ||
      !Same(a.actual_improvement, b.actual_improvement)) {
    return "improvements";
  }
  if (a.conditions.size() != b.conditions.size()) return "condition count";
  for (std::size_t i = 0; i < a.conditions.size(); ++i) {
    const ConditionRecord& x = a.conditions[i];
    const ConditionRecord& y = b.conditions[i];
    if (!Same(x.epsilon, y.epsilon) || !Same(x.eta, y.eta) || !Same(x.kl, y.kl) ||
        !Same(x.step_mult, y.step_mult) ||
        !Same(x.predicted_improvement, y.predicted_improvement) ||
        !Same(x.actual_improvement, y.actual_improvement) ||
        !Same(x.predicted_cost, y.predicted_cost)) {
      return "condition values";
    }
    if (x.dual_converged != y.dual_converged || x.dual_iterations != y.dual_iterations ||
        x.pd_fixes != y.pd_fixes || x.dynamics_repairs != y.dynamics_repairs ||
        x.c_step_status != y.c_step_status) {
      return "condition counts";
    }
  }
  if (a.s_step != b.s_step || !Same(a.s_step_loss_before, b.s_step_loss_before) ||
      !Same(a.s_step_loss_after, b.s_step_loss_after)) {
    return "s_step";
  }
  if (!Same(a.seconds_total, b.seconds_total)) return "seconds_total";
  if (a.phase_seconds.size() != b.phase_seconds.size()) return "phase count";
  for (std::size_t i = 0; i < a.phase_seconds.size(); ++i) {
    if (a.phase_seconds[i].first != b.phase_seconds[i].first ||
        !Same(a.phase_seconds[i].second, b.phase_seconds[i].second)) {
      return "phases";
    }
  }
  // The store reads curves back by (kind, index).
  auto by_curve = [](std::vector<DistanceCurve> curves) {
    std::sort(curves.begin(), curves.end(), [](const DistanceCurve& x, const DistanceCurve& y) {
      return std::pair(x.kind, x.index) < std::pair(y.kind, y.index);
    });
    return curves;
  };
  const std::vector<DistanceCurve> ca = by_curve(a.distances), cb = by_curve(b.distances);
  if (ca.size() != cb.size()) return "curve count";
  for (std::size_t i = 0; i < ca.size(); ++i) {
    if (ca[i].kind != cb[i].kind || ca[i].index != cb[i].index ||
        !Same(ca[i].distances_m, cb[i].distances_m)) {
      return "curves";
    }
  }
  return nullptr;
}

void Check(const gps::Status& s, const char* what) {
  if (!s.ok()) {
    std::fprintf(stderr, "%s: %s\n", what, s.ToString().c_str());
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  // One store per process (creating one costs more than the rest of an input), on tmpfs
  // (synchronous=FULL costs nothing there); each input gets a job of its own, so that it meets
  // nothing an earlier input left. Reopened fresh every 4096 inputs to bound its size.
  static const fs::path dir =
      fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
  static const fs::path db = dir / ("gps_store_fuzz_" + std::to_string(getpid()) + ".db");
  static std::unique_ptr<gps::store::ResultsStore> store;
  static std::uint64_t inputs = 0;
  if (inputs++ % 4096 == 0) {
    store.reset();
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db.string() + suffix);
    Check(gps::store::ResultsStore::Open(db.string(), {}, &store), "open");
  }
  char job[33];
  std::snprintf(job, sizeof job, "%032llx", static_cast<unsigned long long>(inputs));
  const std::string kJob = job;
  gps::store::SweepSubmission sweep;
  sweep.name = "fuzz-" + std::to_string(inputs);
  sweep.file_text = "name: fuzz";
  sweep.spec_hash = "0";
  sweep.experiments.push_back({"E", "", "iterations: 1", "0", {{kJob, 0}}});
  gps::store::AddSweepResult added;
  Check(store->AddSweep(sweep, 1, &added), "add sweep");
  Check(store->Grant(kJob, 1, "w", 1000, 2), "grant");

  gps::store::IterationBatch batch;
  batch.job_id = kJob;
  batch.attempt = 1;
  for (int n = in.ConsumeIntegralInRange(1, 3); n > 0 && in.remaining_bytes() > 0; --n) {
    batch.records.push_back(Record(in));
  }
  gps::store::BatchOutcome outcome;
  const gps::Status appended = store->AppendIterations(batch, 3, &outcome);
  std::vector<IterationRecord> stored;
  Check(store->AttemptIterations(kJob, 1, /*with_distances=*/true, &stored), "read back");
  if (!appended.ok()) {
    if (!stored.empty()) {
      std::fprintf(stderr, "refused (%s) but %zu records stored\n", appended.ToString().c_str(),
                   stored.size());
      std::abort();
    }
    return 0;
  }
  // Accepted: the first record of each iteration number is stored (later ones are replays).
  std::vector<const IterationRecord*> expected;
  for (const IterationRecord& r : batch.records) {
    bool seen = false;
    for (const IterationRecord* e : expected) seen = seen || e->iteration == r.iteration;
    if (!seen) expected.push_back(&r);
  }
  std::sort(expected.begin(), expected.end(),
            [](const IterationRecord* a, const IterationRecord* b) {
              return a->iteration < b->iteration;
            });
  if (stored.size() != expected.size() || outcome.inserted != static_cast<int>(expected.size())) {
    std::fprintf(stderr, "%zu records accepted, %zu stored, %d inserted\n", expected.size(),
                 stored.size(), outcome.inserted);
    std::abort();
  }
  for (std::size_t i = 0; i < stored.size(); ++i) {
    if (const char* field = Difference(*expected[i], stored[i])) {
      std::fprintf(stderr, "iteration %d read back with another %s\n", stored[i].iteration, field);
      std::abort();
    }
  }
  return 0;
}
