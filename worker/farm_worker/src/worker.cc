#include "gps/farm_worker/worker.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <deque>
#include <iterator>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "gps/base/log.h"
#include "gps/base/status.h"
#include "gps/base/version.h"
#include "gps/config/experiment.h"
#include "gps/farm/curve.h"
#include "gps/farm/poll.h"
#include "gps/farm/wire.h"
#include "gps/mdgps/mdgps.h"

namespace gps::farm_worker {

namespace {

using farm::PollIgnoringSignals;

using TimeMs = std::int64_t;

// Signals received, by kind (docs/farm-guide.md, "Stopping a worker"): SIGTERM hands the running
// jobs back at once (a batch scheduler's "you have seconds"), SIGINT drains and a second SIGINT
// hands back (Ctrl-C at a terminal), SIGUSR1 drains (Slurm's --signal warning before a time limit).
std::atomic<int> g_terms{0};
std::atomic<int> g_interrupts{0};
std::atomic<int> g_drain_requests{0};
// C linkage puts the name in the global symbol table despite the unnamed namespace: keep it unique.
extern "C" void GpsFarmWorkerOnSignal(int signal) {
  if (signal == SIGTERM) {
    g_terms.fetch_add(1);
  } else if (signal == SIGINT) {
    g_interrupts.fetch_add(1);
  } else {
    g_drain_requests.fetch_add(1);
  }
}

TimeMs NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::shared_ptr<spdlog::logger> Log() {
  static const std::shared_ptr<spdlog::logger> logger = ProcessLogger("worker");
  return logger;
}

// A Results message holds at most this many iterations, and stops growing once it passes
// kResultsMessageBytes (far below the coordinator's --max-message-bytes, 64 MiB by default).
constexpr int kMaxIterationsPerMessage = 16;
constexpr std::size_t kResultsMessageBytes = 1 << 20;
// Results messages of one job in flight before their acknowledgement: the rest of a long spool
// (after an outage) follows as the acknowledgements come, instead of all of it at every resend.
// Below the coordinator's --max-pending-batches (64) for a worker of up to 8 slots.
constexpr int kMaxUnackedMessages = 8;
constexpr std::size_t kWindowIterations = kMaxUnackedMessages * kMaxIterationsPerMessage;
// The resend timer backs off up to this many times WorkerOptions::resend_ms while nothing is
// acknowledged.
constexpr TimeMs kMaxResendFactor = 8;

// One assigned attempt. The training thread writes only the fields under `mutex`.
struct Job {
  farm::Assign assign;
  std::thread thread;
  std::atomic<bool> stop{false};

  std::mutex mutex;
  std::deque<farm::IterationResult> produced;  // not yet moved to the spool
  int iterations_done = 0;
  TimeMs last_progress_ms = 0;
  bool ended = false;
  JobOutcome outcome;

  // Main thread only.
  std::map<int, farm::IterationResult> spool;  // sent or not, waiting for the coordinator's ack
  int last_acked = 0;
  int sent_through = 0;     // highest iteration sent on this connection
  TimeMs last_sent_ms = 0;  // last Results / Finished / Failed / HandBack send
  // Unacknowledged results (or the end) go out again resend_wait_ms after the last send: the
  // worker's resend_ms, doubled per re-send that brought no acknowledgement, at most eight
  // times that, with jitter (farm::ResendDelayMs); an acknowledgement starts it over.
  TimeMs resend_wait_ms = 0;
  int resends = 0;
  bool new_results = false;   // produced and in the window, not sent yet
  bool cancelled = false;     // the coordinator took it away: drop it without reporting
  bool hand_back = false;     // we give it back (SIGTERM, a second SIGINT): report HandBack
  bool closing_sent = false;  // Finished / Failed / HandBack sent at least once
  std::string key() const { return assign.job_id() + "#" + std::to_string(assign.attempt()); }
};

class Worker {
 public:
  Worker(const WorkerOptions& options, farm::CurveClientKeys curve, JobRunner& runner)
      : options_(options), curve_(std::move(curve)), runner_(runner) {
    if (options_.slots <= 0) options_.slots = std::max(1u, std::thread::hardware_concurrency());
    if (options_.name.empty()) {
      char host[256] = {};
      gethostname(host, sizeof host - 1);
      host_ = host;
      options_.name = host_ + ":" + std::to_string(getpid());
    } else {
      char host[256] = {};
      gethostname(host, sizeof host - 1);
      host_ = host;
    }
    // The compute levels this CPU runs (docs/farm-guide.md "Compute levels"); for a level it
    // lacks, the reason, which a job of that level is refused with.
    for (const config::ComputeConfig::Level level : config::AllComputeLevels()) {
      const std::string name = config::ComputeLevelText(level);
      config::ExperimentConfig probe;
      probe.mutable_compute()->set_level(level);
      Status runs = mdgps::CheckComputeLevelOf(probe);
      if (runs.ok() && !options_.pretend_levels.empty() &&
          std::find(options_.pretend_levels.begin(), options_.pretend_levels.end(), name) ==
              options_.pretend_levels.end()) {
        runs = Status::InvalidArgument("not among this worker's --pretend-levels");
      }
      if (runs.ok()) {
        levels_.push_back(name);
      } else {
        lacked_levels_[name] = "compute.level " + name + ": " + runs.message();
      }
    }
  }

  // Whether training threads may still run: jobs handed back while exiting are not joined.
  bool LeavesThreadsRunning() const { return exiting_; }

  Status Run() {
    const std::string security =
        curve_.enabled() ? " (CURVE, public key " + curve_.public_key + ")" : std::string();
    Log()->info("worker {} with {} slots, coordinator {}{}", options_.name, options_.slots,
                options_.connect, security);
    if (!curve_.enabled() && !farm::IsLoopbackEndpoint(options_.connect)) {
      Log()->warn(
          "connecting to {} without CURVE keys: traffic is neither encrypted nor "
          "authenticated (give --curve-secret and --server-key)",
          options_.connect);
    }
    Connect();
    while (true) {
      if (g_terms.load() > 0) return HandBackAllAndExit("SIGTERM");
      const int interrupts = g_interrupts.load();
      if (interrupts >= 2) return HandBackAllAndExit("second SIGINT");
      if (!draining_ && (interrupts == 1 || g_drain_requests.load() > 0)) {
        draining_ = true;
        Log()->info(
            "{}: draining (no new jobs; {} running finish; SIGTERM or a second SIGINT hands "
            "them back)",
            interrupts == 1 ? "SIGINT" : "SIGUSR1", jobs_.size());
        SendHeartbeat();
      }
      if (draining_ && jobs_.empty()) {
        Log()->info("drained: exiting");
        return Status::Ok();
      }
      if (!refused_.ok()) return refused_;

      const TimeMs now = NowMs();
      if (socket_ == nullptr) {
        if (now >= reconnect_at_ms_) Connect();
      } else if (now - last_heard_ms_ > options_.coordinator_timeout_ms) {
        Log()->warn("no reply from the coordinator for {} ms: reconnecting in {} ms",
                    now - last_heard_ms_, backoff_ms_);
        Disconnect();
        continue;
      }
      if (socket_ != nullptr) {
        std::vector<zmq::pollitem_t> items = {{socket_->handle(), 0, ZMQ_POLLIN, 0}};
        if (watch_) items.push_back({watch_->handle(), 0, ZMQ_POLLIN, 0});
        PollIgnoringSignals(items, std::chrono::milliseconds(50));
        if (watch_ && (items[1].revents & ZMQ_POLLIN)) CheckHandshake();
        if (items[0].revents & ZMQ_POLLIN) DrainSocket();
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      ServiceJobs();
      if (socket_ != nullptr && NowMs() - last_heartbeat_ms_ >= options_.heartbeat_ms) {
        SendHeartbeat();
      }
    }
  }

 private:
  // ---- connection ---------------------------------------------------------------------------

  void Connect() {
    socket_ = std::make_unique<zmq::socket_t>(context_, zmq::socket_type::dealer);
    socket_->set(zmq::sockopt::linger, 0);
    socket_->set(zmq::sockopt::reconnect_ivl, 250);
    farm::ApplyCurveClient(socket_->handle(), curve_);
    watch_ = std::make_unique<farm::HandshakeWatch>(context_.handle(), socket_->handle());
    handshake_failure_logged_ = false;
    socket_->connect(options_.connect);
    last_heard_ms_ = NowMs();  // the timeout counts from the attempt
    welcomed_ = false;
    SendHello();
  }

  // Logs a failed security handshake once per socket (libzmq retries it; so do our reconnects).
  void CheckHandshake() {
    const std::string failure = watch_->TakeFailure();
    if (failure.empty() || handshake_failure_logged_) return;
    handshake_failure_logged_ = true;
    if (curve_.enabled()) {
      Log()->error("{}; our public key is {}", failure, curve_.public_key);
    } else {
      Log()->error("{}", failure);
    }
  }

  void Disconnect() {
    watch_.reset();
    socket_.reset();
    welcomed_ = false;
    // Exponential back-off with jitter (zguide Paranoid Pirate: 1 s .. 32 s; shorter here).
    std::uniform_int_distribution<TimeMs> jitter(0, backoff_ms_ / 4);
    reconnect_at_ms_ = NowMs() + backoff_ms_ + jitter(jitter_rng_);
    backoff_ms_ = std::min(backoff_ms_ * 2, options_.max_backoff_ms);
  }

  void Send(farm::Envelope envelope) {
    if (socket_ == nullptr) return;
    const std::string bytes = farm::Encode(std::move(envelope));
    // A DEALER blocks only at its HWM; dontwait turns that into a dropped message, which the
    // resend timers cover.
    if (!socket_->send(zmq::buffer(bytes), zmq::send_flags::dontwait)) {
      Log()->warn("send would block; will retry");
    }
  }

  void SendHello() {
    farm::Envelope e;
    farm::Hello* hello = e.mutable_hello();
    hello->set_worker(options_.name);
    hello->set_host(host_);
    hello->set_software_version(SoftwareVersion());
    hello->set_slots(options_.slots);
    hello->set_draining(draining_);
    for (const std::string& level :
         options_.advertise_levels.empty() ? levels_ : options_.advertise_levels) {
      hello->add_compute_levels(level);
    }
    for (auto& [key, job] : jobs_) {
      if (job->cancelled) continue;
      farm::RunningJob* running = hello->add_running();
      running->set_job_id(job->assign.job_id());
      running->set_attempt(job->assign.attempt());
      running->set_last_acked_iteration(job->last_acked);
      std::lock_guard lock(job->mutex);
      running->set_iterations_done(job->iterations_done);
    }
    Send(std::move(e));
  }

  void SendHeartbeat() {
    last_heartbeat_ms_ = NowMs();
    farm::Envelope e;
    farm::Heartbeat* hb = e.mutable_heartbeat();
    hb->set_draining(draining_);
    hb->set_free_slots(draining_ ? 0 : options_.slots - LeasedJobs());
    const TimeMs now = NowMs();
    for (auto& [key, job] : jobs_) {
      if (job->cancelled) continue;
      std::lock_guard lock(job->mutex);
      // Application-level liveness: a job whose training thread stopped advancing no longer renews
      // its lease. An ended job still does while its end is being reported.
      if (!job->ended && now - job->last_progress_ms > options_.stall_ms) continue;
      farm::JobProgress* p = hb->add_progress();
      p->set_job_id(job->assign.job_id());
      p->set_attempt(job->assign.attempt());
      p->set_iteration(job->iterations_done);
    }
    Send(std::move(e));
  }

  // ---- incoming -----------------------------------------------------------------------------

  void DrainSocket() {
    while (socket_ != nullptr) {
      zmq::message_t message;
      if (!socket_->recv(message, zmq::recv_flags::dontwait)) return;
      last_heard_ms_ = NowMs();
      if (message.more()) {
        Log()->warn("multi-frame message from the coordinator ignored");
        while (message.more() && socket_->recv(message, zmq::recv_flags::dontwait)) {
        }
        continue;
      }
      farm::Envelope envelope;
      const farm::DecodeResult decoded = farm::Decode(message.data(), message.size(), &envelope);
      if (!decoded.ok) {
        Log()->error("refused message from the coordinator: {}", decoded.message);
        if (decoded.code == farm::Error::VERSION_MISMATCH) {
          refused_ = Status::Error(Status::Code::kVersionMismatch, decoded.message);
        }
        continue;
      }
      Handle(envelope);
    }
  }

  Job* FindJob(const std::string& job_id, int attempt) {
    auto it = jobs_.find(job_id + "#" + std::to_string(attempt));
    return it == jobs_.end() ? nullptr : it->second.get();
  }

  void Handle(const farm::Envelope& envelope) {
    switch (envelope.body_case()) {
      case farm::Envelope::kWelcome:
        welcomed_ = true;
        backoff_ms_ = 250;
        // Replay everything unacknowledged on the new connection.
        for (auto& [key, job] : jobs_) {
          job->last_sent_ms = 0;
          job->sent_through = 0;  // nothing has been sent on this connection
          job->resends = 0;
        }
        break;
      case farm::Envelope::kHeartbeatAck: break;
      case farm::Envelope::kAssign: OnAssign(envelope.assign()); break;
      case farm::Envelope::kAck: OnAck(envelope.ack()); break;
      case farm::Envelope::kCancel: {
        const farm::Cancel& c = envelope.cancel();
        if (Job* job = FindJob(c.job_id(), c.attempt())) {
          Log()->warn("job {} attempt {} taken away: {}", c.job_id(), c.attempt(), c.reason());
          job->cancelled = true;
          job->stop = true;
        }
        break;
      }
      case farm::Envelope::kError: {
        const farm::Error& error = envelope.error();
        if (error.code() == farm::Error::UNEXPECTED && !hello_pending_) {
          // A restarted coordinator does not know this connection: introduce ourselves again.
          Log()->info("coordinator does not know this worker ({}): sending hello", error.message());
          SendHello();
          hello_pending_ = true;
        } else if (error.code() == farm::Error::VERSION_MISMATCH) {
          Log()->error("coordinator refused us: {}", error.message());
          refused_ = Status::Error(Status::Code::kVersionMismatch, error.message());
        } else if (error.code() != farm::Error::UNEXPECTED) {
          Log()->error("coordinator error: {}", error.message());
        }
        break;
      }
      default:
        Log()->warn("unexpected message '{}' from the coordinator ignored",
                    farm::BodyName(envelope));
    }
    if (envelope.body_case() == farm::Envelope::kWelcome) hello_pending_ = false;
  }

  // Jobs that hold a slot in the coordinator's view: a cancelled attempt whose thread is still
  // stopping does not. Counting it made the worker hand back every job the coordinator granted to
  // the freed slot, and the coordinator grant it again at once, a new attempt each time, until the
  // thread ended (hundreds of attempts, found by the soak test).
  int LeasedJobs() const {
    return static_cast<int>(std::count_if(
        jobs_.begin(), jobs_.end(), [](const auto& entry) { return !entry.second->cancelled; }));
  }

  void OnAssign(const farm::Assign& assign) {
    const bool full = LeasedJobs() >= options_.slots;
    if (draining_ || full || FindJob(assign.job_id(), assign.attempt()) != nullptr) {
      farm::Envelope e;
      e.mutable_hand_back()->set_job_id(assign.job_id());
      e.mutable_hand_back()->set_attempt(assign.attempt());
      e.mutable_hand_back()->set_reason(draining_ ? "worker draining" : "no free slot");
      Send(std::move(e));
      return;
    }
    // A job at a level this CPU lacks is refused, not run (its bits would be another level's,
    // or it would die of an illegal instruction): handed back, so the attempt is not charged.
    const std::string level = config::ComputeLevelText(assign.config().compute().level());
    if (const auto lacked = lacked_levels_.find(level); lacked != lacked_levels_.end()) {
      Log()->warn("job {} attempt {}: refused: {}", assign.job_id(), assign.attempt(),
                  lacked->second);
      farm::Envelope e;
      e.mutable_hand_back()->set_job_id(assign.job_id());
      e.mutable_hand_back()->set_attempt(assign.attempt());
      e.mutable_hand_back()->set_reason("refused: " + lacked->second);
      e.mutable_hand_back()->set_refused_compute_level(level);
      Send(std::move(e));
      return;
    }
    auto job = std::make_unique<Job>();
    job->assign = assign;
    job->last_progress_ms = NowMs();
    Job* raw = job.get();
    Log()->info("job {} ({} seed {}) attempt {}: starting", assign.job_id(), assign.experiment(),
                assign.seed(), assign.attempt());
    raw->thread = std::thread([raw, this] {
      JobOutcome outcome = runner_.Run(
          raw->assign,
          [raw](farm::IterationResult result) {
            std::lock_guard lock(raw->mutex);
            raw->iterations_done = result.iteration();
            raw->last_progress_ms = NowMs();
            raw->produced.push_back(std::move(result));
          },
          [raw] { return raw->stop.load(); });
      std::lock_guard lock(raw->mutex);
      raw->outcome = std::move(outcome);
      raw->ended = true;
    });
    jobs_.emplace(raw->key(), std::move(job));
  }

  void OnAck(const farm::Ack& ack) {
    Job* job = FindJob(ack.job_id(), ack.attempt());
    if (job == nullptr) return;
    for (int iteration : ack.iterations()) {
      if (job->spool.erase(iteration) > 0) job->resends = 0;
      job->last_acked = std::max(job->last_acked, iteration);
    }
    // What comes next (the spool's next window, or Finished) goes out now.
    if (job->spool.empty() || job->spool.begin()->first > job->sent_through) job->last_sent_ms = 0;
    if (ack.closed()) {
      Log()->info("job {} attempt {}: {} acknowledged", ack.job_id(), ack.attempt(),
                  ack.finished() ? "finished" : "closed");
      Remove(job);
    }
  }

  void Remove(Job* job) {
    job->stop = true;
    auto it = jobs_.find(job->key());
    if (exiting_) {
      Abandon(it);
      return;
    }
    if (job->thread.joinable()) job->thread.join();
    jobs_.erase(it);
  }

  // While handing back to exit: the training thread may be inside an iteration for seconds, so it
  // is not waited for; its Job stays alive (it writes to it) until the process ends.
  void Abandon(std::map<std::string, std::unique_ptr<Job>>::iterator it) {
    if (it->second->thread.joinable()) it->second->thread.detach();
    abandoned_.push_back(std::move(it->second));
    jobs_.erase(it);
  }

  // ---- jobs ---------------------------------------------------------------------------------

  void ServiceJobs() {
    const TimeMs now = NowMs();
    std::vector<Job*> finished_locally;
    for (auto& [key, job_ptr] : jobs_) {
      Job& job = *job_ptr;
      bool ended = false;
      JobOutcome outcome;
      {
        std::lock_guard lock(job.mutex);
        while (!job.produced.empty()) {
          farm::IterationResult r = std::move(job.produced.front());
          job.produced.pop_front();
          const int iteration = r.iteration();
          job.spool.emplace(iteration, std::move(r));
          // New results go out now if they fall in the window in flight; later ones wait for the
          // acknowledgements of the earlier ones.
          if (job.spool.size() <= kWindowIterations) job.new_results = true;
        }
        ended = job.ended;
        outcome = job.outcome;
      }
      if (job.cancelled) {
        if (ended) finished_locally.push_back(&job);
        continue;
      }
      if (!welcomed_) continue;  // the spool waits for a connection
      const bool due = now - job.last_sent_ms >= job.resend_wait_ms;
      if (!job.spool.empty() && (due || job.new_results)) {
        // New results go out alone; the timer sends everything unacknowledged again (the
        // coordinator may be behind: sending all of it at every new iteration multiplied what
        // an overloaded coordinator had to read, docs/farm-guide.md "How far one coordinator
        // goes").
        const bool again = due && job.spool.begin()->first <= job.sent_through;
        SendResults(job, again ? 0 : job.sent_through);
        if (again) ++job.resends;
        Sent(job, now);
        continue;
      }
      if (!job.spool.empty()) continue;
      // Everything acknowledged: report the end (after the results, so the store has every row).
      if (job.hand_back || (ended && outcome.kind == JobOutcome::Kind::kStopped)) {
        if (due) {
          farm::Envelope e;
          e.mutable_hand_back()->set_job_id(job.assign.job_id());
          e.mutable_hand_back()->set_attempt(job.assign.attempt());
          e.mutable_hand_back()->set_reason("worker shutting down");
          Send(std::move(e));
          if (job.closing_sent) ++job.resends;
          job.closing_sent = true;
          Sent(job, now);
        }
      } else if (ended && due) {
        farm::Envelope e;
        if (outcome.kind == JobOutcome::Kind::kCompleted) {
          e.mutable_finished()->set_job_id(job.assign.job_id());
          e.mutable_finished()->set_attempt(job.assign.attempt());
          std::lock_guard lock(job.mutex);
          e.mutable_finished()->set_iterations(job.iterations_done);
        } else {
          e.mutable_failed()->set_job_id(job.assign.job_id());
          e.mutable_failed()->set_attempt(job.assign.attempt());
          e.mutable_failed()->set_reason(outcome.message);
          e.mutable_failed()->set_deterministic(outcome.deterministic);
          if (!job.closing_sent) {
            Log()->warn("job {} attempt {} failed: {}", job.assign.job_id(), job.assign.attempt(),
                        outcome.message);
          }
        }
        if (job.closing_sent) ++job.resends;
        job.closing_sent = true;
        Send(std::move(e));
        Sent(job, now);
      }
    }
    for (Job* job : finished_locally) Remove(job);
  }

  void Sent(Job& job, TimeMs now) {
    job.last_sent_ms = now;
    job.new_results = false;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    job.resend_wait_ms = farm::ResendDelayMs(options_.resend_ms, job.resends,
                                             kMaxResendFactor * options_.resend_ms, u(jitter_rng_));
  }

  // The iterations after `after` among the first kWindowIterations of the spool (the oldest
  // first), in at most kMaxUnackedMessages messages.
  void SendResults(Job& job, int after) {
    if (job.spool.empty()) return;
    const int last =
        std::prev(std::next(job.spool.begin(), static_cast<std::ptrdiff_t>(
                                                   std::min(job.spool.size(), kWindowIterations))))
            ->first;
    auto it = job.spool.upper_bound(after);
    for (int messages = 0;
         messages < kMaxUnackedMessages && it != job.spool.end() && it->first <= last; ++messages) {
      farm::Envelope e;
      farm::Results* results = e.mutable_results();
      results->set_job_id(job.assign.job_id());
      results->set_attempt(job.assign.attempt());
      std::size_t bytes = 0;
      for (int n = 0; n < kMaxIterationsPerMessage && it != job.spool.end() && it->first <= last &&
                      bytes < kResultsMessageBytes;
           ++n, ++it) {
        bytes += it->second.ByteSizeLong();
        *results->add_iterations() = it->second;
        job.sent_through = std::max(job.sent_through, it->first);
      }
      Send(std::move(e));
    }
  }

  Status HandBackAllAndExit(const char* why) {
    Log()->warn("{}: handing back {} running jobs now", why, jobs_.size());
    hand_back_reason_ = std::string("worker stopped by ") + why;
    // Draining first, in the same stream before the hand-backs: the coordinator grants nothing more
    // to this worker (it would otherwise give the requeued jobs straight back to their free slots),
    // and an Assign already on its way is handed back as "worker draining".
    draining_ = true;
    exiting_ = true;
    SendHeartbeat();
    for (auto& [key, job] : jobs_) {
      job->stop = true;
      job->hand_back = true;
      job->last_sent_ms = 0;
    }
    // Hand-backs go out once the acknowledged spool allows it; wait a bounded time for the acks.
    const TimeMs deadline = NowMs() + 3'000;
    while (!jobs_.empty() && NowMs() < deadline && socket_ != nullptr) {
      std::vector<zmq::pollitem_t> items = {{socket_->handle(), 0, ZMQ_POLLIN, 0}};
      PollIgnoringSignals(items, std::chrono::milliseconds(50));
      if (items[0].revents & ZMQ_POLLIN) DrainSocket();
      ServiceJobsForHandBack();
      if (socket_ != nullptr && NowMs() - last_heartbeat_ms_ >= options_.heartbeat_ms) {
        SendHeartbeat();
      }
    }
    if (jobs_.empty()) {
      Log()->info("every job handed back: exiting");
    } else {
      Log()->warn("exiting with {} hand-backs not acknowledged (those jobs' leases expire)",
                  jobs_.size());
    }
    // Training threads may be inside an iteration; they hold no external resources, so the
    // process ends without waiting for them (RunWorker leaves this object to them).
    return Status::Ok();
  }

  void ServiceJobsForHandBack() {
    // Same as ServiceJobs, but jobs are removed on the HandBack ack instead of being joined when
    // their thread ends (OnAck joins; a thread mid-iteration is left running: RunWorker).
    const TimeMs now = NowMs();
    for (auto& [key, job] : jobs_) {
      if (!welcomed_ || now - job->last_sent_ms < options_.resend_ms) continue;
      farm::Envelope e;
      e.mutable_hand_back()->set_job_id(job->assign.job_id());
      e.mutable_hand_back()->set_attempt(job->assign.attempt());
      e.mutable_hand_back()->set_reason(hand_back_reason_);
      Send(std::move(e));
      job->last_sent_ms = now;
    }
    for (auto it = jobs_.begin(); it != jobs_.end();) {
      auto next = std::next(it);
      if (it->second->cancelled) Abandon(it);
      it = next;
    }
  }

  WorkerOptions options_;
  farm::CurveClientKeys curve_;
  JobRunner& runner_;
  std::string host_;
  zmq::context_t context_{1};
  std::unique_ptr<zmq::socket_t> socket_;
  std::unique_ptr<farm::HandshakeWatch> watch_;  // the current socket's failed handshakes
  bool handshake_failure_logged_ = false;
  std::map<std::string, std::unique_ptr<Job>> jobs_;  // by "job#attempt"
  std::vector<std::unique_ptr<Job>> abandoned_;       // detached while exiting (Abandon)
  bool exiting_ = false;                              // handing back to exit
  bool welcomed_ = false;
  bool hello_pending_ = false;
  bool draining_ = false;
  std::string hand_back_reason_;
  std::vector<std::string> levels_;                   // compute levels it runs
  std::map<std::string, std::string> lacked_levels_;  // the others, with the reason
  // Ok, or why the coordinator will never take this worker (another protocol version): Run ends.
  Status refused_;
  TimeMs last_heard_ms_ = 0;
  TimeMs last_heartbeat_ms_ = 0;
  TimeMs reconnect_at_ms_ = 0;
  TimeMs backoff_ms_ = 250;
  std::minstd_rand jitter_rng_{static_cast<unsigned>(getpid())};  // timing only, not results
};

}  // namespace

bool WorkerOptions::IsValid(std::string* why) const {
  if (connect.empty())
    *why = "--connect: an endpoint is required";
  else if (slots < 0)
    *why = "--slots: must be >= 1 (or 0 for the number of cores)";
  else if (heartbeat_ms < 10)
    *why = "--heartbeat-ms: must be >= 10";
  else if (coordinator_timeout_ms < 2 * heartbeat_ms)
    *why = "--coordinator-timeout-ms: must be at least two heartbeats";
  else if (max_backoff_ms < 250)
    *why = "--max-backoff-ms: must be >= 250 (the first back-off)";
  else
    return true;
  return false;
}

Status RunWorker(const WorkerOptions& options, JobRunner& runner) {
  std::string why;
  if (!options.IsValid(&why)) {
    Log()->error("{}", why);
    return Status::InvalidArgument(why);
  }
  farm::CurveClientKeys curve;
  if (const Status s =
          farm::LoadCurveClientKeys(options.curve_secret_file, options.server_key_file, &curve);
      !s.ok()) {
    Log()->error("{}", s.message());
    return s;
  }
  g_terms.store(0);
  g_interrupts.store(0);
  g_drain_requests.store(0);
  for (const int signal : {SIGTERM, SIGINT, SIGUSR1}) std::signal(signal, GpsFarmWorkerOnSignal);
  auto worker = std::make_unique<Worker>(options, std::move(curve), runner);
  const Status status = worker->Run();
  // Deliberately not destroyed when handing back to exit: training threads still inside an
  // iteration write to their jobs, which the worker owns, until the process ends.
  if (worker->LeavesThreadsRunning()) static_cast<void>(worker.release());
  return status;
}

}  // namespace gps::farm_worker
