// The coordinator's message handlers: workers' hello, heartbeat and results; clients' submit,
// status and cancel. They dispatch to the components: a job attempt's end (finished, failed,
// handed back) is JobLifecycle's (job_lifecycle.h), results are queued by ResultIngestion
// (ingestion.h).

#include <algorithm>
#include <cstdint>
#include <map>
#include <set>
#include <vector>

#include "coordinator_impl.h"
#include "gps/base/hash.h"
#include "gps/base/text.h"
#include "gps/config/sweep.h"

namespace gps::server::internal {

void Coordinator::Handle(const std::string& routing_id, const farm::Envelope& envelope) {
  const TimeMs now = clock_.NowMs();
  peers_.HeardFrom(routing_id, now);
  switch (envelope.body_case()) {
    case farm::Envelope::kHello: return OnHello(routing_id, envelope.hello(), now);
    case farm::Envelope::kSubmit: return OnSubmit(routing_id, envelope.submit(), now);
    case farm::Envelope::kStatus: return OnStatus(routing_id, envelope.status(), now);
    case farm::Envelope::kCancelRequest:
      return OnCancel(routing_id, envelope.cancel_request(), now);
    default: break;
  }
  Peer* peer = peers_.Find(routing_id);
  if (peer == nullptr) {
    // A worker that was connected to a previous coordinator process: it re-sends Hello on this.
    Refuse(routing_id, farm::Error::UNEXPECTED,
           farm::BodyName(envelope) + " from an unknown worker: send hello first");
    return;
  }
  switch (envelope.body_case()) {
    case farm::Envelope::kHeartbeat: return OnHeartbeat(*peer, envelope.heartbeat());
    case farm::Envelope::kResults: return OnResults(*peer, envelope.results());
    case farm::Envelope::kFinished: return lifecycle_.OnFinished(*peer, envelope.finished(), now);
    case farm::Envelope::kFailed: return lifecycle_.OnFailed(*peer, envelope.failed(), now);
    case farm::Envelope::kHandBack: return lifecycle_.OnHandBack(*peer, envelope.hand_back(), now);
    default:
      Refuse(routing_id, farm::Error::UNEXPECTED,
             "unexpected message '" + farm::BodyName(envelope) + "' for a coordinator");
  }
}

void Coordinator::OnHello(const std::string& routing_id, const farm::Hello& hello, TimeMs now) {
  if (hello.worker().empty() || hello.slots() < 1) {
    Refuse(routing_id, farm::Error::MALFORMED, "hello needs a worker name and slots >= 1");
    return;
  }
  // The name and host go into the log and the store: short printable text only.
  if (hello.compute_levels_size() > 16) {
    Refuse(routing_id, farm::Error::MALFORMED, "hello: more than 16 compute levels");
    return;
  }
  std::vector<const std::string*> texts = {&hello.worker(), &hello.host(),
                                           &hello.software_version()};
  for (const std::string& level : hello.compute_levels()) texts.push_back(&level);
  for (const std::string* text : texts) {
    if (text->size() > kMaxPeerText || !FindTextFault(*text).ok()) {
      Refuse(
          routing_id, farm::Error::MALFORMED,
          "hello: worker name, host, software version and compute levels must be printable UTF-8 of at most " +
              std::to_string(kMaxPeerText) + " bytes, got '" + Excerpt(*text) + "'");
      return;
    }
  }
  Peer& peer = peers_.Connect(routing_id, hello.worker());
  peer.host = hello.host();
  peer.slots = hello.slots();
  peer.draining = hello.draining();
  peer.last_seen_ms = now;
  peer.key_name = user_id_;
  peer.software_version = hello.software_version();
  peer.compute_levels.clear();
  for (const std::string& level : hello.compute_levels()) peer.compute_levels.insert(level);
  if (peer.compute_levels.empty()) peer.compute_levels.insert("baseline");  // an older worker
  if (const Status s =
          store_->TouchWorker(peer.name, peer.host, peer.slots, now, hello.software_version());
      !s.ok()) {
    Log()->warn("worker {}: {}", peer.name, s.ToString());
  }
  Log()->info("worker {} ({}) connected: {} slots, {} running jobs{}{}", peer.name, peer.host,
              peer.slots, hello.running_size(), peer.draining ? ", draining" : "",
              peer.key_name.empty() ? "" : ", CURVE key '" + peer.key_name + "'");
  farm::Envelope welcome;
  welcome.mutable_welcome()->set_lease_ms(options_.lease_ms);
  welcome.mutable_welcome()->set_heartbeat_ms(options_.heartbeat_ms);
  Send(routing_id, std::move(welcome));
  // Re-adopt the attempts the worker still runs if their lease stands; stop the others.
  for (const farm::RunningJob& job : hello.running()) {
    if (lifecycle_.Resumes(peer.name, job.job_id(), job.attempt())) {
      Log()->info("worker {} resumes job {} attempt {} at iteration {}", peer.name, job.job_id(),
                  job.attempt(), job.iterations_done());
    } else if (!lifecycle_.AlreadyFinished(job.job_id(), job.attempt())) {
      SendCancel(routing_id, job.job_id(), job.attempt(), "lease lost: the job was re-leased");
    }
  }
}

void Coordinator::OnHeartbeat(Peer& peer, const farm::Heartbeat& heartbeat) {
  Log()->debug("heartbeat from {}: {} jobs", peer.name, heartbeat.progress_size());
  peer.draining = heartbeat.draining();
  for (const farm::JobProgress& p : heartbeat.progress()) {
    if (lifecycle_.Renew(p.job_id(), p.attempt())) {
      lifecycle_.Progress(p.job_id(), p.iteration());
    } else if (!lifecycle_.AlreadyFinished(p.job_id(), p.attempt())) {
      SendCancel(peer.routing_id, p.job_id(), p.attempt(),
                 "attempt superseded or no longer leased");
    }
  }
  farm::Envelope ack;
  ack.mutable_heartbeat_ack();
  Send(peer.routing_id, std::move(ack));
}

void Coordinator::OnResults(Peer& peer, const farm::Results& results) {
  // Progress of the attempt (renews its lease) and fencing before anything is queued for the store.
  if (!lifecycle_.Renew(results.job_id(), results.attempt())) {
    Log()->warn("refused results of job {} attempt {} from {}: attempt not current",
                Excerpt(results.job_id(), 64), results.attempt(), peer.name);
    SendCancel(peer.routing_id, results.job_id(), results.attempt(),
               "attempt superseded or no longer leased");
    return;
  }
  // Only iterations the job can have are stored: numbered 1..K, with every condition and sample.
  // A worker that sends others will not send the job's results: its attempt ends here.
  ExpectedResults expected;
  if (const Status s = lifecycle_.ExpectedResultsOf(results.job_id(), &expected); !s.ok()) {
    Log()->error("results of job {}: {}", results.job_id(), s.ToString());
    return;  // not acknowledged: the worker re-sends
  }
  int last = 0;
  if (const std::string problem = ingestion_.Add(peer.routing_id, results, expected, &last);
      !problem.empty()) {
    lifecycle_.FailUnbelievedAttempt(peer.routing_id, results.job_id(), results.attempt(),
                                     "attempt " + std::to_string(results.attempt()) + " on " +
                                         peer.name + ": results refused: " + problem,
                                     clock_.NowMs());
    return;
  }
  if (last > 0) lifecycle_.ProgressAtLeast(results.job_id(), last);
}

bool Coordinator::AcknowledgeResent(const std::string& routing_id, const void* frame,
                                    std::size_t size) {
  if (peers_.Find(routing_id) == nullptr) return false;
  return ingestion_.AcknowledgeResent(routing_id, frame, size,
                                      [&](const std::string& job_id, int attempt) {
                                        if (!lifecycle_.Renew(job_id, attempt)) return false;
                                        peers_.HeardFrom(routing_id, clock_.NowMs());
                                        return true;
                                      });
}

void Coordinator::OnSubmit(const std::string& routing_id, const farm::SubmitRequest& request,
                           TimeMs now) {
  farm::Envelope reply;
  farm::SubmitReply* r = reply.mutable_submit_reply();
  config::Sweep sweep;
  try {
    // The client's own name for the file, quoted as an excerpt: it is input too.
    sweep = config::LoadSweepText(
        request.sweep_text(),
        request.source_name().empty() ? "<submitted>" : Excerpt(request.source_name(), 200),
        options_.sweep_limits);
  } catch (const std::exception& e) {
    r->set_ok(false);
    r->set_error(e.what());
    Send(routing_id, std::move(reply));
    return;
  }
  store::SweepSubmission submission;
  submission.name = sweep.name;
  submission.file_text = request.sweep_text();
  submission.spec_hash = Blake2b128Hex(request.sweep_text());
  submission.max_attempts =
      request.max_attempts() > 0 ? request.max_attempts() : options_.max_attempts;
  for (const config::SweepExperiment& experiment : sweep.experiments) {
    store::ExperimentSubmission e;
    e.name = experiment.name;
    for (const std::string& code : experiment.paper_codes) {
      if (!e.paper_code.empty()) e.paper_code += ',';
      e.paper_code += code;
    }
    e.config_text = StoredConfigText(experiment.config);
    e.config_hash = ConfigHash(experiment.config);
    submission.experiments.push_back(std::move(e));
  }
  const std::vector<config::Job> jobs = sweep.Jobs();
  for (const config::Job& job : jobs) {
    submission.experiments[job.experiment_index].jobs.push_back(
        {job.job_id, static_cast<std::int64_t>(job.seed)});
  }
  store::AddSweepResult added;
  if (const Status s = store_->AddSweep(submission, now, &added); !s.ok()) {
    r->set_ok(false);
    r->set_error("sweep '" + sweep.name + "' refused: " + s.ToString());
    Send(routing_id, std::move(reply));
    return;
  }
  lifecycle_.Enqueue(added.added);
  Log()->info("sweep {} submitted: {} new jobs, {} already exist", sweep.name, added.new_jobs,
              added.existing_jobs);
  r->set_ok(true);
  r->set_sweep(sweep.name);
  r->set_new_jobs(added.new_jobs);
  r->set_existing_jobs(added.existing_jobs);
  r->set_total_jobs(static_cast<int>(jobs.size()));
  Send(routing_id, std::move(reply));
}

void Coordinator::OnStatus(const std::string& routing_id, const farm::StatusRequest& request,
                           TimeMs now) {
  farm::Envelope reply;
  farm::StatusReply* r = reply.mutable_status_reply();
  std::vector<store::ExperimentStatus> experiments;
  std::vector<store::JobDetail> running, jobs;
  // Counts and the running jobs' detail only, unless every seed is asked for: the other jobs of
  // a long sweep are most of it, and status is answered on the loop.
  Status s = store_->reader().ExperimentStatuses(request.sweep(), &experiments, &running);
  if (s.ok() && request.seeds()) s = store_->reader().JobDetails(request.sweep(), "", &jobs);
  if (!s.ok()) {
    r->set_ok(false);
    r->set_error(s.ToString());
    Send(routing_id, std::move(reply));
    return;
  }
  std::map<std::string, int> iterations;  // per experiment key
  std::int64_t remaining = 0;             // a queued job's next attempt starts at iteration 1
  for (const store::ExperimentStatus& e : experiments) {
    const int k = lifecycle_.IterationsOf(e.sweep, e.experiment, e.any_job_id);
    iterations[e.sweep + '\n' + e.experiment] = k;
    remaining += static_cast<std::int64_t>(e.queued) * k;
  }
  for (const store::JobDetail& job : running) {
    remaining += std::max(0, iterations[job.sweep + '\n' + job.experiment] - job.last_iteration);
  }
  for (const store::JobDetail& job : jobs) {
    farm::SeedStatus* seed = r->add_seeds();
    seed->set_sweep(job.sweep);
    seed->set_experiment(job.experiment);
    seed->set_seed(static_cast<std::uint64_t>(job.seed));
    seed->set_job_id(job.job_id);
    seed->set_state(store::ToString(job.state));
    seed->set_attempt(job.current_attempt);
    seed->set_attempts_used(job.attempts_used);
    seed->set_max_attempts(job.max_attempts);
    seed->set_worker(job.worker);
    seed->set_iteration(job.last_iteration);
    seed->set_error(job.error);
  }
  for (const store::ExperimentStatus& e : experiments) {
    farm::ExperimentStatus* out = r->add_experiments();
    out->set_sweep(e.sweep);
    out->set_experiment(e.experiment);
    out->set_paper_code(e.paper_code);
    out->set_done(e.done);
    out->set_running(e.running);
    out->set_queued(e.queued);
    out->set_failed(e.failed);
    out->set_cancelled(e.cancelled);
    out->set_iterations_per_job(iterations[e.sweep + '\n' + e.experiment]);
    for (const auto& [seed, iteration] : e.running_iterations) {
      farm::SeedIteration* si = out->add_running_seeds();
      si->set_seed(static_cast<std::uint64_t>(seed));
      si->set_iteration(iteration);
    }
  }
  // Throughput over the last two minutes of ingested iterations.
  constexpr TimeMs kWindowMs = 120'000;
  const std::int64_t count = ingestion_.TakeStoredSince(now - kWindowMs);
  const double span_s = static_cast<double>(std::min(kWindowMs, now - started_ms_)) / 1000.0;
  const double rate = span_s > 0 ? static_cast<double>(count) / span_s : 0.0;
  r->set_ok(true);
  r->set_workers(static_cast<int>(peers_.size()));
  r->set_iterations_per_second(rate);
  r->set_remaining_iterations(remaining);
  r->set_eta_seconds(remaining == 0 ? 0.0
                     : rate > 0     ? static_cast<double>(remaining) / rate
                                    : -1.0);
  Send(routing_id, std::move(reply));
}

void Coordinator::OnCancel(const std::string& routing_id, const farm::CancelRequest& request,
                           TimeMs now) {
  ingestion_.FlushResults();
  farm::Envelope reply;
  farm::CancelReply* r = reply.mutable_cancel_reply();
  std::vector<store::CancelledJob> cancelled;
  Status s;
  if (!request.job_id().empty()) {
    store::CancelledJob one;
    s = store_->CancelJob(request.job_id(), now, &one);
    if (s.ok()) cancelled.push_back(one);
  } else {
    s = store_->CancelSweep(request.sweep(), now, &cancelled);
  }
  if (!s.ok()) {
    r->set_ok(false);
    r->set_error(s.ToString());
    Send(routing_id, std::move(reply));
    return;
  }
  for (const store::CancelledJob& job : cancelled) {
    lifecycle_.Cancelled(job);
  }
  Log()->info("cancelled {} jobs ({})", cancelled.size(),
              request.job_id().empty() ? "sweep " + request.sweep() : "job " + request.job_id());
  r->set_ok(true);
  r->set_cancelled(static_cast<int>(cancelled.size()));
  Send(routing_id, std::move(reply));
}

}  // namespace gps::server::internal
