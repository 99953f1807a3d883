// Farm tests with real processes: a coordinator and workers of the farm_node binary (the
// same command functions gpsfarm registers) on loopback with ephemeral ports, running real MD-GPS
// jobs of a tiny sweep. The store is inspected read-only with the sqlite3 C API. Every wait is
// bounded; nothing asserts on wall-clock durations.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "gps/base/compute_level.h"
#include "gps/farm/wire.h"
#include "gps/testing/farm_messages.h"
#include "gps/testing/farm_process.h"

namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;

// A child process of the gpsfarm binary with stdout and stderr in a log file.
class Process : public gps::testing::ChildProcess {
 public:
  Process(const std::vector<std::string>& args, const fs::path& log)
      : ChildProcess(FARM_NODE, args, log) {}
};

using gps::testing::WaitFor;

std::vector<std::string> Query(const fs::path& db, const std::string& sql) {
  return gps::testing::QueryStore(db, sql);
}

int QueryInt(const fs::path& db, const std::string& sql) {
  return gps::testing::QueryStoreInt(db, sql);
}

// The next envelope on a raw DEALER socket within 10 s; nullopt if none came or it did not decode.
std::optional<gps::farm::Envelope> ReceiveEnvelope(zmq::socket_t& socket) {
  std::vector<zmq::pollitem_t> items = {{socket.handle(), 0, ZMQ_POLLIN, 0}};
  zmq::poll(items, milliseconds(10'000));
  zmq::message_t message;
  if (!socket.recv(message, zmq::recv_flags::dontwait)) return std::nullopt;
  gps::farm::Envelope e;
  if (!gps::farm::Decode(message.data(), message.size(), &e).ok) return std::nullopt;
  return e;
}

std::string QueryText(const fs::path& db, const std::string& sql) {
  const std::vector<std::string> rows = Query(db, sql);
  return rows.empty() ? std::string() : rows.front();
}

std::vector<std::string> FinalRows(const fs::path& db) { return gps::testing::FinalStoreRows(db); }

// Small real MD-GPS jobs: 2 experiments (or only CTRL) x `seeds` seeds x 3 iterations, a few
// seconds each.
std::string SweepText(int seeds, bool both_experiments = true) {
  return gps::testing::TinySweepText(
      {.name = "farmtest", .seeds = seeds, .iterations = 3, .only_control = !both_experiments});
}

// The options that make a worker or client a CURVE client of the coordinator whose public key is
// `keys`/coordinator.pub, with the key pair `keys`/`name`.key.
std::vector<std::string> CurveArgs(const fs::path& keys, const std::string& name) {
  return {"--curve-secret", (keys / (name + ".key")).string(), "--server-key",
          (keys / "coordinator.pub").string()};
}

std::vector<std::string> Concat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

std::string FirstLine(const fs::path& path) {
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);
  return line;
}

unsigned ModeOf(const fs::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return 07777 + 1;
  return static_cast<unsigned>(st.st_mode & 07777);
}

constexpr int kIterations = 3;
constexpr int kExperiments = 2;

class Farm : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("farm_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  fs::path WriteSweep(const std::string& name, int seeds) {
    const fs::path path = dir_ / name;
    std::ofstream(path) << SweepText(seeds);
    return path;
  }

  // Starts a coordinator on `db`; `port` "*" picks one. Returns the endpoint it listens on.
  std::unique_ptr<Process> StartCoordinator(const fs::path& db, const std::string& port,
                                            std::string* endpoint, const std::string& tag,
                                            const std::string& lease_ms = "3000",
                                            const std::vector<std::string>& extra = {}) {
    const fs::path endpoint_file = dir_ / ("endpoint-" + tag);
    fs::remove(endpoint_file);
    auto p = std::make_unique<Process>(
        Concat(
            {"coordinator", "--db", db.string(), "--bind", "tcp://127.0.0.1:" + port, "--lease-ms",
             lease_ms, "--heartbeat-ms", "200", "--endpoint-file", endpoint_file.string()},
            extra),
        dir_ / ("coordinator-" + tag + ".log"));
    EXPECT_TRUE(WaitFor([&] { return fs::exists(endpoint_file); }, 20'000)) << p->Log();
    std::ifstream(endpoint_file) >> *endpoint;
    return p;
  }

  std::unique_ptr<Process> StartWorker(const std::string& endpoint, const std::string& name,
                                       int slots, const std::vector<std::string>& extra = {}) {
    return std::make_unique<Process>(
        Concat({"worker", "--connect", endpoint, "--slots", std::to_string(slots), "--name", name,
                "--heartbeat-ms", "200", "--coordinator-timeout-ms", "1500"},
               extra),
        dir_ / ("worker-" + name + ".log"));
  }

  // Whether this gpsfarm registers `keys` (gps::app::AddKeysCommand, via app/src/commands.cc).
  bool HasKeysCommand() {
    int status = -1;
    // The help text lists the subcommands with their descriptions (`keys --help` would print the
    // main help with status 0 even without the command).
    return Contains(Client({"--help"}, &status, "help"), "Generate a CURVE key pair");
  }

  // Writes `dir`/`name`.key (secret, 0600) and `dir`/`name`.pub with `gpsfarm keys`, or, if this
  // binary does not have that command, with zmq_curve_keypair directly. Returns the public key.
  std::string MakeKeys(const fs::path& dir, const std::string& name) {
    if (HasKeysCommand()) {
      int status = -1;
      const std::string out =
          Client({"keys", "--out", dir.string(), "--name", name}, &status, "keys-" + name);
      EXPECT_EQ(status, 0) << out;
    } else {
      char public_key[41] = {}, secret_key[41] = {};
      EXPECT_EQ(zmq_curve_keypair(public_key, secret_key), 0);
      fs::create_directories(dir);
      const fs::path secret = dir / (name + ".key");
      const int fd = open(secret.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
      const std::string line = std::string(secret_key) + "\n";
      EXPECT_EQ(write(fd, line.data(), line.size()), static_cast<ssize_t>(line.size()));
      close(fd);
      std::ofstream(dir / (name + ".pub")) << public_key << "\n";
    }
    return FirstLine(dir / (name + ".pub"));
  }

  // Runs a client command to completion; returns its output.
  std::string Client(const std::vector<std::string>& args, int* status, const std::string& tag) {
    Process p(args, dir_ / ("client-" + tag + ".log"));
    *status = p.Wait(30'000);
    return p.Log();
  }

  std::string Submit(const std::string& endpoint, const fs::path& sweep, const std::string& tag) {
    int status = -1;
    const std::string out =
        Client({"submit", sweep.string(), "--coordinator", endpoint}, &status, tag);
    EXPECT_EQ(status, 0) << out;
    return out;
  }

  static int DoneJobs(const fs::path& db) {
    return QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'done'");
  }

  // An undisturbed run of the sweep with `seeds` seeds on a fresh store; returns its final rows.
  std::vector<std::string> ReferenceRun(int seeds) {
    const fs::path db = dir_ / "reference.db";
    std::string endpoint;
    auto coordinator = StartCoordinator(db, "*", &endpoint, "reference");
    Submit(endpoint, WriteSweep("reference.yaml", seeds), "reference");
    auto w1 = StartWorker(endpoint, "ref1", 1);
    auto w2 = StartWorker(endpoint, "ref2", 1);
    EXPECT_TRUE(WaitFor([&] { return DoneJobs(db) == kExperiments * seeds; }, 120'000))
        << coordinator->Log();
    return FinalRows(db);
  }

  fs::path dir_;
};

// A coordinator and two workers complete a small real sweep; the store holds exactly the
// expected rows.
TEST_F(Farm, TwoWorkersCompleteASweepWithExactlyTheExpectedRows) {
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main");
  EXPECT_NE(
      Submit(endpoint, WriteSweep("sweep.yaml", 2), "submit").find("4 new jobs, 0 already exist"),
      std::string::npos);
  auto w1 = StartWorker(endpoint, "w1", 1);
  auto w2 = StartWorker(endpoint, "w2", 1);
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 4; }, 120'000)) << coordinator->Log();

  // Both workers took part; one attempt per job; 3 iterations per job, every one once.
  EXPECT_EQ(QueryInt(db, "SELECT count(DISTINCT worker) FROM attempts"), 2);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'completed'"), 4);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts"), 4);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM iterations"), 4 * kIterations);
  EXPECT_EQ(Query(db,
                  "SELECT job_id, group_concat(iteration) FROM (SELECT job_id, iteration FROM "
                  "iterations ORDER BY 1, 2) GROUP BY job_id HAVING group_concat(iteration) "
                  "<> '1,2,3'")
                .size(),
            0u);
  // Per iteration one row with its message: M*N = 6 sample, M = 2 policy and 2 test costs (the
  // message's conditions and curves are checked by the store's own tests).
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM iterations WHERE result IS NULL"), 0);
  EXPECT_EQ(QueryInt(db,
                     "SELECT sum(json_array_length(sample_costs) + "
                     "json_array_length(policy_costs) + json_array_length(test_costs)) "
                     "FROM iterations"),
            12 * (6 + 2 + 2));
  EXPECT_EQ(QueryInt(db, "SELECT sum(json_array_length(sample_costs)) FROM iterations"), 12 * 6);
  EXPECT_EQ(QueryInt(db, "SELECT sum(json_array_length(policy_costs)) FROM iterations"), 12 * 2);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM iterations WHERE policy_variance_mean IS NULL"), 0);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM trajectory_distances"), 0);
  EXPECT_EQ(QueryInt(db, "SELECT count(DISTINCT seed) FROM jobs"), 2);

  // status reports the finished sweep.
  int status = -1;
  const std::string text =
      Client({"status", "--seeds", "--coordinator", endpoint}, &status, "status");
  EXPECT_EQ(status, 0) << text;
  EXPECT_NE(text.find("CTRL"), std::string::npos) << text;
  EXPECT_NE(text.find("remaining iterations: 0"), std::string::npos) << text;

  // Idle workers exit cleanly on SIGTERM (nothing to hand back); the coordinator stops on SIGTERM.
  w1->Signal(SIGTERM);
  w2->Signal(SIGTERM);
  EXPECT_EQ(w1->Wait(20'000), 0) << w1->Log();
  EXPECT_EQ(w2->Wait(20'000), 0) << w2->Log();
  coordinator->Signal(SIGTERM);
  EXPECT_EQ(coordinator->Wait(20'000), 0) << coordinator->Log();
}

// A job's compute level (compute.level) is part of its configuration; a worker whose CPU lacks it
// never runs it (docs/farm-guide.md "Compute levels"). Three workers and two x86_64_v3 jobs:
//  * "liar" runs only the baseline (--pretend-levels) but lists x86_64_v3 in its Hello
//    (--advertise-levels), as an outdated coordinator would ignore: it is granted a job, refuses
//    it with the reason, and is granted no other of that level; the refusal spends no attempt;
//  * "old" runs and lists only the baseline: it is granted nothing;
//  * "avx2" (this CPU) runs both jobs, and the store says they ran at x86_64_v3.
TEST_F(Farm, AJobGoesOnlyToAWorkerWhoseCpuRunsItsComputeLevel) {
  if (!gps::CheckComputeLevel(gps::ComputeLevel::kX86_64_v3).ok()) {
    GTEST_SKIP() << "this CPU lacks x86-64-v3: no worker here could run the job";
  }
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main");
  const fs::path sweep = dir_ / "sweep.yaml";
  std::ofstream(sweep) << gps::testing::TinySweepText(
      {.name = "levels", .seeds = 2, .iterations = 2, .only_control = true});
  int status = -1;
  const std::string submitted = Client({"submit", sweep.string(), "--coordinator", endpoint,
                                        "--name", "levels-v3", "--set", "compute.level=x86_64_v3"},
                                       &status, "submit");
  ASSERT_EQ(status, 0) << submitted;
  auto liar =
      StartWorker(endpoint, "liar", 1,
                  {"--pretend-levels", "baseline", "--advertise-levels", "baseline,x86_64_v3"});
  auto old = StartWorker(endpoint, "old", 1, {"--pretend-levels", "baseline"});
  ASSERT_TRUE(WaitFor(
      [&] {
        return QueryInt(db, "SELECT count(*) FROM attempts WHERE worker = 'liar'") >= 1 &&
               QueryInt(db, "SELECT count(*) FROM workers WHERE name = 'old'") == 1;
      },
      60'000))
      << coordinator->Log() << liar->Log();
  auto avx2 = StartWorker(endpoint, "avx2", 1);
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 2; }, 120'000)) << coordinator->Log();

  EXPECT_EQ(Query(db, "SELECT outcome FROM attempts WHERE worker = 'liar'"),
            std::vector<std::string>{"handed_back"});
  const std::string reason = QueryText(db, "SELECT error FROM attempts WHERE worker = 'liar'");
  EXPECT_TRUE(Contains(reason, "x86_64_v3") && Contains(reason, "--pretend-levels")) << reason;
  EXPECT_TRUE(Contains(liar->Log(), "refused")) << liar->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE worker = 'old'"), 0);
  EXPECT_EQ(Query(db,
                  "SELECT DISTINCT outcome || ' ' || compute_level FROM attempts WHERE "
                  "worker = 'avx2'"),
            std::vector<std::string>{"completed x86_64_v3"});
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE worker = 'avx2'"), 2);
  EXPECT_EQ(QueryInt(db, "SELECT sum(attempts_used) FROM jobs"), 2);  // the refusal cost none
  for (auto* worker : {&liar, &old, &avx2}) (*worker)->Signal(SIGTERM);
  for (auto* worker : {&liar, &old, &avx2}) EXPECT_EQ((*worker)->Wait(20'000), 0);
  coordinator->Signal(SIGTERM);
  EXPECT_EQ(coordinator->Wait(20'000), 0) << coordinator->Log();
}

// A worker SIGKILLed mid-job: the job is re-leased and completes; no iteration of the
// dead attempt counts; no row is duplicated; the numbers equal an undisturbed run's.
TEST_F(Farm, KilledWorkersJobIsReleasedAndCompletesWithTheSameRows) {
  const std::vector<std::string> reference = ReferenceRun(2);
  ASSERT_FALSE(reference.empty());

  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main", "1500");
  Submit(endpoint, WriteSweep("sweep.yaml", 2), "submit");
  auto victim = StartWorker(endpoint, "victim", 2);
  // Mid-job: at least one iteration stored, no job finished yet.
  ASSERT_TRUE(WaitFor([&] { return QueryInt(db, "SELECT count(*) FROM iterations") >= 1; }, 60'000))
      << coordinator->Log();
  victim->Signal(SIGKILL);
  victim->Wait(5000);
  const int running_at_kill =
      QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'running' AND worker = 'victim'");
  auto rescuer = StartWorker(endpoint, "rescuer", 2);
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 4; }, 120'000)) << coordinator->Log();

  EXPECT_GE(running_at_kill, 1);
  // Every attempt the victim held at its death was lost and re-leased to the rescuer.
  EXPECT_EQ(
      QueryInt(db, "SELECT count(*) FROM attempts WHERE worker = 'victim' AND outcome = 'lost'"),
      running_at_kill);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'running'"), 0);
  EXPECT_EQ(QueryInt(db,
                     "SELECT count(*) FROM jobs j JOIN attempts a ON a.job_id = j.job_id AND "
                     "a.attempt = j.current_attempt WHERE a.outcome <> 'completed'"),
            0);
  // Completed attempts: exactly 3 iterations per job; the dead attempts' partial rows stay
  // separate (kept for debugging) and are not what the job's curve is made of.
  EXPECT_EQ(QueryInt(db,
                     "SELECT count(*) FROM jobs j JOIN iterations i ON i.job_id = j.job_id AND "
                     "i.attempt = j.current_attempt"),
            4 * kIterations);
  EXPECT_EQ(FinalRows(db), reference);
}

// A worker that falls silent with its connection open (SIGSTOP: a hung host, or a network cut the
// coordinator's TCP does not see yet) loses its lease; while the coordinator still counts it as
// connected (a worker is forgotten after five expected heartbeats, here 5 s, longer than the 3 s
// lease) it used to be granted the job just requeued, in the same pass, and the job lost another
// lease and attempt. Now a worker whose lease expired gets nothing until it is heard from again:
// the job waits for the rescuer and completes in its second attempt.
TEST_F(Farm, AWorkerWhoseLeaseExpiredGetsNoJobUntilItIsHeardFromAgain) {
  const fs::path db = dir_ / "farm.db";
  const fs::path endpoint_file = dir_ / "endpoint-silent";
  Process coordinator(
      {"coordinator", "--db", db.string(), "--bind", "tcp://127.0.0.1:*", "--lease-ms", "3000",
       "--heartbeat-ms", "1000", "--endpoint-file", endpoint_file.string()},
      dir_ / "coordinator-silent.log");
  ASSERT_TRUE(WaitFor([&] { return fs::exists(endpoint_file); }, 20'000)) << coordinator.Log();
  std::string endpoint;
  std::ifstream(endpoint_file) >> endpoint;
  const fs::path sweep = dir_ / "sweep.yaml";
  std::ofstream(sweep) << SweepText(1, /*both_experiments=*/false);
  Submit(endpoint, sweep, "submit");
  auto sleeper = StartWorker(endpoint, "sleeper", 1);
  ASSERT_TRUE(WaitFor([&] { return QueryInt(db, "SELECT count(*) FROM iterations") >= 1; }, 60'000))
      << coordinator.Log();
  sleeper->Signal(SIGSTOP);
  ASSERT_TRUE(WaitFor(
      [&] { return QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'lost'") == 1; },
      30'000))
      << coordinator.Log();
  auto rescuer = StartWorker(endpoint, "rescuer", 1);
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 1; }, 120'000)) << coordinator.Log();
  EXPECT_EQ(Query(db, "SELECT attempt, worker, outcome FROM attempts ORDER BY attempt"),
            (std::vector<std::string>{"1|sleeper|lost", "2|rescuer|completed"}))
      << coordinator.Log();
  sleeper->Signal(SIGCONT);
}

// A lease that expires while the store's disk is full: the store refuses to record its end, so
// it still calls the attempt running while the scheduler has requeued the job. The coordinator
// must keep that end and write it once the disk has room; before, every later grant of the job
// was refused ("running, not queued") at every tick and the farm stalled for good. Needs a tmpfs
// of its own (root); skipped otherwise.
TEST_F(Farm, ALeaseLostWhileTheDiskIsFullIsStoredOnceThereIsRoomAndTheJobCompletes) {
  const fs::path disk = dir_ / "small-disk";
  fs::create_directories(disk);
  if (geteuid() != 0 || mount("tmpfs", disk.c_str(), "tmpfs", 0, "size=64m,mode=0755") != 0) {
    GTEST_SKIP() << "needs root to mount a small tmpfs for the full disk (" << std::strerror(errno)
                 << ")";
  }
  struct Unmount {
    fs::path path;
    ~Unmount() { umount2(path.c_str(), MNT_DETACH); }
  } unmount{disk};
  const fs::path db = disk / "farm.db";
  const fs::path endpoint_file = dir_ / "endpoint-full";
  const fs::path log = dir_ / "coordinator-full.log";
  Process coordinator(
      {"coordinator", "--db", db.string(), "--bind", "tcp://127.0.0.1:*", "--lease-ms", "3000",
       "--heartbeat-ms", "500", "--endpoint-file", endpoint_file.string()},
      log);
  ASSERT_TRUE(WaitFor([&] { return fs::exists(endpoint_file); }, 20'000)) << coordinator.Log();
  std::string endpoint;
  std::ifstream(endpoint_file) >> endpoint;
  const fs::path sweep = dir_ / "sweep.yaml";
  std::ofstream(sweep) << SweepText(1, /*both_experiments=*/false);
  Submit(endpoint, sweep, "submit");
  auto sleeper = StartWorker(endpoint, "sleeper", 1);
  ASSERT_TRUE(WaitFor([&] { return QueryInt(db, "SELECT count(*) FROM iterations") >= 1; }, 60'000))
      << coordinator.Log();
  sleeper->Signal(SIGSTOP);
  // Fill the disk to the last byte, then wait for the lease to expire against it.
  const fs::path filler = disk / "filler";
  {
    std::FILE* f = std::fopen(filler.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    const std::vector<char> block(1 << 16, 'x');
    while (std::fwrite(block.data(), 1, block.size(), f) == block.size()) {
    }
    while (std::fwrite(block.data(), 1, 1, f) == 1) {
    }
    std::fclose(f);
  }
  ASSERT_TRUE(WaitFor(
      [&] { return coordinator.Log().find("persisting the end of job") != std::string::npos; },
      30'000))
      << coordinator.Log();
  auto rescuer = StartWorker(endpoint, "rescuer", 1);
  std::this_thread::sleep_for(milliseconds(2000));  // grants tried against the full disk
  fs::remove(filler);
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 1; }, 120'000)) << coordinator.Log();
  const std::vector<std::string> attempts =
      Query(db, "SELECT worker, outcome FROM attempts ORDER BY attempt");
  ASSERT_GE(attempts.size(), 2u);
  EXPECT_EQ(attempts.front(), "sleeper|lost") << coordinator.Log();
  EXPECT_EQ(attempts.back(), "rescuer|completed") << coordinator.Log();
  // A refused grant spends an attempt number, but not one per tick while the disk was full.
  EXPECT_LE(QueryInt(db, "SELECT max(attempt) FROM attempts"), 30) << coordinator.Log();
  sleeper->Signal(SIGCONT);
}

// The coordinator SIGKILLed mid-sweep and restarted on the same store: the sweep completes
// with the same final rows as an undisturbed run.
TEST_F(Farm, CoordinatorKilledAndRestartedCompletesWithTheSameRows) {
  const std::vector<std::string> reference = ReferenceRun(2);
  ASSERT_FALSE(reference.empty());

  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "first");
  const std::string port = endpoint.substr(endpoint.rfind(':') + 1);
  Submit(endpoint, WriteSweep("sweep.yaml", 2), "submit");
  auto w1 = StartWorker(endpoint, "w1", 1);
  auto w2 = StartWorker(endpoint, "w2", 1);
  ASSERT_TRUE(WaitFor([&] { return QueryInt(db, "SELECT count(*) FROM iterations") >= 1; }, 60'000))
      << coordinator->Log();
  coordinator->Signal(SIGKILL);
  coordinator->Wait(5000);
  ASSERT_LT(DoneJobs(db), 4) << "the sweep finished before the kill; make the jobs longer";
  // The workers keep training and spool their results while no coordinator answers.
  std::this_thread::sleep_for(milliseconds(500));
  std::string again;
  auto restarted = StartCoordinator(db, port, &again, "second");
  EXPECT_EQ(again, endpoint);
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 4; }, 120'000)) << restarted->Log();
  EXPECT_EQ(QueryInt(db,
                     "SELECT count(*) FROM jobs j JOIN iterations i ON i.job_id = j.job_id AND "
                     "i.attempt = j.current_attempt"),
            4 * kIterations);
  EXPECT_EQ(FinalRows(db), reference);
  EXPECT_NE(restarted->Log().find("restored"), std::string::npos);
}

// Submitting the same sweep twice adds no job; adding a seed adds exactly its jobs.
TEST_F(Farm, ResubmittingAddsNothingAndANewSeedAddsExactlyItsJobs) {
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main");
  const fs::path two = WriteSweep("two.yaml", 2);
  EXPECT_NE(Submit(endpoint, two, "1").find("farmtest: 4 new jobs, 0 already exist"),
            std::string::npos);
  EXPECT_NE(Submit(endpoint, two, "2").find("farmtest: 0 new jobs, 4 already exist"),
            std::string::npos);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs"), 4);
  const std::string three = Submit(endpoint, WriteSweep("three.yaml", 3), "3");
  EXPECT_NE(three.find("farmtest: 2 new jobs, 4 already exist"), std::string::npos) << three;
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs"), 6);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE seed = 2"), 2);
  // A file with an error is refused with the loader's diagnostics and adds nothing.
  const fs::path bad = dir_ / "bad.yaml";
  std::ofstream(bad)
      << "name: farmtest\nseeds: 2\nexperiments:\n  X:\n    set:\n      itrations: 3\n";
  int status = -1;
  const std::string out =
      Client({"submit", bad.string(), "--coordinator", endpoint}, &status, "bad");
  EXPECT_EQ(status, 2) << out;
  EXPECT_NE(out.find("itrations"), std::string::npos) << out;
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs"), 6);
  // status shows the queued jobs per experiment; cancel takes them all.
  const std::string text = Client({"status", "--coordinator", endpoint}, &status, "status");
  EXPECT_EQ(status, 0);
  EXPECT_NE(text.find("remaining iterations: 18"), std::string::npos) << text;
  const std::string cancelled =
      Client({"cancel", "--sweep", "farmtest", "--coordinator", endpoint}, &status, "cancel");
  EXPECT_EQ(status, 0) << cancelled;
  EXPECT_NE(cancelled.find("cancelled 6 jobs"), std::string::npos) << cancelled;
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'cancelled'"), 6);
}

// Malformed, truncated and wrong-version messages are refused and logged; the coordinator
// keeps serving.
TEST_F(Farm, BadMessagesAreRefusedAndLoggedAndTheCoordinatorKeepsServing) {
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main");

  zmq::context_t context(1);
  zmq::socket_t socket(context, zmq::socket_type::dealer);
  socket.set(zmq::sockopt::linger, 0);
  socket.connect(endpoint);
  auto reply = [&socket] { return ReceiveEnvelope(socket); };
  auto expect_error = [&](gps::farm::Error::Code code, const std::string& what) {
    const auto e = reply();
    ASSERT_TRUE(e.has_value()) << what;
    ASSERT_TRUE(e->has_error()) << what;
    EXPECT_EQ(e->error().code(), code) << what << ": " << e->error().message();
    EXPECT_EQ(e->error().supported_version(), gps::farm::kProtocolVersion);
  };

  socket.send(zmq::str_buffer("\xff\xfe garbage that is no envelope"), zmq::send_flags::none);
  expect_error(gps::farm::Error::MALFORMED, "garbage");

  gps::farm::Envelope submit;
  submit.mutable_submit()->set_sweep_text(SweepText(2));
  const std::string bytes = gps::farm::Encode(submit);
  socket.send(zmq::buffer(bytes.substr(0, bytes.size() / 2)), zmq::send_flags::none);
  expect_error(gps::farm::Error::MALFORMED, "truncated");

  gps::farm::Envelope future = submit;
  future.set_protocol_version(gps::farm::kProtocolVersion + 1);
  const std::string future_bytes = future.SerializeAsString();
  socket.send(zmq::buffer(future_bytes), zmq::send_flags::none);
  expect_error(gps::farm::Error::VERSION_MISMATCH, "wrong version");

  socket.send(zmq::buffer(bytes), zmq::send_flags::sndmore);
  socket.send(zmq::buffer(bytes), zmq::send_flags::none);
  expect_error(gps::farm::Error::MALFORMED, "two frames");

  gps::farm::Envelope results;  // results from a worker that never said hello
  results.mutable_results()->set_job_id("0123456789abcdef");
  socket.send(zmq::buffer(gps::farm::Encode(results)), zmq::send_flags::none);
  expect_error(gps::farm::Error::UNEXPECTED, "results before hello");

  // Still serving: a valid request gets its reply, and nothing was stored from the bad ones.
  gps::farm::Envelope status;
  status.mutable_status();
  socket.send(zmq::buffer(gps::farm::Encode(status)), zmq::send_flags::none);
  const auto answer = reply();
  ASSERT_TRUE(answer.has_value());
  EXPECT_TRUE(answer->has_status_reply());
  EXPECT_TRUE(answer->status_reply().ok());
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs"), 0);
  EXPECT_TRUE(coordinator->running());

  const std::string log = coordinator->Log();
  EXPECT_NE(log.find("malformed message ("), std::string::npos) << log;
  const std::string version_refused =
      "protocol version " + std::to_string(gps::farm::kProtocolVersion + 1) +
      " refused: this build speaks version " + std::to_string(gps::farm::kProtocolVersion);
  EXPECT_NE(log.find(version_refused), std::string::npos) << log;
  EXPECT_NE(log.find("expected 1 frame, got 2"), std::string::npos) << log;
  int refused = 0;
  for (std::size_t at = log.find("refused message"); at != std::string::npos;
       at = log.find("refused message", at + 1)) {
    ++refused;
  }
  EXPECT_EQ(refused, 5) << log;
}

// A worker whose results the store refuses (here: two phases of the same name) must not keep the
// job forever by re-sending them: the attempt fails with the store's reason and the worker gets a
// Cancel; with a budget of one attempt the job is failed, with that reason on record.
// A coordinator that speaks another protocol version refuses the worker's hello: the worker
// stops retrying and exits with kExitRefused (5), not 0, so a supervisor sees it cannot work.
TEST_F(Farm, AWorkerRefusedForItsProtocolVersionExitsWithStatusFive) {
  zmq::context_t context(1);
  zmq::socket_t router(context, zmq::socket_type::router);
  router.set(zmq::sockopt::linger, 0);
  router.bind("tcp://127.0.0.1:*");
  const std::string endpoint = router.get(zmq::sockopt::last_endpoint);
  auto worker = StartWorker(endpoint, "old", 1);

  std::vector<zmq::pollitem_t> items = {{router.handle(), 0, ZMQ_POLLIN, 0}};
  ASSERT_EQ(zmq::poll(items, std::chrono::milliseconds(20'000)), 1) << worker->Log();
  zmq::message_t routing_id, hello;
  ASSERT_TRUE(router.recv(routing_id));
  ASSERT_TRUE(router.recv(hello));
  gps::farm::Envelope envelope;
  ASSERT_TRUE(gps::farm::Decode(hello.data(), hello.size(), &envelope).ok);
  ASSERT_TRUE(envelope.has_hello());

  gps::farm::Envelope refusal;
  refusal.mutable_error()->set_code(gps::farm::Error::VERSION_MISMATCH);
  refusal.mutable_error()->set_message("this coordinator speaks another version");
  const std::string bytes = gps::farm::Encode(refusal);
  router.send(routing_id, zmq::send_flags::sndmore);
  router.send(zmq::buffer(bytes), zmq::send_flags::none);

  EXPECT_EQ(worker->Wait(20'000), 5) << worker->Log();
  EXPECT_TRUE(Contains(worker->Log(), "coordinator refused us")) << worker->Log();
}

TEST_F(Farm, ResultsTheStoreRefusesFailTheAttemptInsteadOfLoopingForever) {
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main");
  zmq::context_t context(1);
  auto connect = [&](zmq::socket_t& socket) {
    socket.set(zmq::sockopt::linger, 0);
    socket.connect(endpoint);
  };
  zmq::socket_t client(context, zmq::socket_type::dealer);
  connect(client);
  gps::farm::Envelope submit;
  submit.mutable_submit()->set_sweep_text(SweepText(1, /*both_experiments=*/false));
  submit.mutable_submit()->set_max_attempts(1);
  client.send(zmq::buffer(gps::farm::Encode(submit)), zmq::send_flags::none);
  const auto submitted = ReceiveEnvelope(client);
  ASSERT_TRUE(submitted.has_value() && submitted->has_submit_reply());
  ASSERT_EQ(submitted->submit_reply().new_jobs(), 1) << submitted->submit_reply().error();

  zmq::socket_t worker(context, zmq::socket_type::dealer);
  connect(worker);
  gps::farm::Envelope hello;
  hello.mutable_hello()->set_worker("bad-worker");
  hello.mutable_hello()->set_host("test");
  hello.mutable_hello()->set_slots(1);
  worker.send(zmq::buffer(gps::farm::Encode(hello)), zmq::send_flags::none);
  std::optional<gps::farm::Envelope> assign;
  for (int i = 0; i < 5 && !(assign && assign->has_assign()); ++i) assign = ReceiveEnvelope(worker);
  ASSERT_TRUE(assign.has_value() && assign->has_assign());

  gps::farm::Envelope results;
  results.mutable_results()->set_job_id(assign->assign().job_id());
  results.mutable_results()->set_attempt(assign->assign().attempt());
  // Complete for the configuration (M = 2, N = 3, 2 held out), so the coordinator passes it on.
  gps::farm::IterationResult* r = results.mutable_results()->add_iterations();
  *r = gps::testing::IterationResultFor(1, 2, 3, 2);
  gps::farm::PhaseSeconds* phase = r->add_seconds();
  phase->set_phase("sample");  // twice: the store refuses the record
  phase->set_seconds(0.1);
  worker.send(zmq::buffer(gps::farm::Encode(results)), zmq::send_flags::none);
  std::optional<gps::farm::Envelope> cancel;
  for (int i = 0; i < 5 && !(cancel && cancel->has_cancel()); ++i) cancel = ReceiveEnvelope(worker);
  ASSERT_TRUE(cancel.has_value() && cancel->has_cancel());
  EXPECT_NE(cancel->cancel().reason().find("results refused by the store"), std::string::npos)
      << cancel->cancel().reason();
  EXPECT_EQ(QueryText(db, "SELECT state FROM jobs"), "failed");
  EXPECT_EQ(QueryText(db, "SELECT outcome FROM attempts"), "failed");
  EXPECT_NE(QueryText(db, "SELECT error FROM jobs").find("phase names must be unique"),
            std::string::npos);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM iterations"), 0);
  EXPECT_TRUE(coordinator->running());
}

// Security by default: a non-loopback bind is refused without CURVE keys or
// --insecure; --insecure warns; with keys and an allow-list it listens, encrypted, without the
// warning; keys without an allow-list are refused (that would authenticate nobody).
TEST_F(Farm, NonLoopbackBindNeedsCurveKeysOrInsecure) {
  Process refused({"coordinator", "--db", (dir_ / "a.db").string(), "--bind", "tcp://0.0.0.0:*"},
                  dir_ / "refused.log");
  EXPECT_EQ(refused.Wait(20'000), 2);
  EXPECT_TRUE(Contains(refused.Log(), "refusing to bind tcp://0.0.0.0:*")) << refused.Log();
  EXPECT_TRUE(Contains(refused.Log(), "--curve-secret and --allow")) << refused.Log();
  const fs::path endpoint_file = dir_ / "endpoint";
  Process insecure({"coordinator", "--db", (dir_ / "b.db").string(), "--bind", "tcp://0.0.0.0:*",
                    "--insecure", "--endpoint-file", endpoint_file.string()},
                   dir_ / "insecure.log");
  EXPECT_TRUE(WaitFor([&] { return fs::exists(endpoint_file); }, 20'000)) << insecure.Log();
  EXPECT_TRUE(Contains(insecure.Log(), "WITHOUT authentication")) << insecure.Log();
  insecure.Signal(SIGTERM);
  EXPECT_EQ(insecure.Wait(20'000), 0);

  const fs::path keys = dir_ / "keys";
  MakeKeys(keys, "coordinator");
  MakeKeys(keys, "client");
  const fs::path allow = dir_ / "allow";
  fs::create_directories(allow);
  fs::copy_file(keys / "client.pub", allow / "client.pub");
  Process no_allow({"coordinator", "--db", (dir_ / "c.db").string(), "--bind", "tcp://0.0.0.0:*",
                    "--curve-secret", (keys / "coordinator.key").string()},
                   dir_ / "no-allow.log");
  EXPECT_EQ(no_allow.Wait(20'000), 2);
  EXPECT_TRUE(Contains(no_allow.Log(), "would authenticate nobody")) << no_allow.Log();

  const fs::path curve_endpoint_file = dir_ / "curve-endpoint";
  Process curve({"coordinator", "--db", (dir_ / "d.db").string(), "--bind", "tcp://0.0.0.0:*",
                 "--curve-secret", (keys / "coordinator.key").string(), "--allow", allow.string(),
                 "--endpoint-file", curve_endpoint_file.string()},
                dir_ / "curve.log");
  ASSERT_TRUE(WaitFor([&] { return fs::exists(curve_endpoint_file); }, 20'000)) << curve.Log();
  EXPECT_TRUE(Contains(curve.Log(), "CURVE on")) << curve.Log();
  EXPECT_FALSE(Contains(curve.Log(), "WITHOUT authentication")) << curve.Log();
  // The listed client is answered over the wildcard bind.
  const std::string bound = FirstLine(curve_endpoint_file);
  const std::string endpoint = "tcp://127.0.0.1:" + bound.substr(bound.rfind(':') + 1);
  int status = -1;
  const std::string text = Client(
      Concat({"status", "--coordinator", endpoint}, CurveArgs(keys, "client")), &status, "status");
  EXPECT_EQ(status, 0) << text;
  EXPECT_TRUE(Contains(text, "workers connected: 0")) << text;
  curve.Signal(SIGTERM);
  EXPECT_EQ(curve.Wait(20'000), 0);
}

// SIGHUP makes a CURVE coordinator re-read its allow-list: a worker refused before is admitted once
// its key is listed, without a restart, and runs the queued job; a list that no longer loads keeps
// the old one (and says so).
TEST_F(Farm, AllowListIsReloadedOnSighup) {
  const fs::path keys = dir_ / "keys";
  MakeKeys(keys, "coordinator");
  MakeKeys(keys, "client");
  const std::string late_key = MakeKeys(keys, "late-worker");
  const fs::path allow = dir_ / "allow";
  fs::create_directories(allow);
  fs::copy_file(keys / "client.pub", allow / "client.pub");
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(
      db, "*", &endpoint, "curve", "3000",
      {"--curve-secret", (keys / "coordinator.key").string(), "--allow", allow.string()});
  const fs::path sweep = dir_ / "sweep.yaml";
  std::ofstream(sweep) << SweepText(1, /*both_experiments=*/false);
  int status = -1;
  const std::string submitted = Client(
      Concat({"submit", sweep.string(), "--coordinator", endpoint}, CurveArgs(keys, "client")),
      &status, "submit");
  ASSERT_EQ(status, 0) << submitted;

  auto worker = StartWorker(endpoint, "late", 1, CurveArgs(keys, "late-worker"));
  ASSERT_TRUE(WaitFor([&] { return Contains(coordinator->Log(), "refused CURVE key " + late_key); },
                      20'000))
      << coordinator->Log();
  fs::copy_file(keys / "late-worker.pub", allow / "late-worker.pub");
  coordinator->Signal(SIGHUP);
  EXPECT_TRUE(WaitFor(
      [&] { return Contains(coordinator->Log(), "2 admitted client keys (were 1)"); }, 10'000))
      << coordinator->Log();
  EXPECT_TRUE(WaitFor(
      [&] { return QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'done'") == 1; }, 120'000))
      << coordinator->Log() << worker->Log();

  // A broken list is not applied: the admitted keys stay.
  std::ofstream(allow / "broken.pub") << "not a key\n";
  coordinator->Signal(SIGHUP);
  EXPECT_TRUE(
      WaitFor([&] { return Contains(coordinator->Log(), "not reloaded, keeping the 2"); }, 10'000))
      << coordinator->Log();
  worker->Signal(SIGTERM);
  EXPECT_EQ(worker->Wait(20'000), 0) << worker->Log();
  coordinator->Signal(SIGTERM);
  EXPECT_EQ(coordinator->Wait(20'000), 0) << coordinator->Log();
}

// A CURVE coordinator with an allow-list. A worker with an unlisted key cannot
// connect (its job stays queued; the refusal is logged with the key on both sides); a client with
// an unlisted key, without keys or with the wrong server key gets no reply (a clear error, and a
// log line on the coordinator); a listed worker completes the job and a listed client is answered.
TEST_F(Farm, CurveCoordinatorAdmitsOnlyListedWorkersAndClients) {
  const fs::path keys = dir_ / "keys";
  MakeKeys(keys, "coordinator");
  MakeKeys(keys, "good-worker");
  MakeKeys(keys, "good-client");
  const std::string bad_worker_key = MakeKeys(keys, "bad-worker");
  const std::string bad_client_key = MakeKeys(keys, "bad-client");
  const fs::path allow = dir_ / "allow";
  fs::create_directories(allow);
  fs::copy_file(keys / "good-worker.pub", allow / "good-worker.pub");
  fs::copy_file(keys / "good-client.pub", allow / "good-client.pub");

  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(
      db, "*", &endpoint, "curve", "3000",
      {"--curve-secret", (keys / "coordinator.key").string(), "--allow", allow.string()});
  EXPECT_TRUE(Contains(coordinator->Log(), "2 admitted client keys")) << coordinator->Log();
  int status = -1;
  const fs::path sweep = dir_ / "sweep.yaml";
  std::ofstream(sweep) << SweepText(1, /*both_experiments=*/false);
  const std::string submitted = Client(
      Concat({"submit", sweep.string(), "--coordinator", endpoint}, CurveArgs(keys, "good-client")),
      &status, "submit");
  ASSERT_EQ(status, 0) << submitted;
  EXPECT_TRUE(Contains(submitted, "1 new jobs")) << submitted;

  // An unlisted worker is refused; it logs why; the job stays queued and nobody holds it.
  auto intruder = StartWorker(endpoint, "intruder", 1, CurveArgs(keys, "bad-worker"));
  EXPECT_TRUE(WaitFor(
      [&] { return Contains(coordinator->Log(), "refused CURVE key " + bad_worker_key); }, 20'000))
      << coordinator->Log();
  EXPECT_TRUE(WaitFor([&] { return Contains(intruder->Log(), "refused our CURVE key"); }, 20'000))
      << intruder->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'queued'"), 1);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts"), 0);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM workers"), 0);
  EXPECT_FALSE(Contains(coordinator->Log(), "worker intruder")) << coordinator->Log();
  intruder->Signal(SIGTERM);
  EXPECT_EQ(intruder->Wait(20'000), 0) << intruder->Log();

  // An unlisted client: refused at the handshake, so no status reply; it says so at once.
  std::string text = Client(Concat({"status", "--coordinator", endpoint, "--timeout-ms", "10000"},
                                   CurveArgs(keys, "bad-client")),
                            &status, "bad-client");
  EXPECT_EQ(status, 4) << text;
  EXPECT_TRUE(Contains(text, "refused our CURVE key")) << text;
  EXPECT_FALSE(Contains(text, "workers connected")) << text;
  EXPECT_TRUE(Contains(coordinator->Log(), "refused CURVE key " + bad_client_key))
      << coordinator->Log();
  // A client without keys, and a listed client that takes another key for the coordinator's, fail
  // the handshake: no reply; they report the failed handshake (libzmq names it as a mechanism
  // mismatch or a broken pipe, whichever it sees first) or, had no event come, the timeout, with
  // what to check either way. The coordinator logs both failures.
  for (const auto& [tag, args] : std::vector<std::pair<std::string, std::vector<std::string>>>{
           {"no-keys", {}},
           {"wrong-server-key",
            {"--curve-secret", (keys / "good-client.key").string(), "--server-key",
             (keys / "bad-worker.pub").string()}}}) {
    text = Client(Concat({"status", "--coordinator", endpoint, "--timeout-ms", "3000"}, args),
                  &status, tag);
    EXPECT_EQ(status, 4) << tag << ": " << text;
    EXPECT_FALSE(Contains(text, "workers connected")) << tag << ": " << text;
    EXPECT_TRUE(Contains(text, "security handshake with " + endpoint + " failed") ||
                Contains(text, "no reply from the coordinator"))
        << tag << ": " << text;
    EXPECT_TRUE(Contains(text, "--curve-secret") || Contains(text, "--server-key"))
        << tag << ": " << text;
  }
  // (The keyless client's failure reaches the coordinator as a mechanism mismatch or, if the
  // client hung up first, as a broken pipe; a wrong server key is always a cryptographic error.)
  const std::string failed = "a peer failed the CURVE handshake on " + endpoint;
  EXPECT_TRUE(WaitFor([&] { return Contains(coordinator->Log(), failed); }, 10'000))
      << coordinator->Log();
  EXPECT_TRUE(
      WaitFor([&] { return Contains(coordinator->Log(), "(cryptographic error)"); }, 10'000))
      << coordinator->Log();

  // A listed worker is admitted under its key's name and completes the job.
  auto worker = StartWorker(endpoint, "admitted", 1, CurveArgs(keys, "good-worker"));
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 1; }, 120'000)) << coordinator->Log();
  EXPECT_TRUE(Contains(coordinator->Log(), "CURVE key 'good-worker'")) << coordinator->Log();
  EXPECT_EQ(Query(db, "SELECT worker, outcome FROM attempts"),
            std::vector<std::string>{"admitted|completed"});
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM iterations"), kIterations);
  text = Client(Concat({"status", "--coordinator", endpoint}, CurveArgs(keys, "good-client")),
                &status, "good-client");
  EXPECT_EQ(status, 0) << text;
  EXPECT_TRUE(Contains(text, "remaining iterations: 0")) << text;

  worker->Signal(SIGTERM);
  EXPECT_EQ(worker->Wait(20'000), 0) << worker->Log();
  coordinator->Signal(SIGTERM);
  EXPECT_EQ(coordinator->Wait(20'000), 0) << coordinator->Log();
}

// Every socket a worker opens is a CURVE client, including the new
// one of each reconnect. The coordinator (CURVE) is SIGKILLed mid-sweep and restarted on the same
// port, keys and store; the worker reconnects, is admitted again and the sweep completes with
// exactly the expected rows.
TEST_F(Farm, CurveWorkerReconnectsToARestartedCoordinator) {
  const fs::path keys = dir_ / "keys";
  MakeKeys(keys, "coordinator");
  MakeKeys(keys, "good-worker");
  MakeKeys(keys, "good-client");
  const fs::path allow = dir_ / "allowed.txt";  // the list-file form of --allow
  std::ofstream(allow) << FirstLine(keys / "good-worker.pub") << " worker-key\n"
                       << FirstLine(keys / "good-client.pub") << " client-key\n";
  const std::vector<std::string> curve = {"--curve-secret", (keys / "coordinator.key").string(),
                                          "--allow", allow.string()};
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "first", "3000", curve);
  const std::string port = endpoint.substr(endpoint.rfind(':') + 1);
  int status = -1;
  const std::string submitted =
      Client(Concat({"submit", WriteSweep("sweep.yaml", 2).string(), "--coordinator", endpoint},
                    CurveArgs(keys, "good-client")),
             &status, "submit");
  ASSERT_EQ(status, 0) << submitted;
  auto worker = StartWorker(endpoint, "w", 1, CurveArgs(keys, "good-worker"));
  ASSERT_TRUE(WaitFor([&] { return QueryInt(db, "SELECT count(*) FROM iterations") >= 1; }, 60'000))
      << coordinator->Log();
  coordinator->Signal(SIGKILL);
  coordinator->Wait(5000);
  ASSERT_LT(DoneJobs(db), 4) << "the sweep finished before the kill; make the jobs longer";
  // Down for longer than the worker's coordinator timeout, so that it gives up its socket and
  // opens a new one (a short outage is bridged by libzmq's reconnect on the same socket).
  ASSERT_TRUE(WaitFor([&] { return Contains(worker->Log(), "reconnecting"); }, 20'000))
      << worker->Log();
  std::string again;
  auto restarted = StartCoordinator(db, port, &again, "second", "3000", curve);
  EXPECT_EQ(again, endpoint);
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 4; }, 120'000)) << restarted->Log();
  EXPECT_TRUE(Contains(restarted->Log(), "worker w (")) << restarted->Log();
  EXPECT_TRUE(Contains(restarted->Log(), "CURVE key 'worker-key'")) << restarted->Log();
  EXPECT_FALSE(Contains(restarted->Log(), "failed the CURVE handshake")) << restarted->Log();
  EXPECT_EQ(QueryInt(db,
                     "SELECT count(*) FROM jobs j JOIN iterations i ON i.job_id = j.job_id AND "
                     "i.attempt = j.current_attempt"),
            4 * kIterations);
  worker->Signal(SIGTERM);
  EXPECT_EQ(worker->Wait(20'000), 0) << worker->Log();
}

// `gpsfarm keys`: a secret only its owner can read, its public key beside it, both 40-character
// Z85; existing keys are not replaced without --force.
TEST_F(Farm, KeysCommandWritesAnOwnerOnlySecretAndItsPublicKey) {
  if (!HasKeysCommand()) {
    GTEST_SKIP() << "this gpsfarm has no `keys` command: app/src/commands.cc must call "
                    "AddKeysCommand(app, exit_code)";
  }
  const fs::path out = dir_ / "new-dir";
  int status = -1;
  const std::string text =
      Client({"keys", "--out", out.string(), "--name", "node7"}, &status, "keys");
  ASSERT_EQ(status, 0) << text;
  EXPECT_EQ(ModeOf(out / "node7.key"), 0600u);
  EXPECT_EQ(ModeOf(out / "node7.pub") & 022, 0u);
  const std::string secret = FirstLine(out / "node7.key");
  const std::string public_key = FirstLine(out / "node7.pub");
  ASSERT_EQ(secret.size(), 40u);
  ASSERT_EQ(public_key.size(), 40u);
  char derived[41] = {};
  ASSERT_EQ(zmq_curve_public(derived, secret.c_str()), 0) << "not a Z85 secret key: " << secret;
  EXPECT_EQ(std::string(derived), public_key);
  EXPECT_TRUE(Contains(text, "public key: " + public_key)) << text;
  const std::string again =
      Client({"keys", "--out", out.string(), "--name", "node7"}, &status, "keys-again");
  EXPECT_EQ(status, 2) << again;
  EXPECT_TRUE(Contains(again, "--force")) << again;
  EXPECT_EQ(FirstLine(out / "node7.key"), secret);
}

// Found by the soak test: cancelling a worker's running job frees its slot in the
// coordinator at once, but the job's thread stops only at the end of its current iteration. The
// worker used to hand back every job granted to that slot meanwhile ("no free slot") and the
// coordinator to grant it again at once: hundreds of attempts of the next job in a second. Now the
// next job starts on the slot the coordinator freed, in its first attempt.
TEST_F(Farm, CancellingARunningJobDoesNotMakeTheWorkerHandBackTheNextOne) {
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main");
  // Two jobs with iterations of about two seconds (a long S-step), one worker slot.
  const fs::path sweep = dir_ / "slow.yaml";
  std::ofstream(sweep) << "name: slow\nseeds: 2\ndefaults:\n  iterations: 2\n"
                          "  policy.iterations: 2000\n  conditions.training: 2\n"
                          "  conditions.held_out: 1\n  samples_per_condition: 4\n"
                          "  plant.horizon_steps: 60\nexperiments:\n  CTRL: {}\n";
  Submit(endpoint, sweep, "submit");
  auto worker = StartWorker(endpoint, "w1", 1);
  // Cancel the first job once its first iteration is stored: the worker is inside the second.
  std::string first;
  ASSERT_TRUE(WaitFor(
      [&] {
        first = QueryText(db,
                          "SELECT j.job_hex FROM jobs j JOIN iterations i ON i.job_id = "
                          "j.job_id WHERE j.state = 'running' LIMIT 1");
        return !first.empty();
      },
      60'000))
      << coordinator->Log();
  int status = -1;
  const std::string out =
      Client({"cancel", "--job", first, "--coordinator", endpoint}, &status, "cancel");
  ASSERT_EQ(status, 0) << out;
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 1; }, 60'000)) << coordinator->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'handed_back'"), 0)
      << coordinator->Log();
  EXPECT_EQ(QueryInt(db, "SELECT current_attempt FROM jobs WHERE state = 'done'"), 1);
  EXPECT_EQ(QueryText(db, "SELECT state FROM jobs WHERE job_hex = '" + first + "'"), "cancelled");
}

// The worker's signals (docs/farm-guide.md, "Stopping a worker"), each sent to a real worker process
// in the middle of a job. Jobs of 8 iterations: a few seconds, so a job is still running when the
// signal arrives after its first stored iteration.
class WorkerSignals : public Farm {
 protected:
  fs::path WriteLongerSweep(int seeds) {
    const fs::path path = dir_ / "longer.yaml";
    std::string text = SweepText(seeds, /*both_experiments=*/false);
    const std::string three = "iterations: 3\n";
    text.replace(text.find(three), three.size(), "iterations: 8\n");
    std::ofstream(path) << text;
    return path;
  }
  // Waits until `worker` runs an attempt with at least one stored iteration; returns its job id.
  std::string WaitMidJob(const fs::path& db, const std::string& worker) {
    return gps::testing::WaitForJobMidRun(db, worker);
  }
  std::string Outcome(const fs::path& db, const std::string& job, const std::string& worker) {
    return QueryText(db, "SELECT group_concat(outcome) FROM attempts WHERE job_id = '" + job +
                             "' AND worker = '" + worker + "'");
  }
};

// SIGTERM (a batch scheduler's cancel, preemption or time limit; docker stop): the worker hands
// every running job back at once and exits; the coordinator requeues them at once (its lease, 60 s
// here, is not waited for) without spending an attempt, and another worker completes them.
TEST_F(WorkerSignals, SigtermHandsTheRunningJobsBackAtOnceWithoutSpendingAnAttempt) {
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main", "60000");
  Submit(endpoint, WriteLongerSweep(2), "submit");
  auto victim = StartWorker(endpoint, "victim", 2);
  const std::string job = WaitMidJob(db, "victim");
  ASSERT_FALSE(job.empty()) << coordinator->Log() << victim->Log();
  victim->Signal(SIGTERM);
  // Exits by itself, well before any lease would expire.
  EXPECT_EQ(victim->Wait(20'000), 0) << victim->Log();
  EXPECT_TRUE(Contains(victim->Log(), "SIGTERM: handing back")) << victim->Log();
  EXPECT_EQ(Outcome(db, job, "victim"), "handed_back") << coordinator->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'running'"), 0);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'queued'"), 2);

  auto rescuer = StartWorker(endpoint, "rescuer", 2);
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(db) == 2; }, 120'000)) << coordinator->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'lost'"), 0);
  // The hand-back refunded its attempt: each job has charged exactly the one that completed it.
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE attempts_used <> 1"), 0);
  EXPECT_EQ(QueryInt(db,
                     "SELECT count(*) FROM jobs j JOIN iterations i ON i.job_id = j.job_id AND "
                     "i.attempt = j.current_attempt"),
            2 * 8);
}

// SIGINT (Ctrl-C at a terminal) drains: the running job finishes, no new one is taken, the worker
// exits 0. SIGUSR1 (Slurm's --signal warning) drains the same way.
TEST_F(WorkerSignals, SigintAndSigusr1DrainTheRunningJobAndTakeNoOther) {
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main", "60000");
  Submit(endpoint, WriteLongerSweep(4), "submit");
  auto interrupted = StartWorker(endpoint, "interrupted", 1);
  auto warned = StartWorker(endpoint, "warned", 1);
  const std::string interrupted_job = WaitMidJob(db, "interrupted");
  const std::string warned_job = WaitMidJob(db, "warned");
  ASSERT_FALSE(interrupted_job.empty() || warned_job.empty()) << coordinator->Log();
  interrupted->Signal(SIGINT);
  warned->Signal(SIGUSR1);
  // Each holds its one slot: from now on neither is granted anything.
  const int attempts_at_signal = QueryInt(db, "SELECT count(*) FROM attempts");
  EXPECT_EQ(interrupted->Wait(60'000), 0) << interrupted->Log();
  EXPECT_EQ(warned->Wait(60'000), 0) << warned->Log();
  EXPECT_TRUE(Contains(interrupted->Log(), "SIGINT: draining")) << interrupted->Log();
  EXPECT_TRUE(Contains(warned->Log(), "SIGUSR1: draining")) << warned->Log();
  // Each finished the job it was running and took no other.
  EXPECT_EQ(Outcome(db, interrupted_job, "interrupted"), "completed") << coordinator->Log();
  EXPECT_EQ(Outcome(db, warned_job, "warned"), "completed") << coordinator->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts"), attempts_at_signal)
      << coordinator->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome <> 'completed'"), 0)
      << coordinator->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'queued'"),
            4 - attempts_at_signal);
}

// A second SIGINT while draining (Ctrl-C pressed twice) hands the running job back at once; so does
// SIGTERM after SIGUSR1 (Slurm's warning, then the time limit).
TEST_F(WorkerSignals, ASecondSigintOrASigtermAfterTheWarningHandsTheDrainingJobBack) {
  const fs::path db = dir_ / "farm.db";
  std::string endpoint;
  auto coordinator = StartCoordinator(db, "*", &endpoint, "main", "60000");
  Submit(endpoint, WriteLongerSweep(2), "submit");
  auto twice = StartWorker(endpoint, "twice", 1);
  auto warned = StartWorker(endpoint, "warned", 1);
  const std::string twice_job = WaitMidJob(db, "twice");
  const std::string warned_job = WaitMidJob(db, "warned");
  ASSERT_FALSE(twice_job.empty() || warned_job.empty()) << coordinator->Log();
  twice->Signal(SIGINT);
  warned->Signal(SIGUSR1);
  ASSERT_TRUE(WaitFor([&] { return Contains(twice->Log(), "SIGINT: draining"); }, 10'000));
  ASSERT_TRUE(WaitFor([&] { return Contains(warned->Log(), "SIGUSR1: draining"); }, 10'000));
  twice->Signal(SIGINT);
  warned->Signal(SIGTERM);
  EXPECT_EQ(twice->Wait(20'000), 0) << twice->Log();
  EXPECT_EQ(warned->Wait(20'000), 0) << warned->Log();
  EXPECT_TRUE(Contains(twice->Log(), "second SIGINT: handing back 1")) << twice->Log();
  EXPECT_TRUE(Contains(warned->Log(), "SIGTERM: handing back 1")) << warned->Log();
  EXPECT_EQ(Outcome(db, twice_job, "twice"), "handed_back") << coordinator->Log();
  EXPECT_EQ(Outcome(db, warned_job, "warned"), "handed_back") << coordinator->Log();
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'queued' AND attempts_used = 0"),
            2);
}

}  // namespace
