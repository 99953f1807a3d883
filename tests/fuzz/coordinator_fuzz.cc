// Fuzz target: every message handler of the coordinator, in-process. A real coordinator
// (server::internal::Coordinator, its socket never bound) on a fresh store holding a small sweep
// receives a sequence of messages from four simulated peers, decoded from the input: raw frames,
// frames of several parts, envelopes parsed from the input, and hello / heartbeat / results /
// finished / failed / hand-back / submit / status / cancel messages aimed at the jobs the
// coordinator actually assigned them (so that fencing lets them through to the store), with loop
// passes in between (group commit, grants). Properties beyond "no crash, leak or undefined
// behaviour": every reply decodes as a farm envelope, and no handler throws (the loop would answer
// INTERNAL). Not checked here: that a job is done only with all its iterations stored (the
// coordinator trusts the worker's count, branch hardening-limits).

#include <fuzzer/FuzzedDataProvider.h>
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "coordinator_impl.h"
#include "gps/farm/wire.h"
#include "gps/store/writer.h"
#include "sweep_limits.h"

namespace {

namespace fs = std::filesystem;
using gps::server::internal::Coordinator;

// Two experiments × two seeds, two iterations each.
constexpr const char* kSweep =
    "name: fuzz\nseeds: 2\ndefaults:\n  iterations: 2\nexperiments:\n  A: {}\n  B:\n    set:\n"
    "      demonstrations.sub_policy.kind: random\n";

struct Assignment {
  std::string job_id;
  int attempt = 0;
};

class Harness {
 public:
  Harness() {
    static const fs::path dir =
        fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    db_ = dir / ("gps_coordinator_fuzz_" + std::to_string(getpid()) + ".db");
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db_.string() + suffix);
    std::unique_ptr<gps::store::StoreWriter> store;
    if (!gps::store::StoreWriter::Open(db_.string(), {}, &store).ok()) std::abort();
    gps::server::CoordinatorOptions options;
    options.db_path = db_.string();
    options.lease_ms = 60'000;  // no lease expires during one input: runs are reproducible
    options.max_attempts = 2;
    options.group_commit_ms = 0;  // every Pass commits, whatever the time: runs are reproducible
    coordinator_ = std::make_unique<Coordinator>(options, std::move(store),
                                                 gps::server::internal::CurveServerKeys{});
    coordinator_->SetOutboxForTesting(&outbox_);
    gps::farm::Envelope submit;
    submit.mutable_submit()->set_sweep_text(kSweep);
    Deliver("client", submit);
  }

  static std::string Peer(int p) { return std::string("peer-") + static_cast<char>('0' + p); }

  void DeliverFrame(const std::string& routing_id, std::size_t frame_count,
                    const std::string& frame) {
    coordinator_->Receive(routing_id, frame_count, zmq::message_t(frame.data(), frame.size()), "");
    Collect();
  }
  void Deliver(const std::string& routing_id, gps::farm::Envelope envelope) {
    DeliverFrame(routing_id, 1, gps::farm::Encode(std::move(envelope)));
  }
  void Pass() {
    coordinator_->Pass(gps::scheduler::SystemClock().NowMs(), false);
    Collect();
  }

  // An assignment peer `p` holds (or an empty one).
  Assignment Pick(int p, FuzzedDataProvider& in) const {
    auto it = assigned_.find(Peer(p));
    if (it == assigned_.end() || it->second.empty()) return {};
    return it->second[in.ConsumeIntegralInRange<std::size_t>(0, it->second.size() - 1)];
  }

 private:
  // Every reply must decode; an INTERNAL error means a handler threw.
  void Collect() {
    for (const auto& [routing_id, frame] : outbox_) {
      gps::farm::Envelope e;
      const gps::farm::DecodeResult decoded = gps::farm::Decode(frame.data(), frame.size(), &e);
      if (!decoded.ok) {
        std::fprintf(stderr, "the coordinator sent %s an undecodable frame: %s\n",
                     routing_id.c_str(), decoded.message.c_str());
        std::abort();
      }
      if (e.has_error() && e.error().code() == gps::farm::Error::INTERNAL) {
        std::fprintf(stderr, "a handler threw: %s\n", e.error().message().c_str());
        std::abort();
      }
      if (e.has_assign())
        assigned_[routing_id].push_back({e.assign().job_id(), e.assign().attempt()});
    }
    outbox_.clear();
  }

  fs::path db_;
  Coordinator::Outbox outbox_;
  std::unique_ptr<Coordinator> coordinator_;
  std::map<std::string, std::vector<Assignment>> assigned_;
};

// Protobuf refuses strings that are not UTF-8 on the way in; the simulated peers send what a real
// peer's protobuf would.
std::string Utf8(FuzzedDataProvider& in, std::size_t max) {
  std::string s = in.ConsumeRandomLengthString(max);
  for (char& c : s) c = static_cast<char>(c & 0x7f);
  return s;
}

double Real(FuzzedDataProvider& in) {
  switch (in.ConsumeIntegralInRange(0, 3)) {
    case 0: return std::nan("");
    case 1: return in.ConsumeFloatingPoint<double>();
    default: return in.ConsumeIntegralInRange(0, 10) / 4.0;
  }
}

// A plausible iteration (valid for the store unless the input says otherwise), or one parsed from
// the input's bytes.
gps::farm::IterationResult Iteration(FuzzedDataProvider& in) {
  gps::farm::IterationResult r;
  if (in.ConsumeBool()) {
    r.ParseFromString(in.ConsumeRandomLengthString(256));
    if (in.ConsumeBool()) r.set_iteration(in.ConsumeIntegralInRange(0, 3));
    return r;
  }
  r.set_iteration(in.ConsumeIntegralInRange(0, 3));
  r.set_sampler(in.ConsumeBool() ? "sub" : "global");
  r.set_anchor(in.ConsumeBool() ? "sub" : Utf8(in, 8));
  for (int c = in.ConsumeIntegralInRange(0, 2); c > 0; --c) {
    gps::farm::ConditionResult* condition = r.add_conditions();
    for (int i = in.ConsumeIntegralInRange(0, 4); i > 0; --i) {
      condition->add_sample_cost(Real(in));
      condition->add_sample_unstable(in.ConsumeBool());
    }
    condition->set_policy_cost(Real(in));
    condition->set_epsilon(Real(in));
    condition->set_step_mult(in.ConsumeBool() ? 1.0 : Real(in));
    if (in.ConsumeBool()) condition->set_eta(Real(in));
    if (in.ConsumeBool()) condition->set_dual_iterations(in.ConsumeIntegralInRange(-1, 5));
    if (in.ConsumeBool()) condition->set_c_step_status(Utf8(in, 12));
    for (int d = in.ConsumeIntegralInRange(0, 2); d > 0; --d) {
      gps::farm::DistanceCurve* curve = condition->add_sample_distance();
      for (int t = in.ConsumeIntegralInRange(0, 4); t > 0; --t) curve->add_distance_m(Real(in));
    }
  }
  for (int h = in.ConsumeIntegralInRange(0, 1); h > 0; --h) r.add_test()->set_cost(Real(in));
  for (int p = in.ConsumeIntegralInRange(0, 2); p > 0; --p) {
    gps::farm::PhaseSeconds* s = r.add_seconds();
    s->set_phase(in.ConsumeBool() ? "c_step" : Utf8(in, 6));
    s->set_seconds(Real(in));
  }
  return r;
}

// Job id and attempt of an assignment of peer `p`, or fuzz-chosen ones.
void Aim(Harness& h, int p, FuzzedDataProvider& in, std::string* job_id, int* attempt) {
  const Assignment a = h.Pick(p, in);
  if (!a.job_id.empty() && in.ConsumeBool()) {
    *job_id = a.job_id;
    *attempt = in.ConsumeBool() ? a.attempt : in.ConsumeIntegralInRange(-1, 3);
  } else {
    *job_id = Utf8(in, 40);
    *attempt = in.ConsumeIntegralInRange(-1, 3);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  setenv("GPSFARM_LOG", "off", 0);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  Harness h;
  for (int op = 0; op < 48 && in.remaining_bytes() > 0; ++op) {
    const int p = in.ConsumeIntegralInRange(0, 3);
    const std::string peer = Harness::Peer(p);
    gps::farm::Envelope e;
    switch (in.ConsumeIntegralInRange(0, 11)) {
      case 0:  // a frame of any bytes, in a message of 0-3 frames
        h.DeliverFrame(peer, in.ConsumeIntegralInRange<std::size_t>(0, 3),
                       in.ConsumeRandomLengthString(512));
        break;
      case 1: {  // any envelope the input's bytes parse as, aimed at a real job half of the time
        if (!e.ParseFromString(in.ConsumeRandomLengthString(512))) break;
        std::string job_id;
        int attempt = 0;
        Aim(h, p, in, &job_id, &attempt);
        if (e.has_results())
          e.mutable_results()->set_job_id(job_id), e.mutable_results()->set_attempt(attempt);
        if (e.has_finished())
          e.mutable_finished()->set_job_id(job_id), e.mutable_finished()->set_attempt(attempt);
        if (e.has_failed())
          e.mutable_failed()->set_job_id(job_id), e.mutable_failed()->set_attempt(attempt);
        if (e.has_hand_back())
          e.mutable_hand_back()->set_job_id(job_id), e.mutable_hand_back()->set_attempt(attempt);
        h.Deliver(peer, e);
        break;
      }
      case 2: {
        gps::farm::Hello* hello = e.mutable_hello();
        hello->set_worker(in.ConsumeBool() ? "worker-" + std::to_string(p) : Utf8(in, 16));
        hello->set_slots(in.ConsumeIntegralInRange(-1, 3));
        hello->set_draining(in.ConsumeIntegralInRange(0, 7) == 0);
        for (int r = in.ConsumeIntegralInRange(0, 2); r > 0; --r) {
          gps::farm::RunningJob* running = hello->add_running();
          std::string job_id;
          int attempt = 0;
          Aim(h, p, in, &job_id, &attempt);
          running->set_job_id(job_id);
          running->set_attempt(attempt);
          running->set_iterations_done(in.ConsumeIntegralInRange(0, 3));
        }
        h.Deliver(peer, e);
        break;
      }
      case 3: {
        gps::farm::Heartbeat* hb = e.mutable_heartbeat();
        hb->set_draining(in.ConsumeIntegralInRange(0, 7) == 0);
        for (int r = in.ConsumeIntegralInRange(0, 2); r > 0; --r) {
          gps::farm::JobProgress* progress = hb->add_progress();
          std::string job_id;
          int attempt = 0;
          Aim(h, p, in, &job_id, &attempt);
          progress->set_job_id(job_id);
          progress->set_attempt(attempt);
          progress->set_iteration(in.ConsumeIntegralInRange(0, 3));
        }
        h.Deliver(peer, e);
        break;
      }
      case 4:
      case 5: {
        gps::farm::Results* results = e.mutable_results();
        std::string job_id;
        int attempt = 0;
        Aim(h, p, in, &job_id, &attempt);
        results->set_job_id(job_id);
        results->set_attempt(attempt);
        for (int r = in.ConsumeIntegralInRange(1, 3); r > 0; --r)
          *results->add_iterations() = Iteration(in);
        h.Deliver(peer, e);
        break;
      }
      case 6: {
        gps::farm::Finished* finished = e.mutable_finished();
        std::string job_id;
        int attempt = 0;
        Aim(h, p, in, &job_id, &attempt);
        finished->set_job_id(job_id);
        finished->set_attempt(attempt);
        finished->set_iterations(in.ConsumeIntegralInRange(0, 3));
        h.Deliver(peer, e);
        break;
      }
      case 7: {
        std::string job_id;
        int attempt = 0;
        Aim(h, p, in, &job_id, &attempt);
        if (in.ConsumeBool()) {
          e.mutable_failed()->set_job_id(job_id);
          e.mutable_failed()->set_attempt(attempt);
          e.mutable_failed()->set_reason(Utf8(in, 16));
          e.mutable_failed()->set_deterministic(in.ConsumeBool());
        } else {
          e.mutable_hand_back()->set_job_id(job_id);
          e.mutable_hand_back()->set_attempt(attempt);
          e.mutable_hand_back()->set_reason(Utf8(in, 16));
        }
        h.Deliver(peer, e);
        break;
      }
      case 8: {  // a client: a sweep file of the input's text, or the harness's again
        const std::string text = in.ConsumeBool() ? std::string(kSweep) : Utf8(in, 1024);
        if (gps::fuzz::ExpandedJobs(text) > gps::fuzz::kMaxExpandedJobs) break;
        e.mutable_submit()->set_sweep_text(text);
        e.mutable_submit()->set_max_attempts(in.ConsumeIntegralInRange(-1, 3));
        h.Deliver(peer, e);
        break;
      }
      case 9:
        e.mutable_status()->set_sweep(in.ConsumeBool() ? "fuzz" : Utf8(in, 8));
        e.mutable_status()->set_seeds(in.ConsumeBool());
        h.Deliver(peer, e);
        break;
      case 10: {
        std::string job_id;
        int attempt = 0;
        Aim(h, p, in, &job_id, &attempt);
        if (in.ConsumeBool())
          e.mutable_cancel_request()->set_job_id(job_id);
        else
          e.mutable_cancel_request()->set_sweep(in.ConsumeBool() ? "fuzz" : Utf8(in, 8));
        h.Deliver(peer, e);
        break;
      }
      default: h.Pass();
    }
  }
  h.Pass();
  return 0;
}
