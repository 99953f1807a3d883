// The farm across hosts, for real, on one machine (LABEL hosts): a coordinator host, three worker
// hosts and a client host, each a network namespace on a bridge (gps/testing/hosts.h), CURVE keys
// made and exchanged as the CURVE setup of docs/farm-guide.md "Spare machines, by hand" tells a
// user to, the coordinator bound to 0.0.0.0, and faults as nftables drop rules on the bridge:
//   - a worker host loses its power for longer than its lease (the worker process keeps running),
//   - a worker host loses only what it sends, or only what is sent to it,
//   - a worker host is cut off for longer than the lease but shorter than its own coordinator
//     timeout, so that its old connection survives and its late messages arrive on it,
//   - the coordinator host is cut off from every worker host for 60 s (GPS_HOSTS_CUT_SECONDS),
//   - the coordinator restarts while a worker host is cut off.
// After each heal the work resumes by itself, the attempt whose lease expired is not the one that
// completed and none of its late results is stored, every job is done exactly once, and the
// store's rows equal an undisturbed run's, job for job. The undisturbed run is the test
// UndisturbedRunAcrossHosts (a ctest fixture); its rows are kept in HOSTS_REFERENCE_ROWS and
// recomputed by any test that finds them missing or older than the binaries.
//
// The tests print what they measure (requeue after a cut, resume after a heal) and assert only on
// what happened, never on how long it took; every wait is bounded, and the waits for the farm to
// finish fail only after a minute without progress. Where namespaces cannot be built (not root, no
// iproute2 or nftables) every test is skipped with the reason.
//
//   GPS_HOSTS_CUT_SECONDS  how long the coordinator host is cut off (default 60)
//   GPS_HOSTS_SEED         seed of the random extra time before a worker host's heal (default 1)
//   GPS_HOSTS_KEEP         keep the working directory (it is always kept on failure)

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "gps/testing/farm_process.h"
#include "gps/testing/hosts.h"

namespace {

namespace fs = std::filesystem;
using gps::testing::ChildProcess;
using gps::testing::Cut;
using gps::testing::Hosts;
using gps::testing::ProcessResult;
using gps::testing::WaitFor;

constexpr char kCoordinator[] = "coord";
constexpr char kClient[] = "client";
const std::vector<std::string> kWorkers = {"w1", "w2", "w3"};
constexpr int kPort = 5555;

// Four small real MD-GPS jobs (two experiments x two seeds) of eight iterations, each well below a
// lease, so that a cut falls in the middle of a job and its worker goes on producing iterations
// while it is cut off.
constexpr int kIterations = 8;
constexpr int kJobs = 4;
const std::string kSweep = gps::testing::TinySweepText({.name = "hosts",
                                                        .seeds = 2,
                                                        .iterations = kIterations,
                                                        .policy_iterations = 60,
                                                        .held_out = 1});

// Wall-clock milliseconds: what the coordinator's log lines and the store's *_ms columns hold.
long long WallMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

long EnvLong(const char* name, long fallback) {
  const char* value = std::getenv(name);
  return value != nullptr && *value != '\0' ? std::strtol(value, nullptr, 10) : fallback;
}

std::vector<std::string> Concat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// The time of a log line (gps::ProcessLogger's "2026-01-31T12:34:56.789 [name] level: text", local
// time) in wall-clock milliseconds, or -1.
long long LineTimeMs(const std::string& line) {
  std::tm tm{};
  const char* rest = strptime(line.c_str(), "%Y-%m-%dT%H:%M:%S", &tm);
  if (rest == nullptr || rest[0] != '.') return -1;
  tm.tm_isdst = -1;
  const std::time_t seconds = std::mktime(&tm);
  return static_cast<long long>(seconds) * 1000 + std::strtol(rest + 1, nullptr, 10);
}

// The time of the first line of `log` stamped at or after `after_ms` that contains `part`; -1.
long long FirstLineAfter(const std::string& log, const std::string& part, long long after_ms) {
  std::istringstream lines(log);
  for (std::string line; std::getline(lines, line);) {
    if (!Contains(line, part)) continue;
    const long long t = LineTimeMs(line);
    if (t >= after_ms) return t;
  }
  return -1;
}

int CountLinesAfter(const std::string& log, const std::string& part, long long after_ms) {
  int n = 0;
  std::istringstream lines(log);
  for (std::string line; std::getline(lines, line);) {
    n += Contains(line, part) && LineTimeMs(line) >= after_ms;
  }
  return n;
}

std::string Lines(const std::vector<std::string>& rows) {
  std::string text;
  for (const std::string& row : rows) text += row + "\n";
  return text;
}

std::string Tail(const std::string& log) {
  return log.substr(log.size() > 6000 ? log.size() - 6000 : 0);
}

// Polls `done` every 50 ms until it holds, for as long as `progress` keeps changing: fails only
// after `stall_ms` without a change (the machine is shared; a fixed deadline would fail a slow but
// healthy farm).
bool WaitWhileProgressing(const std::function<bool()>& done, const std::function<long()>& progress,
                          long stall_ms) {
  long last = progress();
  auto changed_at = std::chrono::steady_clock::now();
  while (!done()) {
    const long now = progress();
    if (now != last) {
      last = now;
      changed_at = std::chrono::steady_clock::now();
    } else if (std::chrono::steady_clock::now() - changed_at >
               std::chrono::milliseconds(stall_ms)) {
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return true;
}

bool NewerThan(const fs::path& a, const fs::path& b) {
  std::error_code error;
  const auto ta = fs::last_write_time(a, error);
  if (error) return false;
  const auto tb = fs::last_write_time(b, error);
  return !error && ta >= tb;
}

// How the coordinator and the workers are started: the tests' short lease and timeouts, so that a
// fault costs seconds.
struct CoordinatorSettings {
  int lease_ms = 3000;
  int heartbeat_ms = 200;
};
struct WorkerSettings {
  std::vector<std::string> options = {"--heartbeat-ms",   "200", "--coordinator-timeout-ms", "1500",
                                      "--max-backoff-ms", "2000"};
};

// One attempt of a job, as the store names it.
struct Attempt {
  std::string job_hex;
  long long job_id = 0;
  int attempt = 0;
  std::string where() const { return "job " + job_hex + " attempt " + std::to_string(attempt); }
};

class AcrossHosts : public ::testing::Test {
 protected:
  void SetUp() override {
    Hosts::RemoveStale();
    const std::string why = Hosts::UnavailableReason();
    if (!why.empty()) {
      GTEST_SKIP() << "hosts: cannot build network namespaces here: " << why
                   << " (these tests need root, iproute2 and nftables: scripts/install-deps.sh)";
    }
    dir_ = fs::temp_directory_path() /
           ("gps_hosts_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "logs");
    hosts_ = std::make_unique<Hosts>(Concat({kCoordinator, kClient}, kWorkers));
    ASSERT_EQ(hosts_->error(), "") << "building the hosts failed";
    ASSERT_NO_FATAL_FAILURE(ExchangeKeys());
    sweep_ = dir_ / kClient / "hosts.yaml";
    std::ofstream(sweep_) << kSweep;
  }

  void TearDown() override {
    workers_.clear();
    coordinator_.reset();
    hosts_.reset();  // kills whatever still runs in the namespaces, removes them
    if (dir_.empty()) return;
    if (!HasFailure() && std::getenv("GPS_HOSTS_KEEP") == nullptr) {
      fs::remove_all(dir_);
    } else {
      std::printf("hosts: working directory kept: %s\n", dir_.c_str());
    }
  }

  // ---- keys, as a user with one key pair per machine makes them -------------------------------

  fs::path KeyDir(const std::string& host) const { return dir_ / host / ".gpsfarm"; }

  void MakeKeyPair(const std::string& host, const std::string& name) {
    const ProcessResult r =
        hosts_->Run(host, GPSFARM_BINARY, {"keys", "--out", KeyDir(host).string(), "--name", name});
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  }

  // The coordinator's pair and allow directory; a pair on every other host, its public key copied
  // into the allow directory and the coordinator's public key copied to it.
  void ExchangeKeys() {
    ASSERT_NO_FATAL_FAILURE(MakeKeyPair(kCoordinator, "coordinator"));
    fs::create_directories(KeyDir(kCoordinator) / "allowed");
    for (const std::string& host : Concat({kClient}, kWorkers)) {
      ASSERT_NO_FATAL_FAILURE(MakeKeyPair(host, host));
      fs::copy_file(KeyDir(host) / (host + ".pub"),
                    KeyDir(kCoordinator) / "allowed" / (host + ".pub"));
      fs::copy_file(KeyDir(kCoordinator) / "coordinator.pub", KeyDir(host) / "coordinator.pub");
    }
  }

  std::vector<std::string> CurveArgs(const std::string& host) const {
    return {"--curve-secret", (KeyDir(host) / (host + ".key")).string(), "--server-key",
            (KeyDir(host) / "coordinator.pub").string()};
  }

  // ---- processes --------------------------------------------------------------------------------

  std::string Endpoint() const {
    return "tcp://" + hosts_->Address(kCoordinator) + ":" + std::to_string(kPort);
  }

  void StartCoordinator(const fs::path& db, const CoordinatorSettings& settings) {
    const fs::path endpoint_file = dir_ / kCoordinator / "endpoint";
    fs::remove(endpoint_file);
    ++coordinator_starts_;
    coordinator_ = hosts_->Start(
        kCoordinator, GPSFARM_BINARY,
        {"coordinator", "--db", db.string(), "--bind", "tcp://0.0.0.0:" + std::to_string(kPort),
         "--curve-secret", (KeyDir(kCoordinator) / "coordinator.key").string(), "--allow",
         (KeyDir(kCoordinator) / "allowed").string(), "--lease-ms",
         std::to_string(settings.lease_ms), "--heartbeat-ms", std::to_string(settings.heartbeat_ms),
         "--max-attempts", "100", "--endpoint-file", endpoint_file.string()},
        dir_ / "logs" / ("coordinator-" + std::to_string(coordinator_starts_) + ".log"));
    ASSERT_TRUE(WaitFor([&] { return fs::exists(endpoint_file); }, 20'000)) << coordinator_->Log();
  }

  // The logs of every coordinator process of this test, in order.
  std::string CoordinatorLogs() const {
    std::string all;
    for (int i = 1; i <= coordinator_starts_; ++i) {
      std::ifstream f(dir_ / "logs" / ("coordinator-" + std::to_string(i) + ".log"));
      std::ostringstream s;
      s << f.rdbuf();
      all += s.str();
    }
    return all;
  }

  void StartWorker(const std::string& host, const WorkerSettings& settings = {}) {
    workers_[host] = hosts_->Start(
        host, GPSFARM_BINARY,
        Concat(Concat({"worker", "--connect", Endpoint(), "--slots", "1", "--name", host},
                      settings.options),
               CurveArgs(host)),
        dir_ / "logs" / ("worker-" + host + "-" + std::to_string(++worker_starts_) + ".log"));
  }

  ProcessResult Client(const std::vector<std::string>& args) const {
    return hosts_->Run(kClient, GPSFARM_BINARY,
                       Concat(Concat(args, {"--coordinator", Endpoint()}), CurveArgs(kClient)));
  }

  void Submit() {
    const ProcessResult r = Client({"submit", sweep_.string(), "--timeout-ms", "20000"});
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err << Tail(coordinator_->Log());
  }

  void StopAll() {
    for (auto& [host, worker] : workers_) {
      worker->Signal(SIGKILL);
      worker->Wait(5000);
    }
    if (coordinator_ != nullptr) {
      coordinator_->Signal(SIGTERM);
      EXPECT_EQ(coordinator_->Wait(20'000), 0) << Tail(coordinator_->Log());
      coordinator_.reset();
    }
  }

  // ---- the store --------------------------------------------------------------------------------

  int Int(const std::string& sql) const { return gps::testing::QueryStoreInt(db_, sql); }
  int DoneJobs() const { return Int("SELECT count(*) FROM jobs WHERE state = 'done'"); }
  long StoredIterations() const { return Int("SELECT count(*) FROM iterations"); }
  int RowsOf(const Attempt& a) const {
    return Int("SELECT count(*) FROM iterations WHERE job_id = " + std::to_string(a.job_id) +
               " AND attempt = " + std::to_string(a.attempt));
  }
  std::string OutcomeOf(const Attempt& a) const {
    const auto rows = gps::testing::QueryStore(
        db_, "SELECT outcome FROM attempts WHERE job_id = " + std::to_string(a.job_id) +
                 " AND attempt = " + std::to_string(a.attempt));
    return rows.empty() ? std::string() : rows[0];
  }
  long long EndedMsOf(const Attempt& a) const {
    const auto rows = gps::testing::QueryStore(
        db_, "SELECT ended_ms FROM attempts WHERE job_id = " + std::to_string(a.job_id) +
                 " AND attempt = " + std::to_string(a.attempt));
    return rows.empty() || rows[0] == "NULL" ? -1 : std::stoll(rows[0]);
  }

  // The running attempt of `worker` once it has stored at least one iteration (and has some left
  // to do), or nullopt after `wait_ms`.
  std::optional<Attempt> RunningAttemptWithRows(const std::string& worker, int wait_ms = 60'000) {
    std::optional<Attempt> found;
    WaitFor(
        [&] {
          const auto rows = gps::testing::QueryStore(
              db_,
              "SELECT j.job_hex, j.job_id, a.attempt FROM attempts a JOIN jobs j ON j.job_id = "
              "a.job_id WHERE a.worker = '" +
                  worker +
                  "' AND a.outcome = 'running' AND (SELECT count(*) FROM iterations i WHERE "
                  "i.job_id = a.job_id AND i.attempt = a.attempt) BETWEEN 1 AND " +
                  std::to_string(kIterations - 2),
              gps::testing::MissingStore::kNoRows);
          if (rows.empty()) return false;
          std::istringstream fields(rows[0]);
          Attempt a;
          std::string id, attempt;
          std::getline(fields, a.job_hex, '|');
          std::getline(fields, id, '|');
          std::getline(fields, attempt, '|');
          a.job_id = std::stoll(id);
          a.attempt = std::stoi(attempt);
          found = a;
          return true;
        },
        wait_ms);
    return found;
  }

  // Waits (while the farm makes progress) until every job is done.
  void WaitUntilAllDone() {
    ASSERT_TRUE(WaitWhileProgressing([&] { return DoneJobs() == kJobs; },
                                     [&] { return StoredIterations() + 1000 * DoneJobs(); },
                                     60'000))
        << "no progress for a minute: " << DoneJobs() << " of " << kJobs << " jobs done\n"
        << Tail(CoordinatorLogs());
  }

  // Every job done exactly once: one completed attempt, its current one, with iterations 1..K
  // stored once.
  void CheckExactlyOnce() {
    EXPECT_EQ(Int("SELECT count(*) FROM jobs"), kJobs);
    EXPECT_EQ(DoneJobs(), kJobs);
    std::ostringstream all;  // "1,2,...,K" (not string +: GCC 12's -Wrestrict misfires on it)
    for (int i = 1; i <= kIterations; ++i) all << (i > 1 ? "," : "") << i;
    for (const std::string& row : gps::testing::QueryStore(
             db_,
             "SELECT j.job_hex, j.current_attempt, (SELECT group_concat(a.attempt) FROM attempts a "
             "WHERE a.job_id = j.job_id AND a.outcome = 'completed'), (SELECT "
             "group_concat(iteration) FROM (SELECT iteration FROM iterations i WHERE i.job_id = "
             "j.job_id AND i.attempt = j.current_attempt ORDER BY 1)) FROM jobs j")) {
      std::istringstream fields(row);
      std::string job, current, completed, iterations;
      std::getline(fields, job, '|');
      std::getline(fields, current, '|');
      std::getline(fields, completed, '|');
      std::getline(fields, iterations, '|');
      EXPECT_EQ(completed, current)
          << "job " << job << ": completed attempts other than its current";
      EXPECT_EQ(iterations, all.str()) << "job " << job << ": iterations of its completed attempt";
    }
  }

  // After the heal: the attempt lost in the fault did not complete, its job completed in a later
  // attempt, and no row of it was stored after its lease was lost.
  void CheckLostAttempt(const Attempt& lost, const std::string& worker, int rows_at_loss) {
    EXPECT_EQ(OutcomeOf(lost), "lost") << lost.where();
    EXPECT_EQ(gps::testing::QueryStore(
                  db_, "SELECT worker FROM attempts WHERE job_id = " + std::to_string(lost.job_id) +
                           " AND attempt = " + std::to_string(lost.attempt)),
              std::vector<std::string>{worker});
    EXPECT_GT(Int("SELECT current_attempt FROM jobs WHERE job_id = " + std::to_string(lost.job_id)),
              lost.attempt)
        << lost.where() << " is the job's completing attempt";
    EXPECT_EQ(RowsOf(lost), rows_at_loss)
        << lost.where() << ": rows were stored after its lease was lost";
  }

  // No attempt was granted to `worker` between its lease loss and the heal: nothing was sent to a
  // host known to be silent.
  void CheckNoGrantWhileSilent(const std::string& worker, long long lost_ms, long long heal_ms) {
    EXPECT_EQ(
        Int("SELECT count(*) FROM attempts WHERE worker = '" + worker + "' AND started_ms > " +
            std::to_string(lost_ms) + " AND started_ms < " + std::to_string(heal_ms)),
        0)
        << "jobs were granted to " << worker << " after its lease expired (" << lost_ms
        << ") and before the heal (" << heal_ms << "); attempts:\n"
        << Lines(gps::testing::QueryStore(
               db_,
               "SELECT job_id, attempt, worker, started_ms, ended_ms, outcome FROM attempts "
               "ORDER BY started_ms"));
  }

  // The coordinator keeps exactly one connection per worker host: none of a connection that died
  // in a fault (a power-lost host never sends its FIN or RST).
  void CheckOneConnectionPerWorker() {
    std::map<std::string, int> expected;
    for (const std::string& w : kWorkers) expected[hosts_->Address(w)] = 1;
    std::map<std::string, int> seen;
    const bool settled = WaitFor(
        [&] {
          seen = hosts_->EstablishedTo(kCoordinator, kPort);
          return seen == expected;
        },
        15'000);
    std::ostringstream text;
    for (const auto& [peer, n] : seen) text << ' ' << peer << " x" << n;
    EXPECT_TRUE(settled) << "connections established to the coordinator:" << text.str()
                         << " (expected one from each worker host)";
  }

  // Stops the farm (a reference run, if one is needed now, uses the same hosts and port).
  void CompareWithReference() {
    const std::vector<std::string> rows = gps::testing::FinalStoreRows(db_);
    StopAll();
    const std::vector<std::string> reference = ReferenceRows();
    EXPECT_EQ(rows.size(), reference.size());
    EXPECT_TRUE(rows == reference) << "the stored rows differ from the undisturbed run's";
    std::printf("hosts: %zu stored rows equal the undisturbed run's\n", rows.size());
  }

  // ---- the undisturbed run ----------------------------------------------------------------------

  // The sweep on the hosts without faults, in its own store; its final rows.
  std::vector<std::string> UndisturbedRun(const fs::path& db) {
    const fs::path saved = db_;
    db_ = db;
    StartCoordinator(db_, {});
    for (const std::string& w : kWorkers) StartWorker(w);
    Submit();
    WaitUntilAllDone();
    CheckExactlyOnce();
    EXPECT_EQ(Int("SELECT count(*) FROM attempts"), kJobs) << "a job needed a second attempt";
    StopAll();
    std::vector<std::string> rows = gps::testing::FinalStoreRows(db_);
    db_ = saved;
    return rows;
  }

  static void WriteReference(const std::vector<std::string>& rows) {
    const std::string tmp = std::string(HOSTS_REFERENCE_ROWS) + ".tmp";
    {
      std::ofstream f(tmp, std::ios::trunc);
      for (const std::string& row : rows) f << row << '\n';
    }
    fs::rename(tmp, HOSTS_REFERENCE_ROWS);
  }

  // The undisturbed run's rows: from HOSTS_REFERENCE_ROWS if it is newer than both binaries,
  // else computed now (and kept for the next test).
  std::vector<std::string> ReferenceRows() {
    if (NewerThan(HOSTS_REFERENCE_ROWS, GPSFARM_BINARY) &&
        NewerThan(HOSTS_REFERENCE_ROWS, "/proc/self/exe")) {
      std::vector<std::string> rows;
      std::ifstream f(HOSTS_REFERENCE_ROWS);
      for (std::string line; std::getline(f, line);) rows.push_back(line);
      return rows;
    }
    std::printf("hosts: no current undisturbed run in %s: running it now\n", HOSTS_REFERENCE_ROWS);
    const std::vector<std::string> rows = UndisturbedRun(dir_ / "reference.db");
    if (!HasFailure()) WriteReference(rows);
    return rows;
  }

  // ---- a worker host cut off ------------------------------------------------------------------

  struct WorkerCutResult {
    long long requeue_ms = -1;  // from the cut to the lost lease
    long long resume_ms = -1;   // from the heal to the worker's hello on the coordinator
    std::string victim_log;     // the cut worker's log
  };

  // w1 is cut off (`cut`) in the middle of a job and stays cut until its lease has been lost
  // and, if `until_worker_gave_up`, until it has given up two connections of its own; then healed.
  WorkerCutResult CutAWorker(Cut cut, const CoordinatorSettings& coordinator,
                             const WorkerSettings& victim_settings, bool until_worker_gave_up) {
    WorkerCutResult result;
    const std::string victim_host = "w1";
    StartCoordinator(db_, coordinator);
    StartWorker(victim_host, victim_settings);
    for (const std::string& w : kWorkers) {
      if (w != victim_host) StartWorker(w);
    }
    Submit();
    const std::optional<Attempt> victim = RunningAttemptWithRows(victim_host);
    if (!victim) {
      ADD_FAILURE() << victim_host << " never ran a job\n" << Tail(coordinator_->Log());
      return result;
    }
    const long long cut_ms = WallMs();
    if (!hosts_->CutOff(victim_host, cut)) {
      ADD_FAILURE() << hosts_->error();
      return result;
    }
    const bool lost = WaitFor([&] { return OutcomeOf(*victim) != "running"; }, 60'000);
    EXPECT_TRUE(lost) << victim->where() << " kept its lease for a minute of silence";
    const int rows_at_loss = RowsOf(*victim);
    const long long lost_ms = EndedMsOf(*victim);
    result.requeue_ms = lost_ms - cut_ms;
    if (until_worker_gave_up) {
      EXPECT_TRUE(WaitFor(
          [&] {
            return CountLinesAfter(workers_[victim_host]->Log(), "no reply from the coordinator",
                                   cut_ms) >= 2;
          },
          60'000))
          << Tail(workers_[victim_host]->Log());
      // Then a seeded random while longer, so that over runs the heal falls anywhere in the
      // worker's cycle of connection attempts and pauses (what the resume time depends on).
      std::this_thread::sleep_for(std::chrono::milliseconds(HealDelayMs()));
    }
    const long long heal_ms = WallMs();
    if (!hosts_->Heal()) {
      ADD_FAILURE() << hosts_->error();
      return result;
    }
    EXPECT_TRUE(WaitFor(
        [&] {
          return FirstLineAfter(coordinator_->Log(), "worker " + victim_host + " (", heal_ms) >= 0;
        },
        60'000))
        << victim_host << " did not come back after the heal\n"
        << Tail(workers_[victim_host]->Log());
    result.resume_ms =
        FirstLineAfter(coordinator_->Log(), "worker " + victim_host + " (", heal_ms) - heal_ms;
    WaitUntilAllDone();
    CheckExactlyOnce();
    CheckLostAttempt(*victim, victim_host, rows_at_loss);
    CheckNoGrantWhileSilent(victim_host, lost_ms, heal_ms);
    CheckOneConnectionPerWorker();
    result.victim_log = workers_[victim_host]->Log();
    CompareWithReference();
    std::printf(
        "hosts: %s: %s lost %lld ms after the cut (lease %d ms, coordinator heartbeat %d ms); "
        "the worker's hello %lld ms after the heal; %d attempts for %d jobs\n",
        ::testing::UnitTest::GetInstance()->current_test_info()->name(), victim->where().c_str(),
        result.requeue_ms, coordinator.lease_ms, coordinator.heartbeat_ms, result.resume_ms,
        Int("SELECT count(*) FROM attempts"), kJobs);
    return result;
  }

  // 0..2500 ms, from GPS_HOSTS_SEED (default 1) and the test's name.
  long HealDelayMs() {
    const std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::seed_seq seed(name.begin(), name.end());
    std::mt19937 rng(seed);
    rng.discard(static_cast<unsigned long long>(EnvLong("GPS_HOSTS_SEED", 1)) +
                static_cast<unsigned long long>(++heal_draws_));
    return std::uniform_int_distribution<long>(0, 2500)(rng);
  }

  fs::path dir_, db_, sweep_;
  int heal_draws_ = 0;
  std::unique_ptr<Hosts> hosts_;
  std::unique_ptr<ChildProcess> coordinator_;
  std::map<std::string, std::unique_ptr<ChildProcess>> workers_;
  int coordinator_starts_ = 0, worker_starts_ = 0;
};

// The undisturbed run across the hosts: every job once, in one attempt. Its rows are the reference
// of every test below (ctest runs it first: FIXTURES_SETUP).
TEST_F(AcrossHosts, UndisturbedRunAcrossHosts) {
  const std::vector<std::string> rows = UndisturbedRun(dir_ / "undisturbed.db");
  ASSERT_FALSE(HasFailure());
  ASSERT_FALSE(rows.empty());
  for (const std::string& row : rows) ASSERT_EQ(row.find('\n'), std::string::npos) << row;
  WriteReference(rows);
  std::printf("hosts: undisturbed run: %zu rows kept in %s\n", rows.size(), HOSTS_REFERENCE_ROWS);
}

// A power loss: w1 loses everything, both ways, mid-job, for longer than its lease and than its
// own coordinator timeout (it gives up two connections while cut off); the worker process keeps
// running and training. The coordinator expects a heartbeat a second (--heartbeat-ms 1000 with a
// 3 s lease), so it still counts w1 as connected when the lease expires: it must not grant w1 the
// requeued job (or any other) while w1 is silent.
TEST_F(AcrossHosts, PowerLossOfAWorkerHostForLongerThanItsLease) {
  db_ = dir_ / kCoordinator / "farm.db";
  CutAWorker(Cut::kBoth, {3000, 1000}, {}, /*until_worker_gave_up=*/true);
}

// A crash: w1 is cut off, the worker process dies and its kernel forgets its connections (a
// power loss proper, a spot instance taken away): no FIN will ever come. After the lease loss the
// host is back and a new worker process starts on it. The coordinator must not keep the dead
// connection (an open descriptor and a libzmq pipe per crashed host, for as long as it runs; a
// farm of preemptible machines would run out of descriptors).
TEST_F(AcrossHosts, WorkerHostCrashesWhileCutOff) {
  db_ = dir_ / kCoordinator / "farm.db";
  StartCoordinator(db_, {});
  for (const std::string& w : kWorkers) StartWorker(w);
  Submit();
  const std::optional<Attempt> victim = RunningAttemptWithRows("w1");
  ASSERT_TRUE(victim.has_value()) << Tail(coordinator_->Log());
  const long long cut_ms = WallMs();
  ASSERT_TRUE(hosts_->CutOff("w1", Cut::kBoth)) << hosts_->error();
  workers_["w1"]->Signal(SIGKILL);
  workers_["w1"]->Wait(5000);
  ASSERT_TRUE(hosts_->ForgetConnections("w1")) << hosts_->error();
  EXPECT_TRUE(WaitFor([&] { return OutcomeOf(*victim) != "running"; }, 60'000)) << victim->where();
  const int rows_at_loss = RowsOf(*victim);
  const long long lost_ms = EndedMsOf(*victim);
  const long long heal_ms = WallMs();
  ASSERT_TRUE(hosts_->Heal()) << hosts_->error();
  StartWorker("w1");
  WaitUntilAllDone();
  CheckExactlyOnce();
  CheckLostAttempt(*victim, "w1", rows_at_loss);
  CheckNoGrantWhileSilent("w1", lost_ms, heal_ms);
  CheckOneConnectionPerWorker();
  CompareWithReference();
  std::printf("hosts: w1 crashed while cut off: %s lost %lld ms after the cut (lease 3000 ms)\n",
              victim->where().c_str(), lost_ms - cut_ms);
}

// w1 loses only what it sends: the coordinator hears nothing; the worker hears nothing either
// (the coordinator only answers), and its new connections never complete.
TEST_F(AcrossHosts, WorkerHostLosesWhatItSends) {
  db_ = dir_ / kCoordinator / "farm.db";
  CutAWorker(Cut::kFromHost, {}, {}, /*until_worker_gave_up=*/true);
}

// w1 loses only what is sent to it: its heartbeats and results still reach the coordinator (and
// renew its lease) until it gives its connection up for want of replies; its new connections
// never complete (the coordinator's SYN-ACK is lost).
TEST_F(AcrossHosts, WorkerHostLosesWhatIsSentToIt) {
  db_ = dir_ / kCoordinator / "farm.db";
  CutAWorker(Cut::kToHost, {}, {}, /*until_worker_gave_up=*/true);
}

// w1 is cut off for longer than its lease but less than its own coordinator timeout (10 s): it
// keeps its connection, and what it sent meanwhile (heartbeats, results of the lost attempt)
// arrives late, after the heal. The coordinator refuses it; the worker says hello again and is
// told that its attempt was re-leased.
TEST_F(AcrossHosts, LateMessagesOfAnExpiredLeaseAreRefused) {
  db_ = dir_ / kCoordinator / "farm.db";
  WorkerSettings patient;
  patient.options = {"--heartbeat-ms",   "200", "--coordinator-timeout-ms", "10000",
                     "--max-backoff-ms", "2000"};
  const long long before = WallMs();
  const WorkerCutResult cut = CutAWorker(Cut::kBoth, {}, patient, /*until_worker_gave_up=*/false);
  const std::string log = CoordinatorLogs();
  EXPECT_GT(CountLinesAfter(log, "from an unknown worker: send hello first", before) +
                CountLinesAfter(log, "attempt not current", before),
            0)
      << Tail(log);
  EXPECT_TRUE(Contains(cut.victim_log, "taken away")) << Tail(cut.victim_log);
  EXPECT_FALSE(Contains(cut.victim_log, "no reply from the coordinator"))
      << "w1 gave up its connection: the cut was meant to be shorter than its timeout\n"
      << Tail(cut.victim_log);
}

// The coordinator host is cut off from all three worker hosts (not from the client host) for a
// minute, with the default worker timeouts (heartbeat 1 s, coordinator timeout 5 s, back-off up to
// 8 s) and a 5 s lease: every running attempt is lost; the coordinator answers the client
// meanwhile; after the heal every worker comes back by itself and the sweep completes.
TEST_F(AcrossHosts, CoordinatorHostCutOffFromAllWorkersForAMinute) {
  db_ = dir_ / kCoordinator / "farm.db";
  const long cut_seconds = EnvLong("GPS_HOSTS_CUT_SECONDS", 60);
  StartCoordinator(db_, {5000, 1000});
  WorkerSettings defaults;
  defaults.options = {};
  for (const std::string& w : kWorkers) StartWorker(w, defaults);
  Submit();
  // A moment when all three run a job with rows stored and iterations to go.
  std::vector<Attempt> victims;
  ASSERT_TRUE(WaitFor(
      [&] {
        victims.clear();
        for (const std::string& w : kWorkers) {
          if (const std::optional<Attempt> a = RunningAttemptWithRows(w, 0)) victims.push_back(*a);
        }
        return victims.size() == kWorkers.size();
      },
      60'000))
      << "the three workers never ran a job each at once\n"
      << Tail(coordinator_->Log());
  const long long cut_ms = WallMs();
  ASSERT_TRUE(hosts_->CutOff(kCoordinator, Cut::kBoth, kWorkers)) << hosts_->error();
  std::vector<int> rows_at_loss;
  std::string requeues;
  for (const Attempt& a : victims) {
    EXPECT_TRUE(WaitFor([&] { return OutcomeOf(a) != "running"; }, 60'000)) << a.where();
    rows_at_loss.push_back(RowsOf(a));
    requeues += " " + std::to_string(EndedMsOf(a) - cut_ms);
  }
  // The client host still reaches the coordinator.
  const ProcessResult status = Client({"status", "--timeout-ms", "10000"});
  EXPECT_EQ(status.exit_code, 0) << status.out << status.err;
  while (WallMs() < cut_ms + cut_seconds * 1000) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const long long heal_ms = WallMs();
  ASSERT_TRUE(hosts_->Heal()) << hosts_->error();
  std::string resumes;
  for (const std::string& w : kWorkers) {
    EXPECT_TRUE(WaitFor(
        [&] { return FirstLineAfter(coordinator_->Log(), "worker " + w + " (", heal_ms) >= 0; },
        60'000))
        << w << " did not come back\n"
        << Tail(workers_[w]->Log());
    resumes +=
        " " + std::to_string(FirstLineAfter(coordinator_->Log(), "worker " + w + " (", heal_ms) -
                             heal_ms);
  }
  WaitUntilAllDone();
  CheckExactlyOnce();
  for (std::size_t i = 0; i < victims.size(); ++i) {
    CheckLostAttempt(victims[i], kWorkers[i], rows_at_loss[i]);
  }
  CheckOneConnectionPerWorker();
  CompareWithReference();
  std::printf(
      "hosts: coordinator host cut off from the workers for %ld s: the three running attempts "
      "lost after [ms]%s (lease 5000 ms); the workers' hellos after the heal [ms]%s; %d attempts "
      "for %d jobs\n",
      cut_seconds, requeues.c_str(), resumes.c_str(), Int("SELECT count(*) FROM attempts"), kJobs);
}

// The coordinator is stopped and started again (same store, address and keys) while w1 is cut off:
// the new process gives w1's running attempt one lease from its start, then requeues it; w2 and w3
// reconnect to it by themselves at once, w1 after the heal.
TEST_F(AcrossHosts, CoordinatorRestartsWhileAWorkerHostIsCutOff) {
  db_ = dir_ / kCoordinator / "farm.db";
  StartCoordinator(db_, {});
  for (const std::string& w : kWorkers) StartWorker(w);
  Submit();
  const std::optional<Attempt> victim = RunningAttemptWithRows("w1");
  ASSERT_TRUE(victim.has_value()) << Tail(coordinator_->Log());
  const long long cut_ms = WallMs();
  ASSERT_TRUE(hosts_->CutOff("w1", Cut::kBoth)) << hosts_->error();
  coordinator_->Signal(SIGTERM);
  ASSERT_EQ(coordinator_->Wait(20'000), 0) << Tail(coordinator_->Log());
  ASSERT_LT(DoneJobs(), kJobs) << "the sweep finished before the restart";
  const long long restart_ms = WallMs();
  ASSERT_NO_FATAL_FAILURE(StartCoordinator(db_, {}));
  EXPECT_TRUE(WaitFor([&] { return OutcomeOf(*victim) != "running"; }, 60'000))
      << victim->where() << "\n"
      << Tail(coordinator_->Log());
  const int rows_at_loss = RowsOf(*victim);
  const long long lost_ms = EndedMsOf(*victim);
  std::string others;
  for (const std::string w : {"w2", "w3"}) {
    EXPECT_TRUE(WaitFor(
        [&] { return FirstLineAfter(coordinator_->Log(), "worker " + w + " (", 0) >= 0; }, 60'000))
        << w << " did not reconnect to the restarted coordinator\n"
        << Tail(workers_[w]->Log());
    others += " " + std::to_string(FirstLineAfter(coordinator_->Log(), "worker " + w + " (", 0) -
                                   restart_ms);
  }
  const long long heal_ms = WallMs();
  ASSERT_TRUE(hosts_->Heal()) << hosts_->error();
  EXPECT_TRUE(WaitFor(
      [&] { return FirstLineAfter(coordinator_->Log(), "worker w1 (", heal_ms) >= 0; }, 60'000))
      << Tail(workers_["w1"]->Log());
  const long long resume_ms = FirstLineAfter(coordinator_->Log(), "worker w1 (", heal_ms) - heal_ms;
  WaitUntilAllDone();
  CheckExactlyOnce();
  CheckLostAttempt(*victim, "w1", rows_at_loss);
  CheckNoGrantWhileSilent("w1", lost_ms, heal_ms);
  CheckOneConnectionPerWorker();
  CompareWithReference();
  std::printf(
      "hosts: coordinator restarted %lld ms after w1 was cut off: w1's attempt lost %lld ms after "
      "the restart (lease 3000 ms from the restart); w2 and w3 said hello again after [ms]%s; w1 "
      "%lld ms after the heal\n",
      restart_ms - cut_ms, lost_ms - restart_ms, others.c_str(), resume_ms);
}

// Not a farm test: removes the namespaces (and what runs in them) that test processes which died
// without their own clean-up left behind. ctest runs it after the others (FIXTURES_CLEANUP).
TEST(HostsCleanup, RemovesTheNamespacesOfDeadTestProcesses) {
  const std::string why = Hosts::UnavailableReason();
  if (!why.empty()) GTEST_SKIP() << "hosts: no network namespaces here, none to remove: " << why;
  const int removed = Hosts::RemoveStale();
  std::printf("hosts: %d stale namespaces removed\n", removed);
  std::error_code error;
  if (!fs::is_directory("/run/netns", error)) return;
  for (const auto& entry : fs::directory_iterator("/run/netns", error)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("gpsh", 0) != 0) continue;
    const long pid = std::strtol(name.c_str() + 4, nullptr, 10);
    EXPECT_EQ(kill(static_cast<pid_t>(pid), 0), 0) << "stale namespace " << name << " left";
  }
}

}  // namespace
