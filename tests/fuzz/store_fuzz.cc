// Fuzz target: the results store's iteration validation and its write and read paths. The input
// describes a batch of iterations (farm.IterationResult) of a running attempt (any values: NaN,
// infinities, negative counts, absent fields, duplicate phases, more flags or curves than samples,
// empty and long strings); the store appends it (StoreWriter::AppendIterations, which validates
// every iteration first) or refuses it whole. What it accepts it must read back exactly, bit for
// bit (StoreReader::AttemptIterations); what it refuses must leave nothing behind.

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

#include "gps/store/reader.h"
#include "gps/store/writer.h"

namespace {

namespace fs = std::filesystem;
using gps::farm::IterationResult;
using gps::store::StoredIteration;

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

void Curve(FuzzedDataProvider& in, gps::farm::DistanceCurve* curve) {
  for (double d : Reals(in, 16)) curve->add_distance_m(d);
}

IterationResult Record(FuzzedDataProvider& in) {
  IterationResult r;
  r.set_iteration(in.ConsumeIntegralInRange(-1, 6));
  r.set_sampler(Text(in));
  r.set_anchor(Text(in));
  for (int m = in.ConsumeIntegralInRange(0, 4); m > 0; --m) {
    gps::farm::ConditionResult* c = r.add_conditions();
    for (double cost : Reals(in, 4)) c->add_sample_cost(cost);
    for (int n = in.ConsumeIntegralInRange(0, 5); n > 0; --n)
      c->add_sample_unstable(in.ConsumeBool());
    for (int n = in.ConsumeIntegralInRange(0, 5); n > 0; --n) Curve(in, c->add_sample_distance());
    if (in.ConsumeBool()) c->set_policy_cost(Real(in));
    if (in.ConsumeBool()) c->set_policy_unstable(in.ConsumeBool());
    if (in.ConsumeBool()) Curve(in, c->mutable_policy_distance());
    if (in.ConsumeBool()) c->set_epsilon(Real(in));
    if (in.ConsumeBool()) c->set_eta(Real(in));
    if (in.ConsumeBool()) c->set_kl(Real(in));
    if (in.ConsumeBool()) c->set_step_mult(Real(in));
    if (in.ConsumeBool()) c->set_predicted_improvement(Real(in));
    if (in.ConsumeBool()) c->set_actual_improvement(Real(in));
    if (in.ConsumeBool()) c->set_predicted_cost(Real(in));
    if (in.ConsumeBool()) c->set_dual_converged(in.ConsumeBool());
    if (const auto n = Count(in)) c->set_dual_iterations(*n);
    if (const auto n = Count(in)) c->set_pd_fixes(*n);
    if (const auto n = Count(in)) c->set_dynamics_repairs(*n);
    if (in.ConsumeBool()) c->set_c_step_status(in.ConsumeRandomLengthString(20));
  }
  for (int h = in.ConsumeIntegralInRange(0, 4); h > 0; --h) {
    gps::farm::HeldOutResult* t = r.add_test();
    if (in.ConsumeBool()) t->set_cost(Real(in));
    if (in.ConsumeBool()) t->set_unstable(in.ConsumeBool());
    if (in.ConsumeBool()) Curve(in, t->mutable_distance());
  }
  r.set_demonstration_cost(in.ConsumeBool());
  r.set_s_step(in.ConsumeBool());
  if (in.ConsumeBool()) r.set_catch_up_s_step(in.ConsumeBool());
  if (in.ConsumeBool()) r.set_s_step_loss_before(Real(in));
  if (in.ConsumeBool()) r.set_s_step_loss_after(Real(in));
  for (double v : Reals(in, 4)) r.add_policy_variance(v);
  for (int n = in.ConsumeIntegralInRange(0, 4); n > 0; --n) {
    gps::farm::PhaseSeconds* p = r.add_seconds();
    p->set_phase(in.ConsumeRandomLengthString(12));
    p->set_seconds(Real(in));
  }
  return r;
}

// The message's bytes: equal bytes are equal values, NaN payloads and absent fields included.
std::string Bytes(const IterationResult& r) {
  std::string out;
  r.SerializeToString(&out);
  return out;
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
  static std::unique_ptr<gps::store::StoreWriter> store;
  static std::uint64_t inputs = 0;
  if (inputs++ % 4096 == 0) {
    store.reset();
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db.string() + suffix);
    Check(gps::store::StoreWriter::Open(db.string(), {}, &store), "open");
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
    batch.iterations.push_back(Record(in));
  }
  gps::store::BatchOutcome outcome;
  const gps::Status appended = store->AppendIterations(batch, 3, &outcome);
  std::vector<StoredIteration> stored;
  Check(store->reader().AttemptIterations(kJob, 1, /*with_distances=*/true, &stored), "read back");
  if (!appended.ok()) {
    if (!stored.empty()) {
      std::fprintf(stderr, "refused (%s) but %zu records stored\n", appended.ToString().c_str(),
                   stored.size());
      std::abort();
    }
    return 0;
  }
  // Accepted: the first record of each iteration number is stored (later ones are replays).
  std::vector<const IterationResult*> expected;
  for (const IterationResult& r : batch.iterations) {
    bool seen = false;
    for (const IterationResult* e : expected) seen = seen || e->iteration() == r.iteration();
    if (!seen) expected.push_back(&r);
  }
  std::sort(expected.begin(), expected.end(),
            [](const IterationResult* a, const IterationResult* b) {
              return a->iteration() < b->iteration();
            });
  if (stored.size() != expected.size() || outcome.inserted != static_cast<int>(expected.size())) {
    std::fprintf(stderr, "%zu records accepted, %zu stored, %d inserted\n", expected.size(),
                 stored.size(), outcome.inserted);
    std::abort();
  }
  for (std::size_t i = 0; i < stored.size(); ++i) {
    if (Bytes(*expected[i]) != Bytes(stored[i].result)) {
      std::fprintf(stderr, "iteration %d read back changed\n", stored[i].result.iteration());
      std::abort();
    }
  }
  return 0;
}
