#include "gps/scheduler/job_scheduler.h"

#include <chrono>
#include <utility>

#include "gps/base/check.h"

namespace gps::scheduler {

TimeMs SystemClock::NowMs() const {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

const char* ToString(JobPhase phase) {
  switch (phase) {
    case JobPhase::kQueued: return "queued";
    case JobPhase::kRunning: return "running";
    case JobPhase::kDone: return "done";
    case JobPhase::kFailed: return "failed";
    case JobPhase::kCancelled: return "cancelled";
  }
  return "?";
}

bool SchedulerOptions::IsValid(std::string* why) const {
  if (lease_ms <= 0) {
    if (why != nullptr) *why = "lease_ms must be positive";
    return false;
  }
  if (restart_grace_ms && *restart_grace_ms < 0) {
    if (why != nullptr) *why = "restart_grace_ms must not be negative";
    return false;
  }
  return true;
}

JobScheduler::JobScheduler(const Clock& clock, SchedulerOptions options)
    : clock_(clock), options_(std::move(options)) {
  GPS_DEMAND(options_.IsValid(nullptr));
}

bool JobScheduler::Enqueue(const JobSpec& spec) {
  GPS_DEMAND(spec.max_attempts >= 1);
  auto [it, inserted] = jobs_.try_emplace(spec.job_id);
  if (!inserted) return false;
  it->second.spec = spec;
  ToQueue(it->second);
  return true;
}

int JobScheduler::Restore(const std::vector<RestoredJob>& jobs) {
  const TimeMs deadline = clock_.NowMs() + options_.restart_grace_ms.value_or(options_.lease_ms);
  int restored = 0;
  for (const RestoredJob& r : jobs) {
    GPS_DEMAND(r.phase == JobPhase::kQueued || r.phase == JobPhase::kRunning);
    auto [it, inserted] = jobs_.try_emplace(r.spec.job_id);
    if (!inserted) continue;
    ++restored;
    Entry& e = it->second;
    e.spec = r.spec;
    e.current_attempt = r.current_attempt;
    e.attempts_used = r.attempts_used;
    if (r.phase == JobPhase::kRunning) {
      e.phase = JobPhase::kRunning;
      e.worker = r.worker;
      e.deadline = deadline;
      deadlines_.insert({e.deadline, e.spec.job_id});
      running_by_worker_[e.worker].insert(e.spec.job_id);
    } else {
      ToQueue(e);
    }
  }
  return restored;
}

std::vector<Grant> JobScheduler::Lease(const std::string& worker, int free_slots,
                                       const std::set<std::string>* compute_levels) {
  std::vector<Grant> grants;
  const TimeMs now = clock_.NowMs();
  auto next = queue_.begin();
  while (free_slots > 0 && next != queue_.end()) {
    const std::string job_id = next->second;
    Entry& e = jobs_.at(job_id);
    if (compute_levels != nullptr && !e.spec.compute_level.empty() &&
        compute_levels->count(e.spec.compute_level) == 0) {
      ++next;  // stays queued for a worker that runs its level
      continue;
    }
    next = queue_.erase(next);
    --free_slots;
    // Invariant of the queue: only jobs with budget left wait in it.
    GPS_DEMAND(e.attempts_used < e.spec.max_attempts);
    e.phase = JobPhase::kRunning;
    e.current_attempt += 1;
    e.attempts_used += 1;
    e.worker = worker;
    e.deadline = now + options_.lease_ms;
    deadlines_.insert({e.deadline, job_id});
    running_by_worker_[worker].insert(job_id);
    grants.push_back({job_id, e.current_attempt, worker, e.deadline});
  }
  return grants;
}

Decision JobScheduler::Heartbeat(const std::string& job_id, int attempt) {
  Decision d;
  Entry* e = RunningAttempt(job_id, attempt, &d);
  if (e == nullptr) return d;
  deadlines_.erase({e->deadline, job_id});
  e->deadline = clock_.NowMs() + options_.lease_ms;
  deadlines_.insert({e->deadline, job_id});
  d = Describe(*e, attempt, e->worker);
  d.lease_deadline_ms = e->deadline;
  return d;
}

std::vector<LostLease> JobScheduler::Expire(TimeMs now) {
  std::vector<LostLease> lost;
  while (!deadlines_.empty() && deadlines_.begin()->first <= now) {
    const std::string job_id = deadlines_.begin()->second;
    Entry& e = jobs_.at(job_id);
    LostLease l;
    l.job_id = job_id;
    l.attempt = e.current_attempt;
    l.worker = e.worker;
    l.reason = "lease expired: no progress from " + e.worker + " for " +
               std::to_string(options_.lease_ms) + " ms";
    e.reasons.push_back("attempt " + std::to_string(e.current_attempt) + " on " + e.worker + ": " +
                        l.reason);
    StopRunning(e);
    if (e.attempts_used >= e.spec.max_attempts) {
      e.phase = JobPhase::kFailed;
      l.reasons = JoinReasons(e);
    } else {
      ToQueue(e);
    }
    l.phase = e.phase;
    lost.push_back(std::move(l));
  }
  return lost;
}

Decision JobScheduler::Finished(const std::string& job_id, int attempt) {
  Decision d;
  Entry* e = RunningAttempt(job_id, attempt, &d);
  if (e == nullptr) return d;
  const std::string worker = e->worker;
  StopRunning(*e);
  e->phase = JobPhase::kDone;
  return Describe(*e, attempt, worker);
}

Decision JobScheduler::Failed(const std::string& job_id, int attempt, const std::string& reason,
                              FailureKind kind) {
  Decision d;
  Entry* e = RunningAttempt(job_id, attempt, &d);
  if (e == nullptr) return d;
  const std::string worker = e->worker;
  e->reasons.push_back("attempt " + std::to_string(attempt) + " on " + worker + ": " + reason);
  StopRunning(*e);
  if (kind == FailureKind::kDeterministic || e->attempts_used >= e->spec.max_attempts) {
    e->phase = JobPhase::kFailed;
  } else {
    ToQueue(*e);
  }
  return Describe(*e, attempt, worker);
}

Decision JobScheduler::HandBack(const std::string& job_id, int attempt, const std::string& reason) {
  Decision d;
  Entry* e = RunningAttempt(job_id, attempt, &d);
  if (e == nullptr) return d;
  const std::string worker = e->worker;
  // The worker chose to stop (drain): the attempt number is spent (fencing) but not the budget.
  e->attempts_used -= 1;
  e->reasons.push_back("attempt " + std::to_string(attempt) + " on " + worker +
                       ": handed back: " + reason);
  StopRunning(*e);
  ToQueue(*e);
  return Describe(*e, attempt, worker);
}

Decision JobScheduler::Cancel(const std::string& job_id) {
  auto it = jobs_.find(job_id);
  Decision d;
  if (it == jobs_.end()) {
    d.verdict = Verdict::kUnknownJob;
    return d;
  }
  Entry& e = it->second;
  if (e.phase != JobPhase::kQueued && e.phase != JobPhase::kRunning) {
    d = Describe(e, e.current_attempt, "");
    d.verdict = Verdict::kStale;
    return d;
  }
  const bool running = e.phase == JobPhase::kRunning;
  const std::string worker = running ? e.worker : std::string();
  if (running) {
    StopRunning(e);
  } else {
    queue_.erase({e.spec.key, job_id});
  }
  e.phase = JobPhase::kCancelled;
  return Describe(e, running ? e.current_attempt : 0, worker);
}

std::optional<JobView> JobScheduler::Find(const std::string& job_id) const {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return std::nullopt;
  const Entry& e = it->second;
  return JobView{e.spec,   e.phase,    e.current_attempt, e.attempts_used,
                 e.worker, e.deadline, e.reasons};
}

std::vector<Grant> JobScheduler::RunningOn(const std::string& worker) const {
  std::vector<Grant> out;
  const auto held = running_by_worker_.find(worker);
  if (held == running_by_worker_.end()) return out;
  for (const std::string& job_id : held->second) {  // in job id order
    const Entry& e = jobs_.at(job_id);
    out.push_back(Grant{job_id, e.current_attempt, worker, e.deadline});
  }
  return out;
}

int JobScheduler::RunningCountOn(const std::string& worker) const {
  const auto held = running_by_worker_.find(worker);
  return held == running_by_worker_.end() ? 0 : static_cast<int>(held->second.size());
}

std::vector<Grant> JobScheduler::Running() const {
  std::vector<Grant> out;
  out.reserve(deadlines_.size());
  for (const auto& [deadline, job_id] : deadlines_) {
    const Entry& e = jobs_.at(job_id);
    out.push_back(Grant{job_id, e.current_attempt, e.worker, deadline});
  }
  return out;
}

std::optional<TimeMs> JobScheduler::next_deadline_ms() const {
  if (deadlines_.empty()) return std::nullopt;
  return deadlines_.begin()->first;
}

JobScheduler::Entry* JobScheduler::RunningAttempt(const std::string& job_id, int attempt,
                                                  Decision* refusal) {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) {
    refusal->verdict = Verdict::kUnknownJob;
    return nullptr;
  }
  Entry& e = it->second;
  if (e.phase != JobPhase::kRunning || e.current_attempt != attempt) {
    *refusal = Describe(e, attempt, "");
    refusal->verdict = Verdict::kStale;
    return nullptr;
  }
  return &e;
}

void JobScheduler::ToQueue(Entry& e) {
  e.phase = JobPhase::kQueued;
  queue_.insert({e.spec.key, e.spec.job_id});
}

void JobScheduler::StopRunning(Entry& e) {
  deadlines_.erase({e.deadline, e.spec.job_id});
  if (auto held = running_by_worker_.find(e.worker); held != running_by_worker_.end()) {
    held->second.erase(e.spec.job_id);
    if (held->second.empty()) running_by_worker_.erase(held);
  }
  e.worker.clear();
  e.deadline = 0;
}

std::string JobScheduler::JoinReasons(const Entry& e) const {
  std::string all;
  for (const std::string& r : e.reasons) {
    if (!all.empty()) all += "; ";
    all += r;
  }
  return all;
}

Decision JobScheduler::Describe(const Entry& e, int attempt, const std::string& worker) const {
  Decision d;
  d.phase = e.phase;
  d.attempt = attempt;
  d.worker = worker;
  d.lease_deadline_ms = e.deadline;
  if (e.phase == JobPhase::kFailed) d.reasons = JoinReasons(e);
  return d;
}

}  // namespace gps::scheduler
