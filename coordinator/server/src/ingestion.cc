#include "ingestion.h"

#include <algorithm>
#include <chrono>

#include "gps/farm/wire.h"
#include "log.h"

namespace gps::server::internal {

using scheduler::TimeMs;

bool ResultIngestion::Keep(const std::string& routing_id, zmq::message_t frame,
                           const std::string& user_id, bool results) {
  if ((results && inbox_bytes_ + frame.size() > kMaxInboxBytes) ||
      inbox_.size() >= kMaxInboxMessages) {
    // Overload: not read, not acknowledged; the worker sends it again (its resend timer backs
    // off), and the store stays the only judge of what was received.
    ++dropped_results_;
    ++dropped_log_.unlogged;
    const TimeMs now = clock_.NowMs();
    if (now - dropped_log_.logged_ms >= 10'000) {
      Log()->warn(
          "ingestion behind: {} worker messages dropped unread ({} waiting, {} MiB; the "
          "workers send them again)",
          dropped_log_.unlogged, inbox_.size(), inbox_bytes_ >> 20);
      dropped_log_.logged_ms = now;
      dropped_log_.unlogged = 0;
    }
    return false;
  }
  inbox_bytes_ += frame.size();
  inbox_.push_back({routing_id, std::move(frame), user_id});
  return true;
}

bool ResultIngestion::TakeNext(Inbound* out) {
  if (inbox_.empty()) return false;
  *out = std::move(inbox_.front());
  inbox_.pop_front();
  inbox_bytes_ -= out->frame.size();
  return true;
}

bool ResultIngestion::Accepted(const std::string& job_id, int attempt, int iteration,
                               bool* committed) const {
  const auto in = [&](const std::unordered_map<std::string, CommittedIterations>& map) {
    const auto it = map.find(job_id);
    return it != map.end() && it->second.attempt == attempt &&
           it->second.iterations.count(iteration) > 0;
  };
  *committed = in(committed_);
  return *committed || in(pending_by_job_);
}

bool ResultIngestion::AcknowledgeResent(const std::string& routing_id, const void* frame,
                                        std::size_t size, const RenewLease& renew) {
  farm::ResultsHeader header;
  if (!farm::PeekResults(frame, size, &header) || header.iterations.empty()) return false;
  bool committed = false;
  for (int iteration : header.iterations) {
    if (!Accepted(header.job_id, header.attempt, iteration, &committed)) return false;
  }
  // Only a current attempt's message renews its lease (and a superseded one goes the whole way,
  // to be refused with a Cancel).
  if (!renew(header.job_id, header.attempt)) return false;
  farm::Envelope ack;
  DeferredAck deferred{routing_id, header.job_id, header.attempt, {}};
  for (int iteration : header.iterations) {
    Accepted(header.job_id, header.attempt, iteration, &committed);
    if (committed)
      ack.mutable_ack()->add_iterations(iteration);
    else
      deferred.iterations.push_back(iteration);
  }
  if (ack.has_ack()) {
    ack.mutable_ack()->set_job_id(header.job_id);
    ack.mutable_ack()->set_attempt(header.attempt);
    sender_.Send(routing_id, std::move(ack));
  }
  if (!deferred.iterations.empty()) deferred_acks_.push_back(std::move(deferred));
  return true;
}

std::string ResultIngestion::Add(const std::string& routing_id, const farm::Results& results,
                                 const ExpectedResults& expected, int* last) {
  *last = 0;
  PendingBatch pending;
  pending.routing_id = routing_id;
  pending.batch.job_id = results.job_id();
  pending.batch.attempt = results.attempt();
  // Iterations of this attempt committed already (re-sent because their acknowledgement was late
  // or lost) are acknowledged again at once, and those waiting for the commit after it, without
  // being converted, checked or stored again: an acknowledgement says only what the store holds.
  // The others go the whole way.
  farm::Envelope again;
  DeferredAck deferred{routing_id, results.job_id(), results.attempt(), {}};
  int highest = 0;
  for (const farm::IterationResult& r : results.iterations()) {
    bool committed = false;
    if (Accepted(results.job_id(), results.attempt(), r.iteration(), &committed)) {
      if (committed)
        again.mutable_ack()->add_iterations(r.iteration());
      else
        deferred.iterations.push_back(r.iteration());
      continue;
    }
    std::string problem = SamplesPerConditionProblem(r, expected);
    if (problem.empty()) problem = RecordProblem(r, expected);
    if (!problem.empty()) return problem;
    pending.batch.iterations.push_back(r);
    pending.iterations.push_back(r.iteration());
    highest = std::max(highest, r.iteration());
  }
  if (again.has_ack()) {
    again.mutable_ack()->set_job_id(results.job_id());
    again.mutable_ack()->set_attempt(results.attempt());
    sender_.Send(routing_id, std::move(again));
  }
  if (!deferred.iterations.empty()) deferred_acks_.push_back(std::move(deferred));
  if (pending.batch.iterations.empty()) return "";
  // Memory for a flood of batches is bounded: beyond the limit the pending ones are committed now.
  if (pending_by_peer_[routing_id] >= max_pending_batches_) FlushResults();
  ++pending_by_peer_[routing_id];
  CommittedIterations& waiting = pending_by_job_[results.job_id()];
  if (waiting.attempt != results.attempt()) {
    waiting.attempt = results.attempt();
    waiting.iterations.clear();
  }
  waiting.iterations.insert(pending.iterations.begin(), pending.iterations.end());
  if (pending_.empty()) pending_since_ms_ = clock_.NowMs();
  pending_iterations_ += static_cast<int>(pending.iterations.size());
  pending_.push_back(std::move(pending));
  *last = highest;
  return "";
}

bool ResultIngestion::CommitDue(TimeMs now) const {
  return !pending_.empty() &&
         (now - pending_since_ms_ >= group_commit_ms_ || pending_iterations_ >= commit_cap_);
}

std::optional<TimeMs> ResultIngestion::commit_deadline_ms() const {
  if (pending_.empty()) return std::nullopt;
  return pending_since_ms_ + group_commit_ms_;
}

void ResultIngestion::FlushResults() {
  if (pending_.empty()) return;
  std::vector<store::IterationBatch> batches;
  for (const PendingBatch& p : pending_) batches.push_back(p.batch);
  pending_by_peer_.clear();
  const int iterations = pending_iterations_;
  pending_iterations_ = 0;
  std::vector<store::BatchOutcome> outcomes;
  const TimeMs now = clock_.NowMs();
  const auto started = std::chrono::steady_clock::now();
  const Status s = store_.AppendBatches(batches, now, &outcomes);
  if (iterations > 0) {
    // The commit's cost per iteration, smoothed, decides how many the next one may hold.
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started)
            .count();
    const double per_iteration = ms / iterations;
    commit_ms_per_iteration_ = commit_ms_per_iteration_ == 0
                                   ? per_iteration
                                   : 0.8 * commit_ms_per_iteration_ + 0.2 * per_iteration;
    commit_cap_ = commit_ms_per_iteration_ <= 0
                      ? kMaxPendingIterations
                      : static_cast<int>(std::clamp(kCommitBudgetMs / commit_ms_per_iteration_,
                                                    double{kMinCommitIterations},
                                                    double{kMaxPendingIterations}));
  }
  pending_by_job_.clear();
  if (!s.ok()) {
    // Nothing was stored: no ack, the workers re-send after their ack timeout.
    Log()->error("storing {} result batches failed: {}", batches.size(), s.ToString());
    pending_.clear();
    deferred_acks_.clear();
    return;
  }
  for (std::size_t i = 0; i < pending_.size(); ++i) {
    const PendingBatch& p = pending_[i];
    const store::BatchOutcome& outcome = outcomes[i];
    if (outcome.status.ok()) {
      farm::Envelope ack;
      ack.mutable_ack()->set_job_id(p.batch.job_id);
      ack.mutable_ack()->set_attempt(p.batch.attempt);
      for (int it : p.iterations) ack.mutable_ack()->add_iterations(it);
      sender_.Send(p.routing_id, std::move(ack));
      if (committed_.size() >= kMaxRememberedJobs) committed_.clear();
      CommittedIterations& committed = committed_[p.batch.job_id];
      if (committed.attempt != p.batch.attempt) {
        committed.attempt = p.batch.attempt;
        committed.iterations.clear();
      }
      committed.iterations.insert(p.iterations.begin(), p.iterations.end());
      ingested_.push_back({now, outcome.inserted});
    } else if (outcome.status.code() == Status::Code::kFenced) {
      sender_.SendCancel(p.routing_id, p.batch.job_id, p.batch.attempt, outcome.status.message());
    } else {
      // Invalid rows (the store validates every record): re-sending them would be refused again
      // forever while the heartbeats keep the lease alive, so the attempt ends here as failed
      // (transient: another worker, perhaps of another build, may send valid rows) and the
      // worker is told to stop.
      refuse_(p.routing_id, p.batch.job_id, p.batch.attempt,
              "attempt " + std::to_string(p.batch.attempt) +
                  ": results refused by the store: " + outcome.status.message(),
              now);
    }
  }
  pending_.clear();
  // Re-sent iterations that waited for this commit: acknowledged if it stored them.
  for (DeferredAck& d : deferred_acks_) {
    farm::Envelope ack;
    bool committed = false;
    for (int iteration : d.iterations) {
      if (Accepted(d.job_id, d.attempt, iteration, &committed) && committed) {
        ack.mutable_ack()->add_iterations(iteration);
      }
    }
    if (!ack.has_ack()) continue;
    ack.mutable_ack()->set_job_id(d.job_id);
    ack.mutable_ack()->set_attempt(d.attempt);
    sender_.Send(d.routing_id, std::move(ack));
  }
  deferred_acks_.clear();
}

std::int64_t ResultIngestion::StoredSince(TimeMs since) const {
  std::int64_t stored = 0;
  for (const auto& [t, n] : ingested_) {
    if (t >= since) stored += n;
  }
  return stored;
}

std::int64_t ResultIngestion::TakeStoredSince(TimeMs since) {
  while (!ingested_.empty() && ingested_.front().first < since) ingested_.pop_front();
  std::int64_t count = 0;
  for (const auto& [t, n] : ingested_) count += n;
  return count;
}

}  // namespace gps::server::internal
