// Soak test of the farm: a coordinator, four workers and clients of the real
// `gpsfarm` binary for a configurable time, with workers and the coordinator SIGKILLed and restarted
// at seeded random moments, clients submitting overlapping sweeps and cancelling some, and the
// store's filesystem nearly full part of the time. At the end every job that was not cancelled is
// done exactly once, and the store holds, job for job, the same iteration data as an undisturbed run
// of the same jobs.
//
//   GPS_SOAK_SECONDS  how long the disturbed phase lasts (default 75, the CI form; 1200 by hand)
//   GPS_SOAK_SEED     seed of every random choice (default 1)
//   GPS_SOAK_KEEP     if set, the working directory is kept (it is always kept on failure)
//
// The store lives on a small tmpfs mounted for the test when running as root (CI is root); without
// root the full-disk phases are skipped and the test says so. Filling the real filesystem instead
// would disturb everything else on the machine.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/mount.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "gps/config/sweep.h"
#include "gps/testing/farm_process.h"

namespace {

namespace fs = std::filesystem;
using gps::testing::ChildProcess;
using gps::testing::MissingStore;
using Clock = std::chrono::steady_clock;

std::vector<std::string> Split(const std::string& row) {
  std::vector<std::string> fields;
  std::size_t from = 0;
  for (std::size_t bar; (bar = row.find('|', from)) != std::string::npos; from = bar + 1) {
    fields.push_back(row.substr(from, bar - from));
  }
  fields.push_back(row.substr(from));
  return fields;
}

// Polls `done` every 50 ms until it holds, for as long as `progress` keeps changing: fails only after
// `stall_ms` without a change. (The machine may be shared: a fixed deadline would fail a slow but
// healthy farm.)
bool WaitWhileProgressing(const std::function<bool()>& done, const std::function<long()>& progress,
                          long stall_ms) {
  long last = progress();
  auto changed_at = Clock::now();
  while (!done()) {
    const long now = progress();
    if (now != last) {
      last = now;
      changed_at = Clock::now();
    } else if (Clock::now() - changed_at > std::chrono::milliseconds(stall_ms)) {
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return true;
}

long EnvLong(const char* name, long fallback) {
  const char* value = std::getenv(name);
  return value != nullptr && *value != '\0' ? std::strtol(value, nullptr, 10) : fallback;
}

// Jobs of about 1.3 s of CPU each (4 iterations, 2 conditions, 4 samples, 60 steps), so that kills
// land in the middle of jobs; three experiment variants whose jobs rounds share.
const std::vector<std::pair<std::string, std::string>> kVariants = {
    {"CTRL", "{}"},
    {"RANDOM", "\n    set:\n      demonstrations.sub_policy.kind: random"},
    {"OFFSET",
     "\n    set:\n      demonstrations.sub_policy: {kind: target_offset, target_offset_m: 0.25}"},
};

std::string SweepText(const std::string& name, const std::vector<int>& variants,
                      const std::vector<int>& seeds) {
  std::string text = "name: " + name + "\nseeds: [";
  for (std::size_t i = 0; i < seeds.size(); ++i) text += (i ? ", " : "") + std::to_string(seeds[i]);
  text +=
      "]\n"
      "defaults:\n"
      "  iterations: 4\n"
      "  policy.iterations: 300\n"
      "  conditions.training: 2\n"
      "  conditions.held_out: 1\n"
      "  samples_per_condition: 4\n"
      "  plant.horizon_steps: 60\n"
      "  pretraining.global_policy.rollouts: 5\n"
      "  pretraining.dynamics.rollouts: 5\n"
      "experiments:\n";
  for (int v : variants) text += "  " + kVariants[v].first + ": " + kVariants[v].second + "\n";
  return text;
}

constexpr int kWorkers = 4;

// A sweep the soak submits: its text and its jobs (id, variant name, seed) as the loader expands it.
struct Round {
  std::string name;
  fs::path file;
  std::vector<gps::config::Job> jobs;
};

class Soak : public ::testing::Test {
 protected:
  void SetUp() override {
    seconds_ = EnvLong("GPS_SOAK_SECONDS", 75);
    seed_ = static_cast<std::uint64_t>(EnvLong("GPS_SOAK_SEED", 1));
    rng_.seed(seed_);
    dir_ = fs::temp_directory_path() / ("gps_soak_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "store");
    store_dir_ = dir_ / "store";
    // 256 MiB: room for a 20-minute store and its WAL; filled to within a few KiB when "full".
    if (geteuid() == 0 &&
        mount("tmpfs", store_dir_.c_str(), "tmpfs", 0, "size=256m,mode=0755") == 0) {
      mounted_ = true;
    } else {
      std::printf("soak: not root or tmpfs unavailable (%s): no full-disk phases\n",
                  std::strerror(errno));
    }
    db_ = store_dir_ / "soak.db";
    start_ = Clock::now();
  }

  void TearDown() override {
    coordinator_.reset();
    for (auto& w : workers_) w.process.reset();
    clients_.clear();
    ReleaseBallast();
    if (mounted_) {
      if (HasFailure()) fs::copy(store_dir_, dir_ / "store-copy", fs::copy_options::recursive);
      umount2(store_dir_.c_str(), MNT_DETACH);
    }
    if (!HasFailure() && std::getenv("GPS_SOAK_KEEP") == nullptr)
      fs::remove_all(dir_);
    else
      std::printf("soak: working directory kept: %s\n", dir_.c_str());
  }

  long NowMs() const {
    return std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - start_).count();
  }
  long Uniform(long lo, long hi) { return std::uniform_int_distribution<long>(lo, hi)(rng_); }

  // ---- processes ------------------------------------------------------------------------------

  std::unique_ptr<ChildProcess> Spawn(const std::vector<std::string>& args,
                                      const std::string& log) {
    return std::make_unique<ChildProcess>(GPSFARM_BINARY, args, dir_ / "logs" / log);
  }

  // The first start picks a free port; restarts bind the same one so that workers and clients
  // find the new process where the old one was.
  void StartCoordinator(const fs::path& db, const std::string& tag) {
    const fs::path endpoint_file = dir_ / ("endpoint-" + tag);
    fs::remove(endpoint_file);
    ++coordinator_starts_;
    coordinator_ = Spawn({"coordinator", "--db", db.string(), "--bind",
                          "tcp://127.0.0.1:" + (port_.empty() ? std::string("*") : port_),
                          "--lease-ms", "3000", "--heartbeat-ms", "200", "--max-attempts", "1000",
                          "--endpoint-file", endpoint_file.string()},
                         "coordinator-" + tag + ".log");
    if (!port_.empty()) return;  // the workers reconnect by themselves
    ASSERT_TRUE(gps::testing::WaitFor([&] { return fs::exists(endpoint_file); }, 20'000))
        << coordinator_->Log();
    std::ifstream(endpoint_file) >> endpoint_;
    port_ = endpoint_.substr(endpoint_.rfind(':') + 1);
  }

  struct Worker {
    std::string name;
    std::unique_ptr<ChildProcess> process;
    long restart_at_ms = 0;
  };

  void StartWorker(Worker& w, const std::string& tag) {
    w.process = Spawn({"worker", "--connect", endpoint_, "--slots", "1", "--name", w.name,
                       "--heartbeat-ms", "200", "--coordinator-timeout-ms", "1500"},
                      "worker-" + w.name + "-" + tag + ".log");
  }

  // A process that ended without being killed by the soak is a finding, except a coordinator that
  // cannot open its store while the disk is full (it exits with 2 and says so; a supervisor
  // restarts it, as the soak does).
  void CheckUnexpectedExits() {
    if (coordinator_ != nullptr && coordinator_->Wait(0) >= 0) {
      const int status = coordinator_->Wait(0);
      const std::string log = coordinator_->Log();
      if (status == 2 && full_since_ms_ >= 0) {
        ++coordinator_refused_full_disk_;
      } else {
        ADD_FAILURE() << "coordinator exited by itself with status " << status << "\n"
                      << log.substr(log.size() > 4000 ? log.size() - 4000 : 0);
      }
      coordinator_.reset();
      coordinator_restart_at_ms_ = NowMs() + 500;
    }
    for (Worker& w : workers_) {
      if (w.process != nullptr && w.process->Wait(0) >= 0) {
        const std::string log = w.process->Log();
        ADD_FAILURE() << "worker " << w.name << " exited by itself with status "
                      << w.process->Wait(0) << "\n"
                      << log.substr(log.size() > 4000 ? log.size() - 4000 : 0);
        w.process.reset();
        w.restart_at_ms = NowMs() + 500;
      }
    }
  }

  void RestartDue(bool all_now) {
    const long now = NowMs();
    if (coordinator_ == nullptr && (all_now || now >= coordinator_restart_at_ms_)) {
      StartCoordinator(db_, std::to_string(coordinator_starts_));
    }
    for (Worker& w : workers_) {
      if (w.process == nullptr && (all_now || now >= w.restart_at_ms)) {
        StartWorker(w, std::to_string(++worker_starts_));
      }
    }
  }

  // ---- the nearly full disk -------------------------------------------------------------------

  // Fills the store's tmpfs to ENOSPC and then frees `slack` bytes: a little room, soon used up.
  void FillDisk(long slack) {
    const fs::path ballast = store_dir_ / "ballast";
    std::FILE* f = std::fopen(ballast.c_str(), "wb");
    if (f == nullptr) return;
    std::setvbuf(f, nullptr, _IONBF, 0);
    std::vector<char> chunk(1 << 20, 'x');
    for (std::size_t size : {std::size_t{1} << 20, std::size_t{4096}, std::size_t{1}}) {
      while (std::fwrite(chunk.data(), 1, size, f) == size) {
      }
      std::clearerr(f);
    }
    std::fclose(f);
    const auto size = static_cast<long>(fs::file_size(ballast));
    fs::resize_file(ballast, static_cast<std::uintmax_t>(std::max(0L, size - slack)));
    full_since_ms_ = NowMs();
    ++full_disk_phases_;
  }

  void ReleaseBallast() {
    std::error_code ignored;
    fs::remove(store_dir_ / "ballast", ignored);
    full_since_ms_ = -1;
  }

  // ---- clients --------------------------------------------------------------------------------

  struct ClientOp {
    std::vector<std::string> args;
    std::string what;  // for messages
    int round = -1;    // the round a submit adds
    int tries = 0;
    long not_before_ms = 0;
    bool cancel = false;
    std::unique_ptr<ChildProcess> process;
    long started_ms = 0;
  };

  void Enqueue(ClientOp op) { queued_ops_.push_back(std::move(op)); }

  // Runs up to two clients at once; a client that gets no reply (coordinator down, store full)
  // is tried again a second later. Cancelling a job that has already ended is answered "already".
  void ServeClients(long now) {
    for (auto it = clients_.begin(); it != clients_.end();) {
      ClientOp& op = **it;
      int status = op.process->Wait(0);
      if (status < 0 && now - op.started_ms > 30'000) {
        op.process->Signal(SIGKILL);
        status = op.process->Wait(5000);
        ADD_FAILURE() << op.what << ": client hung for 30 s";
      }
      if (status < 0) {
        ++it;
        continue;
      }
      const std::string out = op.process->Log();
      const bool settled = status == 0 || (op.cancel && out.find("already") != std::string::npos);
      if (settled) {
        if (op.round >= 0) submitted_.insert(op.round);
        ++(op.cancel ? cancels_ok_ : submits_ok_);
      } else {
        ++client_retries_;
        ++client_failures_by_status_[status];
        if (++op.tries >= 60) {
          ADD_FAILURE() << op.what << " failed 60 times; last output:\n" << out;
        } else {
          ClientOp retry = std::move(op);
          retry.process.reset();
          retry.not_before_ms = now + 1000;
          queued_ops_.push_back(std::move(retry));
        }
      }
      it = clients_.erase(it);
    }
    while (clients_.size() < 2 && !queued_ops_.empty()) {
      auto ready = std::find_if(queued_ops_.begin(), queued_ops_.end(),
                                [now](const ClientOp& op) { return op.not_before_ms <= now; });
      if (ready == queued_ops_.end()) break;
      auto op = std::make_unique<ClientOp>(std::move(*ready));
      queued_ops_.erase(ready);
      op->started_ms = now;
      std::vector<std::string> args = op->args;
      args.insert(args.end(), {"--coordinator", endpoint_, "--timeout-ms", "4000"});
      op->process = Spawn(args, "client-" + std::to_string(++client_starts_) + ".log");
      clients_.push_back(std::move(op));
    }
  }

  // Round r: two of the three variants, seeds 2r..2r+2, so that it shares a seed with the rounds
  // before and after it (overlapping sweeps: those jobs exist already and are not added again).
  void SubmitNewRound() {
    Round round;
    const int r = static_cast<int>(rounds_.size());
    round.name = "soak-" + std::to_string(r);
    const int left_out = static_cast<int>(Uniform(0, 2));
    std::vector<int> variants;
    for (int v = 0; v < 3; ++v) {
      if (v != left_out) variants.push_back(v);
    }
    round.file = dir_ / "sweeps" / (round.name + ".yaml");
    const std::string text = SweepText(round.name, variants, {2 * r, 2 * r + 1, 2 * r + 2});
    std::ofstream(round.file) << text;
    round.jobs = gps::config::LoadSweepText(text, round.file.string()).Jobs();
    rounds_.push_back(std::move(round));
    ClientOp op;
    op.args = {"submit", rounds_.back().file.string()};
    op.what = "submit " + rounds_.back().name;
    op.round = r;
    Enqueue(std::move(op));
  }

  void ResubmitOldRound() {
    const int r = static_cast<int>(Uniform(0, static_cast<long>(rounds_.size()) - 1));
    ClientOp op;
    op.args = {"submit", rounds_[r].file.string()};
    op.what = "resubmit " + rounds_[r].name;
    op.round = r;
    Enqueue(std::move(op));
    ++resubmits_;
  }

  void CancelSomething() {
    if (rounds_.empty()) return;
    // Mostly recent rounds: those still have queued and running jobs.
    const long r = std::max(0L, static_cast<long>(rounds_.size()) - 1 - Uniform(0, 3));
    ClientOp op;
    op.cancel = true;
    if (Uniform(0, 2) == 0) {
      const auto& jobs = rounds_[r].jobs;
      const std::string job =
          jobs[static_cast<std::size_t>(Uniform(0, static_cast<long>(jobs.size()) - 1))].job_id;
      cancelled_jobs_.insert(job);
      op.args = {"cancel", "--job", job};
      op.what = "cancel job " + job;
    } else {
      cancelled_sweeps_.insert(rounds_[r].name);
      op.args = {"cancel", "--sweep", rounds_[r].name};
      op.what = "cancel sweep " + rounds_[r].name;
    }
    Enqueue(std::move(op));
  }

  int ActiveJobs(const fs::path& db) {
    return gps::testing::QueryStoreInt(
        db, "SELECT count(*) FROM jobs WHERE state IN ('queued', 'running')",
        MissingStore::kNoRows);
  }

  // ---- one disturbance ------------------------------------------------------------------------

  void Disturb(long now) {
    const long pick = Uniform(0, 99);
    if (pick < 50) {  // a worker SIGKILLed mid-whatever, back after 0.2-4 s
      std::vector<Worker*> alive;
      for (Worker& w : workers_) {
        if (w.process != nullptr) alive.push_back(&w);
      }
      if (alive.empty()) return;
      Worker& w = *alive[static_cast<std::size_t>(Uniform(0, static_cast<long>(alive.size()) - 1))];
      w.process->Signal(SIGKILL);
      w.process->Wait(5000);
      w.process.reset();
      w.restart_at_ms = now + Uniform(200, 4000);
      ++worker_kills_;
    } else if (pick < 70) {  // the coordinator SIGKILLed, back after 0.2-3 s
      if (coordinator_ == nullptr) return;
      coordinator_->Signal(SIGKILL);
      coordinator_->Wait(5000);
      coordinator_.reset();
      coordinator_restart_at_ms_ = now + Uniform(200, 3000);
      ++coordinator_kills_;
    } else if (pick < 88) {  // the store's disk nearly full for 3-15 s
      if (!mounted_ || full_since_ms_ >= 0) return;
      FillDisk(Uniform(0, 16 * 1024));
      full_until_ms_ = now + Uniform(3000, 15'000);
    } else if (pick < 95) {
      CancelSomething();
    } else if (!rounds_.empty()) {
      ResubmitOldRound();
    }
  }

  // ---- the checks -----------------------------------------------------------------------------

  // Every job of every submitted round is in the store, done or (only if the soak cancelled it or
  // its sweep) cancelled; a done job has exactly one completed attempt, its current one, with
  // iterations 1..K stored once.
  void CheckFinalStore(std::map<std::string, std::set<std::uint64_t>>* done_seeds_by_variant) {
    std::map<std::string, std::string> state_by_job;
    for (const std::string& row :
         gps::testing::QueryStore(db_, "SELECT job_hex, state FROM jobs")) {
      const auto bar = row.find('|');
      state_by_job[row.substr(0, bar)] = row.substr(bar + 1);
    }
    std::set<std::string> expected;
    for (int r : submitted_) {
      for (const gps::config::Job& job : rounds_[r].jobs) expected.insert(job.job_id);
    }
    std::set<std::string> stored;
    for (const auto& [job, state] : state_by_job) stored.insert(job);
    EXPECT_EQ(stored, expected) << "the store's jobs are not exactly the submitted ones";

    std::set<std::string> cancellable = cancelled_jobs_;
    for (const std::string& sweep : cancelled_sweeps_) {
      for (const std::string& job : gps::testing::QueryStore(
               db_,
               "SELECT j.job_hex FROM sweeps s JOIN experiments e ON e.sweep_id = s.sweep_id "
               "JOIN experiment_jobs x ON x.experiment_id = e.experiment_id JOIN jobs j ON "
               "j.job_id = x.job_id WHERE s.name = '" +
                   sweep + "'")) {
        cancellable.insert(job);
      }
    }
    for (const auto& [job, state] : state_by_job) {
      if (state == "cancelled") {
        ++jobs_cancelled_;
        EXPECT_TRUE(cancellable.count(job)) << "job " << job << " cancelled but never asked to be";
      } else {
        EXPECT_EQ(state, "done") << "job " << job;
      }
    }
    for (const std::string& row : gps::testing::QueryStore(
             db_,
             "SELECT j.job_hex, j.current_attempt, (SELECT group_concat(a.attempt) FROM "
             "attempts a WHERE a.job_id = j.job_id AND a.outcome = 'completed'), (SELECT "
             "group_concat(iteration) FROM (SELECT iteration FROM iterations i WHERE "
             "i.job_id = j.job_id AND i.attempt = j.current_attempt ORDER BY 1)), (SELECT "
             "count(*) FROM attempts a WHERE a.job_id = j.job_id) FROM jobs j WHERE j.state "
             "= 'done'")) {
      // job | current attempt | completed attempts | stored iterations | attempts in all
      const std::vector<std::string> f = Split(row);
      ASSERT_EQ(f.size(), 5u) << row;
      EXPECT_EQ(f[2], f[1]) << "job " << f[0] << ": completed attempts other than its current one";
      EXPECT_EQ(f[3], "1,2,3,4") << "job " << f[0] << ": stored iterations of the current attempt";
      ++jobs_done_;
      attempts_ += std::stol(f[4]);
    }
    for (int r : submitted_) {
      for (const gps::config::Job& job : rounds_[r].jobs) {
        if (state_by_job[job.job_id] == "done") {
          (*done_seeds_by_variant)[job.experiment].insert(job.seed);
        }
      }
    }
  }

  // The done jobs again, undisturbed: a fresh store, two workers, one sweep per variant with the
  // seeds the soak completed. Returns its final rows.
  std::vector<std::string> ReferenceRun(
      const std::map<std::string, std::set<std::uint64_t>>& done_seeds_by_variant) {
    const fs::path db = dir_ / "reference.db";
    port_.clear();
    StartCoordinator(db, "reference");
    std::vector<Worker> workers(2);
    for (std::size_t i = 0; i < workers.size(); ++i) {
      workers[i].name = std::string("ref").append(std::to_string(i + 1));
      StartWorker(workers[i], "reference");
    }
    int expected_jobs = 0;
    for (std::size_t v = 0; v < kVariants.size(); ++v) {
      auto it = done_seeds_by_variant.find(kVariants[v].first);
      if (it == done_seeds_by_variant.end()) continue;
      const std::vector<int> seeds(it->second.begin(), it->second.end());
      expected_jobs += static_cast<int>(seeds.size());
      const fs::path file = dir_ / "sweeps" / ("reference-" + kVariants[v].first + ".yaml");
      std::ofstream(file) << SweepText("reference-" + kVariants[v].first, {static_cast<int>(v)},
                                       seeds);
      auto client = Spawn({"submit", file.string(), "--coordinator", endpoint_},
                          "client-reference-" + kVariants[v].first + ".log");
      EXPECT_EQ(client->Wait(30'000), 0) << client->Log();
    }
    const auto done_jobs = [&db] {
      return gps::testing::QueryStoreInt(db, "SELECT count(*) FROM jobs WHERE state = 'done'");
    };
    EXPECT_TRUE(
        WaitWhileProgressing([&] { return done_jobs() == expected_jobs; }, done_jobs, 120'000))
        << "the reference run completed no job for 2 minutes\n"
        << coordinator_->Log();
    coordinator_->Signal(SIGTERM);
    coordinator_->Wait(10'000);
    return gps::testing::FinalStoreRows(db);
  }

  long seconds_ = 0;
  std::uint64_t seed_ = 0;
  std::mt19937_64 rng_;
  fs::path dir_, store_dir_, db_;
  bool mounted_ = false;
  Clock::time_point start_;
  std::string port_, endpoint_;
  std::unique_ptr<ChildProcess> coordinator_;
  long coordinator_restart_at_ms_ = 0;
  std::vector<Worker> workers_;
  std::deque<ClientOp> queued_ops_;
  std::vector<std::unique_ptr<ClientOp>> clients_;
  std::vector<Round> rounds_;
  std::set<int> submitted_;  // rounds the coordinator accepted
  std::set<std::string> cancelled_sweeps_, cancelled_jobs_;
  long full_since_ms_ = -1, full_until_ms_ = 0;

  int coordinator_starts_ = 0, worker_starts_ = 0, client_starts_ = 0;
  int worker_kills_ = 0, coordinator_kills_ = 0, coordinator_refused_full_disk_ = 0;
  int full_disk_phases_ = 0, submits_ok_ = 0, cancels_ok_ = 0, resubmits_ = 0, client_retries_ = 0;
  std::map<int, int> client_failures_by_status_;
  int jobs_done_ = 0, jobs_cancelled_ = 0;
  long attempts_ = 0;
};

TEST_F(Soak, KillsRestartsCancelsAndAFullDiskLeaveTheStoreEqualToAnUndisturbedRun) {
  fs::create_directories(dir_ / "logs");
  fs::create_directories(dir_ / "sweeps");
  std::printf("soak: %ld s, seed %llu, dir %s\n", seconds_, static_cast<unsigned long long>(seed_),
              dir_.c_str());
  ASSERT_NO_FATAL_FAILURE(StartCoordinator(db_, "0"));
  workers_.resize(kWorkers);
  for (int i = 0; i < kWorkers; ++i) {
    workers_[static_cast<std::size_t>(i)].name = std::string("w").append(std::to_string(i + 1));
    StartWorker(workers_[static_cast<std::size_t>(i)], "0");
  }

  // The disturbed phase: a new round every 4-12 s while the backlog is small (about half of what
  // two cores can run, so most jobs meet a kill or two), a disturbance every 1-5 s.
  const long end_ms = seconds_ * 1000;
  long next_round_ms = 0, next_disturbance_ms = Uniform(1000, 5000);
  while (NowMs() < end_ms && !HasFailure()) {
    const long now = NowMs();
    CheckUnexpectedExits();
    if (full_since_ms_ >= 0 && now >= full_until_ms_) ReleaseBallast();
    RestartDue(false);
    if (now >= next_round_ms) {
      if (ActiveJobs(db_) <= 12) SubmitNewRound();
      next_round_ms = now + Uniform(4000, 12'000);
    }
    if (now >= next_disturbance_ms) {
      Disturb(now);
      next_disturbance_ms = now + Uniform(1000, 5000);
    }
    ServeClients(now);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }

  // Settle: room on the disk, everyone running, every client request answered, every job ended.
  ReleaseBallast();
  RestartDue(true);
  const auto open_work = [&] {
    return static_cast<long>(ActiveJobs(db_) + queued_ops_.size() + clients_.size());
  };
  const bool settled = WaitWhileProgressing(
      [&] {
        CheckUnexpectedExits();
        RestartDue(true);
        ServeClients(NowMs());
        return open_work() == 0;
      },
      open_work, 120'000);
  ASSERT_TRUE(settled) << "the farm made no progress for 2 minutes after the soak; "
                       << ActiveJobs(db_) << " jobs active, "
                       << queued_ops_.size() + clients_.size() << " client requests open";
  coordinator_->Signal(SIGTERM);
  EXPECT_EQ(coordinator_->Wait(10'000), 0) << coordinator_->Log();
  coordinator_.reset();
  for (Worker& w : workers_) w.process.reset();

  std::map<std::string, std::set<std::uint64_t>> done_seeds_by_variant;
  CheckFinalStore(&done_seeds_by_variant);
  const std::vector<std::string> soak_rows = gps::testing::FinalStoreRows(db_);
  const std::vector<std::string> reference_rows = ReferenceRun(done_seeds_by_variant);
  EXPECT_GT(jobs_done_, 0);
  EXPECT_EQ(soak_rows.size(), reference_rows.size());
  EXPECT_TRUE(soak_rows == reference_rows)
      << "the soak's stored iterations differ from the undisturbed run's";

  std::ostringstream failures;  // (not string +: GCC 12's -Wrestrict misfires on it)
  for (const auto& [status, count] : client_failures_by_status_) {
    failures << ' ' << count << "x status " << status;
  }
  // What the full disk did: the coordinator's log lines that name it.
  int full_disk_lines = 0;
  for (const auto& entry : fs::directory_iterator(dir_ / "logs")) {
    if (entry.path().filename().string().rfind("coordinator-", 0) != 0) continue;
    std::ifstream log(entry.path());
    for (std::string line; std::getline(log, line);) {
      full_disk_lines += line.find("disk is full") != std::string::npos;
    }
  }
  std::printf(
      "soak: %ld s: %d worker kills, %d coordinator kills, %d coordinator starts refused on the "
      "full disk, %d full-disk phases (%d coordinator log lines about it); %zu rounds (%d submits, %d resubmits, %d cancels answered; "
      "%d client retries:%s); %d jobs checked done (%ld attempts) and %d cancelled; %zu stored "
      "rows equal the undisturbed run's\n",
      seconds_, worker_kills_, coordinator_kills_, coordinator_refused_full_disk_,
      full_disk_phases_, full_disk_lines, rounds_.size(), submits_ok_, resubmits_, cancels_ok_,
      client_retries_, failures.str().c_str(), jobs_done_, attempts_, jobs_cancelled_,
      soak_rows.size());
}

}  // namespace
