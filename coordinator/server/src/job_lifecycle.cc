// A job attempt's lifecycle in the coordinator (job_lifecycle.h): restored, granted, renewed,
// and its end. Its results are ResultIngestion's (ingestion.h) until the attempt ends.

#include "job_lifecycle.h"

#include <algorithm>
#include <charconv>
#include <string>
#include <string_view>

#include "gps/base/text.h"
#include "gps/config/sweep.h"
#include "gps/server/coordinator.h"
#include "log.h"

namespace gps::server::internal {

using scheduler::TimeMs;

Status JobLifecycle::ConfigOfJob(const std::string& job_id, config::ExperimentConfig* out) {
  std::string text;
  if (const Status s = store_.reader().JobConfigText(job_id, &text); !s.ok()) {
    return s.code() == Status::Code::kNotFound ? Status::NotFound("job not in the store") : s;
  }
  auto cached = configs_by_text_.find(text);
  if (cached == configs_by_text_.end()) {
    // Bounded: a sweep of thousands of experiments would otherwise keep every configuration it
    // ever granted (tens of kB each); the ones in use are few and parsed again in milliseconds.
    constexpr std::size_t kMaxCachedConfigs = 256;
    if (configs_by_text_.size() >= kMaxCachedConfigs) configs_by_text_.clear();
    config::ExperimentConfig parsed;
    if (const Status s = ParseStoredConfigText(text, &parsed); !s.ok()) {
      return Status::InvalidArgument("stored configuration does not parse: " + s.message());
    }
    cached = configs_by_text_.emplace(text, std::move(parsed)).first;
  }
  *out = cached->second;
  return Status::Ok();
}

scheduler::JobSpec JobLifecycle::SpecOf(const std::string& job_id,
                                        const store::QueuePosition& position, int max_attempts) {
  scheduler::JobSpec spec{
      job_id, {position.sweep_seq, position.experiment_seq, position.seed}, max_attempts, ""};
  // A configuration that does not load keeps no level: granted anywhere, it fails there as
  // "no runnable configuration" (Grant), as before levels existed.
  config::ExperimentConfig config;
  if (ConfigOfJob(job_id, &config).ok()) {
    spec.compute_level = config::ComputeLevelText(config.compute().level());
  }
  return spec;
}

Status JobLifecycle::ExpectedResultsOf(const std::string& job_id, ExpectedResults* out) {
  if (const auto cached = expected_by_job_.find(job_id); cached != expected_by_job_.end()) {
    *out = cached->second;
    return Status::Ok();
  }
  config::ExperimentConfig config;
  if (const Status s = ConfigOfJob(job_id, &config); !s.ok()) return s;
  *out = expected_by_job_.emplace(job_id, ExpectedResults::Of(config)).first->second;
  return Status::Ok();
}

Status JobLifecycle::Restore() {
  std::vector<store::ActiveJob> active;
  if (const Status s = store_.reader().ActiveJobs(&active); !s.ok()) return s;
  std::vector<scheduler::RestoredJob> restored;
  for (const store::ActiveJob& job : active) {
    scheduler::RestoredJob r;
    r.spec = SpecOf(job.job_id, job.position, job.max_attempts);
    r.phase = job.state == store::JobState::kRunning ? scheduler::JobPhase::kRunning
                                                     : scheduler::JobPhase::kQueued;
    r.current_attempt = job.current_attempt;
    r.attempts_used = job.attempts_used;
    r.worker = job.worker;
    restored.push_back(std::move(r));
  }
  scheduler_.Restore(restored);
  return Status::Ok();
}

void JobLifecycle::Enqueue(const std::vector<store::AddedJob>& added) {
  for (const store::AddedJob& job : added) {
    scheduler_.Enqueue(SpecOf(job.job_id, job.position, job.max_attempts));
  }
}

namespace {

// K from a stored configuration text without parsing all of it (status asks for every
// experiment, and a sweep may have thousands): StoredConfigText writes the top-level field as
// the line "iterations: K  # ...". 0 if there is no such line.
int IterationsLine(const std::string& text) {
  constexpr std::string_view kKey = "iterations: ";
  for (std::size_t start = 0; start < text.size();) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    if (text.compare(start, kKey.size(), kKey) == 0) {
      int k = 0;
      const char* first = text.data() + start + kKey.size();
      const auto [ptr, ec] = std::from_chars(first, text.data() + end, k);
      return ec == std::errc() ? k : 0;
    }
    start = end + 1;
  }
  return 0;
}

}  // namespace

int JobLifecycle::IterationsOf(const std::string& sweep, const std::string& experiment,
                               const std::string& job_id) {
  const std::string key = sweep + '\n' + experiment;
  auto it = iterations_per_job_.find(key);
  if (it != iterations_per_job_.end()) return it->second;
  std::string text;
  int iterations = store_.reader().JobConfigText(job_id, &text).ok() ? IterationsLine(text) : 0;
  config::ExperimentConfig config;
  if (iterations <= 0 && ConfigOfJob(job_id, &config).ok()) {
    iterations = config::Resolved(config).iterations();
  }
  iterations_per_job_[key] = iterations;
  return iterations;
}

bool JobLifecycle::Renew(const std::string& job_id, int attempt) {
  return scheduler_.Heartbeat(job_id, attempt).accepted();
}

bool JobLifecycle::Resumes(const std::string& worker, const std::string& job_id, int attempt) {
  const auto view = scheduler_.Find(job_id);
  return view && view->phase == scheduler::JobPhase::kRunning && view->current_attempt == attempt &&
         view->worker == worker && scheduler_.Heartbeat(job_id, attempt).accepted();
}

void JobLifecycle::ProgressAtLeast(const std::string& job_id, int iteration) {
  progress_[job_id] = std::max(progress_[job_id], iteration);
}

void JobLifecycle::Cancelled(const store::CancelledJob& job) {
  const scheduler::Decision d = scheduler_.Cancel(job.job_id);
  progress_.erase(job.job_id);
  ingestion_.Forget(job.job_id);
  if (job.was_running())
    SendCancelToWorker(job.worker, job.job_id, job.attempt, "cancelled");
  else if (d.accepted() && !d.worker.empty())
    SendCancelToWorker(d.worker, job.job_id, d.attempt, "cancelled");
}

void JobLifecycle::SendCancelToWorker(const std::string& worker, const std::string& job_id,
                                      int attempt, const std::string& reason) {
  if (const std::string* routing_id = peers_.RoutingIdOf(worker)) {
    sender_.SendCancel(*routing_id, job_id, attempt, reason);
  }
}

void JobLifecycle::FailUnbelievedAttempt(const std::string& routing_id, const std::string& job_id,
                                         int attempt, const std::string& reason, TimeMs now) {
  Log()->error("job {} {}", job_id, reason);
  const scheduler::Decision d =
      scheduler_.Failed(job_id, attempt, reason, scheduler::FailureKind::kTransient);
  if (d.accepted()) {
    Log()->warn("job {} attempt {} -> {}", job_id, attempt, scheduler::ToString(d.phase));
    PersistEnd(job_id, attempt, d.phase, store::AttemptOutcome::kFailed, reason, now);
  }
  sender_.SendCancel(routing_id, job_id, attempt, reason);
}

bool JobLifecycle::AlreadyFinished(const std::string& job_id, int attempt) {
  store::JobDetail detail;
  return store_.reader().FindJob(job_id, &detail).ok() && detail.state == store::JobState::kDone &&
         detail.current_attempt == attempt;
}

void JobLifecycle::AckClosed(const std::string& routing_id, const std::string& job_id, int attempt,
                             bool finished) {
  farm::Envelope ack;
  ack.mutable_ack()->set_job_id(job_id);
  ack.mutable_ack()->set_attempt(attempt);
  ack.mutable_ack()->set_finished(finished);
  ack.mutable_ack()->set_closed(true);
  sender_.Send(routing_id, std::move(ack));
}

void JobLifecycle::OnFinished(Peer& peer, const farm::Finished& finished, TimeMs now) {
  ingestion_.FlushResults();  // rows before completion
  const auto view = scheduler_.Find(finished.job_id());
  if (view && view->phase == scheduler::JobPhase::kRunning &&
      view->current_attempt == finished.attempt()) {
    // A worker sends Finished only once every result was acknowledged, i.e. stored: the job is
    // done if what is stored is the whole job, whatever count the worker reports.
    ExpectedResults expected;
    std::vector<store::StoredIteration> stored;
    Status checked = ExpectedResultsOf(finished.job_id(), &expected);
    if (checked.ok()) {
      checked = store_.reader().AttemptIterations(finished.job_id(), finished.attempt(),
                                                  /*with_distances=*/false, &stored);
    }
    if (!checked.ok()) {
      // Nothing is decided on a store that cannot be read: the worker repeats Finished.
      Log()->error("checking job {} attempt {}: {}", finished.job_id(), finished.attempt(),
                   checked.ToString());
      return;
    }
    if (const std::string problem = CompletionProblem(stored, expected); !problem.empty()) {
      FailUnbelievedAttempt(peer.routing_id, finished.job_id(), finished.attempt(),
                            "attempt " + std::to_string(finished.attempt()) + " on " + peer.name +
                                " finished (reporting " + std::to_string(finished.iterations()) +
                                " iterations) without its results: " + problem,
                            now);
      return;
    }
    if (const Status s = store_.Complete(finished.job_id(), finished.attempt(), now); !s.ok()) {
      Log()->error("completing job {} attempt {}: {}", finished.job_id(), finished.attempt(),
                   s.ToString());
      return;
    }
    scheduler_.Finished(finished.job_id(), finished.attempt());
    progress_.erase(finished.job_id());
    ingestion_.Forget(finished.job_id());
    Log()->info("job {} done (attempt {} on {})", finished.job_id(), finished.attempt(), peer.name);
    AckClosed(peer.routing_id, finished.job_id(), finished.attempt(), true);
  } else if (AlreadyFinished(finished.job_id(), finished.attempt())) {
    AckClosed(peer.routing_id, finished.job_id(), finished.attempt(), true);
  } else {
    sender_.SendCancel(peer.routing_id, finished.job_id(), finished.attempt(),
                       "attempt superseded or no longer leased");
  }
}

void JobLifecycle::PersistEnd(const std::string& job_id, int attempt, scheduler::JobPhase phase,
                              store::AttemptOutcome outcome, const std::string& reason,
                              TimeMs now) {
  ingestion_.Forget(job_id);
  const Status s = phase == scheduler::JobPhase::kFailed
                       ? store_.Fail(job_id, attempt, outcome, reason, now)
                       : store_.Requeue(job_id, attempt, outcome, reason, now);
  progress_.erase(job_id);
  if (s.ok()) return;
  Log()->error("persisting the end of job {} attempt {}: {}", job_id, attempt, s.ToString());
  // The scheduler has moved on (the job is queued or failed in memory) while the store still says
  // the attempt runs. Only an I/O error passes (a full disk); a fenced or wrong-state answer
  // means the store holds a later truth already.
  if (s.code() == Status::Code::kIoError) {
    unpersisted_ends_[job_id] = UnpersistedEnd{attempt, phase, outcome, reason, now};
  }
}

bool JobLifecycle::PersistUnpersistedEnds() {
  for (auto it = unpersisted_ends_.begin(); it != unpersisted_ends_.end();) {
    const UnpersistedEnd& end = it->second;
    const Status s =
        end.phase == scheduler::JobPhase::kFailed
            ? store_.Fail(it->first, end.attempt, end.outcome, end.reason, end.at_ms)
            : store_.Requeue(it->first, end.attempt, end.outcome, end.reason, end.at_ms);
    if (!s.ok() && s.code() == Status::Code::kIoError) return false;  // still full: later
    if (s.ok()) {
      Log()->info("job {} attempt {}: its end is stored now", it->first, end.attempt);
    } else {
      Log()->warn("job {} attempt {}: its end is not stored ({})", it->first, end.attempt,
                  s.ToString());
    }
    it = unpersisted_ends_.erase(it);
  }
  return true;
}

void JobLifecycle::OnFailed(Peer& peer, const farm::Failed& failed, TimeMs now) {
  ingestion_.FlushResults();
  const std::string worker_reason = Excerpt(failed.reason(), kMaxPeerReason);
  const std::string reason =
      "attempt " + std::to_string(failed.attempt()) + " on " + peer.name + ": " + worker_reason;
  const scheduler::Decision d =
      scheduler_.Failed(failed.job_id(), failed.attempt(), reason,
                        failed.deterministic() ? scheduler::FailureKind::kDeterministic
                                               : scheduler::FailureKind::kTransient);
  if (!d.accepted()) {
    sender_.SendCancel(peer.routing_id, failed.job_id(), failed.attempt(), "attempt not current");
    return;
  }
  Log()->warn("job {} attempt {} failed on {}: {} -> {}", failed.job_id(), failed.attempt(),
              peer.name, worker_reason, scheduler::ToString(d.phase));
  PersistEnd(failed.job_id(), failed.attempt(), d.phase, store::AttemptOutcome::kFailed, reason,
             now);
  AckClosed(peer.routing_id, failed.job_id(), failed.attempt(), false);
}

void JobLifecycle::OnHandBack(Peer& peer, const farm::HandBack& hand_back, TimeMs now) {
  ingestion_.FlushResults();
  const std::string reason = Excerpt(hand_back.reason(), kMaxPeerReason);
  const scheduler::Decision d =
      scheduler_.HandBack(hand_back.job_id(), hand_back.attempt(), reason);
  if (!d.accepted()) {
    AckClosed(peer.routing_id, hand_back.job_id(), hand_back.attempt(), false);
    return;
  }
  Log()->info("job {} attempt {} handed back by {}: {}", hand_back.job_id(), hand_back.attempt(),
              peer.name, reason);
  if (!hand_back.refused_compute_level().empty()) {
    // Its CPU lacks the level (it listed it anyway): no more jobs of that level for it.
    PeerTable::RefuseComputeLevel(peer, hand_back.refused_compute_level());
  }
  PersistEnd(hand_back.job_id(), hand_back.attempt(), scheduler::JobPhase::kQueued,
             store::AttemptOutcome::kHandedBack, reason, now);
  AckClosed(peer.routing_id, hand_back.job_id(), hand_back.attempt(), false);
}

void JobLifecycle::ExpireLeases(TimeMs now) {
  for (const scheduler::LostLease& lost : scheduler_.Expire(now)) {
    Log()->warn("job {} attempt {} on {}: {} -> {}", lost.job_id, lost.attempt, lost.worker,
                lost.reason, scheduler::ToString(lost.phase));
    PersistEnd(lost.job_id, lost.attempt, lost.phase, store::AttemptOutcome::kLost, lost.reason,
               now);
    SendCancelToWorker(lost.worker, lost.job_id, lost.attempt, "lease expired");
    peers_.LeaseLost(lost.worker);
  }
}

void JobLifecycle::GrantAll() {
  if (scheduler_.queued_count() == 0) return;
  if (!unpersisted_ends_.empty() && !PersistUnpersistedEnds()) return;
  for (const std::string& id : peers_.RoutingIds()) {
    if (Peer* peer = peers_.Find(id); peer != nullptr && !Grant(*peer)) return;
    if (scheduler_.queued_count() == 0) return;
  }
}

bool JobLifecycle::Grant(Peer& peer) {
  if (!PeerTable::Grantable(peer)) return true;
  const int free = peer.slots - scheduler_.RunningCountOn(peer.name);
  if (free <= 0) return true;
  const TimeMs now = clock_.NowMs();
  bool refused = false;
  for (const scheduler::Grant& grant : scheduler_.Lease(peer.name, free, &peer.compute_levels)) {
    // After one refusal the rest of this batch goes back unasked: the next tick tries again,
    // instead of every tick spending an attempt number per queued job against a full disk.
    const Status s =
        refused ? Status::Error(Status::Code::kIoError, "an earlier grant was refused")
                : store_.Grant(grant.job_id, grant.attempt, grant.worker, grant.lease_deadline_ms,
                               now, scheduler_.Find(grant.job_id)->spec.compute_level);
    if (!s.ok()) {
      if (!refused) {
        Log()->error("granting job {} attempt {}: {}", grant.job_id, grant.attempt, s.ToString());
      }
      refused = true;
      scheduler_.HandBack(grant.job_id, grant.attempt, "store refused the grant");
      continue;
    }
    config::ExperimentConfig config;
    const Status configured = ConfigOfJob(grant.job_id, &config);
    store::JobDetail detail;
    const Status found = store_.reader().FindJob(grant.job_id, &detail);
    if (!configured.ok() || !found.ok()) {
      const std::string reason = "no runnable configuration: " +
                                 (configured.ok() ? found.ToString() : configured.message());
      const scheduler::Decision d = scheduler_.Failed(grant.job_id, grant.attempt, reason,
                                                      scheduler::FailureKind::kDeterministic);
      PersistEnd(grant.job_id, grant.attempt, d.phase, store::AttemptOutcome::kFailed, reason, now);
      continue;
    }
    farm::Envelope e;
    farm::Assign* assign = e.mutable_assign();
    assign->set_job_id(grant.job_id);
    assign->set_attempt(grant.attempt);
    assign->set_lease_ms(lease_ms_);
    assign->set_sweep(detail.sweep);
    assign->set_experiment(detail.experiment);
    assign->set_seed(static_cast<std::uint64_t>(detail.seed));
    *assign->mutable_config() = config;
    Log()->info("job {} ({} seed {}) attempt {} -> {}", grant.job_id, detail.experiment,
                detail.seed, grant.attempt, peer.name);
    progress_[grant.job_id] = 0;
    if (!sender_.Send(peer.routing_id, std::move(e)))
      return true;  // the lease expires and requeues it
  }
  return !refused;
}

}  // namespace gps::server::internal
