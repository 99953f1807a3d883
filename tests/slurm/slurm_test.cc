// The farm under a real Slurm (docs/farm-guide.md, "Under Slurm"): Debian's slurm-wlm and munge as a
// one-node cluster that this test starts with its own configuration in a temporary directory (its
// own munge key and socket, its own ports, state and spool) and stops at the end. In it: the
// shipped batch script (scripts/slurm/gpsfarm-worker.sbatch) as an array of workers on a real sweep
// while one task is cancelled (scancel), one requeued (scontrol requeue) and one reaches its time
// limit, against an undisturbed `gpsfarm run --launcher slurm` of the same sweep; the launcher's
// Ctrl-C and its errors. Where the cluster cannot start (not root, packages missing) every test
// that needs it is skipped with the reason. Every wait is bounded; nothing asserts on durations
// (the figures are printed for docs/farm-guide.md).

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "gps/testing/farm_process.h"
#include "gps/testing/subprocess.h"

namespace {

namespace fs = std::filesystem;
using gps::testing::ChildProcess;
using gps::testing::MissingStore;
using gps::testing::WaitFor;

constexpr int kTimeoutMs = 240'000;

std::vector<std::string> Query(const fs::path& db, const std::string& sql) {
  return gps::testing::QueryStore(db, sql, MissingStore::kNoRows);
}
int QueryInt(const fs::path& db, const std::string& sql) {
  return gps::testing::QueryStoreInt(db, sql, MissingStore::kNoRows);
}
std::string QueryText(const fs::path& db, const std::string& sql) {
  const auto rows = Query(db, sql);
  return rows.empty() ? std::string() : rows.front();
}
bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}
std::string ReadFile(const fs::path& path) { return gps::testing::ReadWholeFile(path.string()); }

std::int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// The executable `name` in the PATH directories, or empty.
std::string Which(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(std::string(path != nullptr ? path : "") + ":/usr/sbin:/sbin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const fs::path candidate = fs::path(dir) / name;
    if (!dir.empty() && access(candidate.c_str(), X_OK) == 0) return candidate.string();
  }
  return "";
}

// A TCP port nothing listens on now (bound to port 0, then released).
int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t size = sizeof address;
  int port = -1;
  if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&address), &size) == 0) {
    port = ntohs(address.sin_port);
  }
  close(fd);
  return port;
}

std::string ShortHostname() {
  char host[256] = {};
  gethostname(host, sizeof host - 1);
  std::string name = host;
  return name.substr(0, name.find('.'));
}

// "2026-12-21T13:52:37.775" (the farm's log time stamps, UTC) as milliseconds since the epoch.
std::int64_t LogTimeMs(const std::string& stamp) {
  std::tm tm{};
  int ms = 0;
  if (std::sscanf(stamp.c_str(), "%d-%d-%dT%d:%d:%d.%d", &tm.tm_year, &tm.tm_mon, &tm.tm_mday,
                  &tm.tm_hour, &tm.tm_min, &tm.tm_sec, &ms) != 7) {
    return -1;
  }
  tm.tm_year -= 1900;
  tm.tm_mon -= 1;
  return static_cast<std::int64_t>(timegm(&tm)) * 1000 + ms;
}

// The time stamp of the first line of `log` that contains `part`; -1 if none.
std::int64_t LogLineMs(const std::string& log, const std::string& part) {
  std::istringstream lines(log);
  for (std::string line; std::getline(lines, line);) {
    if (Contains(line, part)) return LogTimeMs(line.substr(0, 23));
  }
  return -1;
}

// Small real MD-GPS jobs (about 2 s each): 2 experiments x `seeds` seeds x 4 iterations.
// `held_out` conditions change the configuration, so sweeps with different values share no job.
std::string SweepText(const std::string& name, int seeds, int held_out = 2) {
  return gps::testing::TinySweepText({.name = name, .seeds = seeds, .held_out = held_out});
}

// A one-node Slurm cluster of this machine: munged, slurmctld and slurmd as child processes, with
// SLURM_CONF set in this process for every client command (and the gpsfarm processes it starts).
class Cluster {
 public:
  enum class Outcome { kStarted, kUnavailable, kFailed };
  // Starts it. kUnavailable (not root, a package missing) or kFailed (a daemon did not come up),
  // with `*why`.
  Outcome Start(std::string* why) {
    if (geteuid() != 0) {
      *why = "the Slurm test needs root (slurmd runs every job as its user; CI runs as root)";
      return Outcome::kUnavailable;
    }
    for (const char* tool : {"munged", "mungekey", "slurmctld", "slurmd", "sbatch", "squeue",
                             "scancel", "scontrol", "sinfo"}) {
      if (Which(tool).empty()) {
        *why = std::string(tool) +
               " not found: install Debian's slurm-wlm and munge (scripts/install-deps.sh)";
        return Outcome::kUnavailable;
      }
    }
    char dir_template[] = "/tmp/gpsfarm-slurm-test-XXXXXX";
    if (mkdtemp(dir_template) == nullptr) {
      *why = "cannot create a temporary directory";
      return Outcome::kFailed;
    }
    dir_ = dir_template;
    // munged wants its socket's directory searchable by everyone, its key private.
    chmod(dir_.c_str(), 0755);
    for (const char* sub : {"munge", "state", "spool"}) fs::create_directories(dir_ / sub);
    chmod((dir_ / "munge").c_str(), 0755);
    const fs::path key = dir_ / "munge" / "munge.key";
    socket_ = dir_ / "munge" / "munge.socket";
    if (gps::testing::RunProcess({Which("mungekey"), "--create", "--keyfile=" + key.string()})
            .exit_code != 0) {
      *why = "mungekey could not create a key";
      return Outcome::kFailed;
    }
    chmod(key.c_str(), 0600);
    munged_ = std::make_unique<ChildProcess>(
        Which("munged"),
        std::vector<std::string>{"--foreground", "--socket=" + socket_.string(),
                                 "--key-file=" + key.string(),
                                 "--pid-file=" + (dir_ / "munge" / "munged.pid").string(),
                                 "--log-file=" + (dir_ / "munged.log").string(),
                                 "--seed-file=" + (dir_ / "munge" / "munged.seed").string()},
        dir_ / "munged.out");
    if (!WaitFor([&] { return fs::exists(socket_); }, 20'000)) {
      *why = "munged did not start: " + munged_->Log();
      return Outcome::kFailed;
    }
    WriteConfig();
    setenv("SLURM_CONF", (dir_ / "slurm.conf").c_str(), 1);
    slurmctld_ = std::make_unique<ChildProcess>(Which("slurmctld"), std::vector<std::string>{"-D"},
                                                dir_ / "slurmctld.out");
    if (!WaitFor([&] { return Run({"scontrol", "ping"}).exit_code == 0; }, 30'000)) {
      *why = "slurmctld did not start: " + slurmctld_->Log();
      return Outcome::kFailed;
    }
    slurmd_ = std::make_unique<ChildProcess>(Which("slurmd"), std::vector<std::string>{"-D"},
                                             dir_ / "slurmd.out");
    if (!WaitFor(
            [&] {
              const auto r = Run({"sinfo", "--noheader", "--nodes=" + node_, "--format=%T"});
              return r.exit_code == 0 && Contains(r.out, "idle");
            },
            60'000)) {
      *why = "the node did not become idle: " + slurmd_->Log() + slurmctld_->Log();
      return Outcome::kFailed;
    }
    return Outcome::kStarted;
  }

  // Cancels every job, waits for them to end, stops the daemons (by pid) and removes the directory.
  void Stop() {
    if (slurmctld_ != nullptr && slurmctld_->running()) {
      Run({"scancel", "--user=root"});
      WaitFor([&] { return Run({"squeue", "--noheader"}).out.empty(); }, 60'000);
    }
    for (auto* daemon : {&slurmd_, &slurmctld_, &munged_}) {
      if (*daemon == nullptr) continue;
      (*daemon)->Signal(SIGTERM);
      if ((*daemon)->Wait(20'000) < 0) {
        (*daemon)->Signal(SIGKILL);
        (*daemon)->Wait(5'000);
      }
      daemon->reset();
    }
    unsetenv("SLURM_CONF");
    if (!dir_.empty() && !keep_) fs::remove_all(dir_);
  }

  // A Slurm client command (argv[0] on PATH) with this cluster's configuration.
  gps::testing::ProcessResult Run(std::vector<std::string> argv) const {
    argv[0] = Which(argv[0]);
    return gps::testing::RunProcess(argv);
  }

  // The state of one job (or array task "A_T"): RUNNING, PENDING, ...; empty once it is gone.
  std::string State(const std::string& job) const {
    const auto r = Run({"squeue", "--noheader", "--jobs=" + job, "--format=%T"});
    return r.exit_code == 0 ? r.out.substr(0, r.out.find('\n')) : std::string();
  }
  // How long a job has been running (scontrol's RunTime=[D-]HH:MM:SS); -1 if unknown.
  int RunSeconds(const std::string& job) const {
    const std::string shown = Run({"scontrol", "show", "job", job}).out;
    const std::size_t at = shown.find("RunTime=");
    if (at == std::string::npos) return -1;
    int days = 0, h = 0, m = 0, sec = 0;
    const std::string value = shown.substr(at + 8, shown.find(' ', at) - at - 8);
    if (value.find('-') != std::string::npos) {
      if (std::sscanf(value.c_str(), "%d-%d:%d:%d", &days, &h, &m, &sec) != 4) return -1;
    } else if (std::sscanf(value.c_str(), "%d:%d:%d", &h, &m, &sec) != 3) {
      return -1;
    }
    return ((days * 24 + h) * 60 + m) * 60 + sec;
  }
  // Tasks Slurm still lists of an array.
  int TasksLeft(const std::string& array) const {
    const auto r = Run({"squeue", "--noheader", "--array", "--jobs=" + array, "--format=%i"});
    if (r.exit_code != 0) return 0;
    int n = 0;
    for (char c : r.out) n += c == '\n';
    return n;
  }

  const fs::path& dir() const { return dir_; }
  void Keep() { keep_ = true; }

 private:
  void WriteConfig() {
    node_ = ShortHostname();
    const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
    const long memory_mb = pages > 0 && page > 0 ? pages / 1024 * page / 1024 : 1024;
    // slurmd reports the machine's CPUs; config_overrides lets the node offer 8, so that the two
    // arrays of the test (6 one-CPU tasks) run at once on a 2-core machine.
    std::ofstream(dir_ / "plugstack.conf") << "";
    const int ctld_port = FreePort();
    int slurmd_port = FreePort();
    while (slurmd_port == ctld_port) slurmd_port = FreePort();
    std::ofstream conf(dir_ / "slurm.conf");
    conf << "ClusterName=gpsfarmtest\n"
         << "SlurmctldHost=" << node_ << "(127.0.0.1)\n"
         << "SlurmctldPort=" << ctld_port << "\n"
         << "SlurmdPort=" << slurmd_port << "\n"
         << "AuthType=auth/munge\nCredType=cred/munge\n"
         << "AuthInfo=socket=" << socket_.string() << "\n"
         << "SlurmUser=root\nSlurmdUser=root\n"
         << "StateSaveLocation=" << (dir_ / "state").string() << "\n"
         << "SlurmdSpoolDir=" << (dir_ / "spool").string() << "\n"
         << "SlurmctldPidFile=" << (dir_ / "slurmctld.pid").string() << "\n"
         << "SlurmdPidFile=" << (dir_ / "slurmd.pid").string() << "\n"
         << "SlurmctldLogFile=" << (dir_ / "slurmctld.log").string() << "\n"
         << "SlurmdLogFile=" << (dir_ / "slurmd.log").string() << "\n"
         << "PlugStackConfig=" << (dir_ / "plugstack.conf").string() << "\n"
         << "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n"
         << "JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n"
         << "MpiDefault=none\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n"
         << "SlurmdParameters=config_overrides\nReturnToService=2\nKillWait=5\n"
         << "SchedulerType=sched/backfill\nInactiveLimit=0\nMinJobAge=300\n"
         << "NodeName=" << node_ << " NodeAddr=127.0.0.1 CPUs=8 RealMemory=" << memory_mb
         << " State=UNKNOWN\n"
         << "PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n";
  }

  fs::path dir_, socket_;
  std::string node_;
  bool keep_ = false;
  std::unique_ptr<ChildProcess> munged_, slurmctld_, slurmd_;
};

class Slurm : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cluster_ = new Cluster;
    std::string why;
    const Cluster::Outcome started = cluster_->Start(&why);
    if (started == Cluster::Outcome::kUnavailable) skip_reason_ = why;
    if (started == Cluster::Outcome::kFailed) failure_ = "the Slurm cluster did not start: " + why;
    if (started != Cluster::Outcome::kStarted) {
      cluster_->Keep();
      cluster_->Stop();
    }
  }
  static void TearDownTestSuite() {
    cluster_->Stop();
    delete cluster_;
    cluster_ = nullptr;
  }
  void SetUp() override {
    // The prefix makes ctest report the entry as skipped (tests/slurm/CMakeLists.txt).
    if (!skip_reason_.empty()) GTEST_SKIP() << "Slurm cluster unavailable: " << skip_reason_;
    // Root and the packages are there, so a cluster that does not start is a failure.
    if (!failure_.empty()) FAIL() << failure_;
    dir_ = cluster_->dir() / ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (HasFailure()) cluster_->Keep();
  }

  fs::path WriteSweep(const std::string& file, const std::string& name, int seeds,
                      int held_out = 2) {
    const fs::path path = dir_ / file;
    std::ofstream(path) << SweepText(name, seeds, held_out);
    return path;
  }

  std::unique_ptr<ChildProcess> Gpsfarm(const std::vector<std::string>& args,
                                        const std::string& tag) {
    return std::make_unique<ChildProcess>(GPSFARM_BINARY, args, dir_ / (tag + ".log"), dir_);
  }

  // The job array id a `gpsfarm run --launcher slurm` printed ("Slurm job array 12: ...").
  static std::string ArrayIdIn(const std::string& log) {
    const std::string marker = "Slurm job array ";
    const std::size_t at = log.find(marker);
    if (at == std::string::npos) return "";
    const std::size_t start = at + marker.size();
    return log.substr(start, log.find(':', start) - start);
  }

  static Cluster* cluster_;
  static std::string skip_reason_, failure_;
  fs::path dir_;
};

Cluster* Slurm::cluster_ = nullptr;
std::string Slurm::skip_reason_;
std::string Slurm::failure_;

// The guide shows the shipped batch script verbatim (no cluster needed).
TEST(SlurmGuide, ShowsTheShippedBatchScriptVerbatim) {
  const std::string script = ReadFile(WORKER_SCRIPT);
  const std::string guide = ReadFile(FARM_GUIDE);
  ASSERT_FALSE(script.empty());
  EXPECT_TRUE(Contains(guide, "```sh\n" + script + "```\n"))
      << "docs/farm-guide.md (\"Under Slurm\") must show scripts/slurm/gpsfarm-worker.sbatch "
         "exactly as it is";
}

// The undisturbed reference and the disturbed array, on one cluster:
// 1. an array of four workers of the shipped script is submitted by hand (as the guide says),
//    the workers wait for work;
// 2. meanwhile `gpsfarm run --launcher slurm --workers 2` runs the sweep undisturbed end to end
//    (its own coordinator and job array): progress line, summary, report, array cancelled;
// 3. the same sweep goes to the first array's coordinator: task 0 is cancelled mid-job (scancel),
//    task 1 requeued mid-job (scontrol requeue, then released at once), task 2 reaches its time
//    limit (set when the sweep starts: whole minutes of run time, so one to two minutes of the
//    task's life; Slurm's shortest); a second sweep keeps the workers busy until it has struck.
// At the end every job is done exactly once, no attempt was lost to a lease, and the rows equal the
// undisturbed run's.
TEST_F(Slurm, AnArrayOfWorkersLosesNothingToScancelRequeueAndTheTimeLimit) {
  const int seeds = 6;
  const fs::path sweep = WriteSweep("sweep.yaml", "slurmtest", seeds);
  const int jobs = 2 * seeds;

  // 1. The disturbed farm's coordinator and its array of idle workers.
  const fs::path db = dir_ / "farm.db";
  const fs::path endpoint_file = dir_ / "endpoint";
  auto coordinator = Gpsfarm({"coordinator", "--db", db.string(), "--bind", "tcp://127.0.0.1:*",
                              "--endpoint-file", endpoint_file.string()},
                             "coordinator");
  ASSERT_TRUE(WaitFor([&] { return fs::exists(endpoint_file); }, 20'000)) << coordinator->Log();
  std::string endpoint;
  std::ifstream(endpoint_file) >> endpoint;
  const fs::path logs = dir_ / "array";
  fs::create_directories(logs);
  setenv("GPSFARM_COORDINATOR", endpoint.c_str(), 1);
  setenv("GPSFARM", GPSFARM_BINARY, 1);
  const auto submitted =
      cluster_->Run({"sbatch", "--parsable", "--array=0-3", "--cpus-per-task=1",
                     "--output=" + (logs / "worker-%A_%a.log").string(), WORKER_SCRIPT});
  unsetenv("GPSFARM_COORDINATOR");
  unsetenv("GPSFARM");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string array = submitted.out.substr(0, submitted.out.find_first_of(";\n"));
  const auto task = [&](int t) { return array + "_" + std::to_string(t); };
  const auto task_log = [&](int t) {
    return ReadFile(logs / ("worker-" + array + "_" + std::to_string(t) + ".log"));
  };
  ASSERT_TRUE(WaitFor(
      [&] {
        return QueryInt(db, "SELECT count(*) FROM workers WHERE name LIKE 'slurm-" + array +
                                "\\_%' ESCAPE '\\'") == 4;
      },
      60'000))
      << coordinator->Log();

  // 2. The undisturbed reference: the launcher end to end.
  std::string run_log;
  {
    auto run = Gpsfarm({"run", sweep.string(), "--launcher", "slurm", "--workers", "2", "--bind",
                        "tcp://127.0.0.1:*", "--db", "reference.db", "--out", "reference-report"},
                       "reference");
    ASSERT_EQ(run->Wait(kTimeoutMs), 0) << run->Log();
    run_log = run->Log();
  }
  const fs::path reference_db = dir_ / "reference.db";
  const std::vector<std::string> reference = gps::testing::FinalStoreRows(reference_db);
  const std::string reference_array = ArrayIdIn(run_log);
  ASSERT_FALSE(reference_array.empty()) << run_log;
  EXPECT_TRUE(Contains(run_log, "2 tasks of 1 CPU")) << run_log;
  EXPECT_TRUE(Contains(
      run_log, "jobs " + std::to_string(jobs) + "/" + std::to_string(jobs) + " done (0 running)"))
      << run_log;
  EXPECT_TRUE(Contains(run_log, "CTRL                     -              6/6     4 ")) << run_log;
  EXPECT_TRUE(Contains(run_log, "report written to reference-report/index.html")) << run_log;
  EXPECT_TRUE(fs::exists(dir_ / "reference-report" / "index.html"));
  EXPECT_TRUE(Contains(run_log, "cancelled the Slurm job array " + reference_array)) << run_log;
  EXPECT_EQ(cluster_->TasksLeft(reference_array), 0);
  EXPECT_EQ(QueryInt(reference_db, "SELECT count(*) FROM attempts WHERE outcome <> 'completed'"),
            0);
  EXPECT_EQ(Query(reference_db, "SELECT DISTINCT worker FROM attempts ORDER BY 1"),
            (std::vector<std::string>{"slurm-" + reference_array + "_0",
                                      "slurm-" + reference_array + "_1"}));
  ASSERT_EQ(QueryInt(reference_db, "SELECT count(*) FROM jobs WHERE state = 'done'"), jobs);

  // 3. The disturbed run; the padding sweep's jobs go out after all of the sweep's.
  ASSERT_EQ(gps::testing::RunProcess(
                {GPSFARM_BINARY, "submit", sweep.string(), "--coordinator", endpoint})
                .exit_code,
            0);
  const fs::path padding = WriteSweep("padding.yaml", "padding", 150, /*held_out=*/1);
  ASSERT_EQ(gps::testing::RunProcess(
                {GPSFARM_BINARY, "submit", padding.string(), "--coordinator", endpoint})
                .exit_code,
            0);
  // Task 2's time limit: the next whole minute of its run time at least 10 s away, so that it
  // strikes while the task works on the sweeps.
  const int run_s = cluster_->RunSeconds(task(2));
  ASSERT_GE(run_s, 0);
  const int limit_min = (run_s + 10) / 60 + 1;
  ASSERT_EQ(cluster_
                ->Run({"scontrol", "update", "JobId=" + task(2),
                       "TimeLimit=" + std::to_string(limit_min)})
                .exit_code,
            0);
  // The job `worker` runs with at least one stored iteration (mid-job); empty if none in time.
  const auto mid_job = [&](const std::string& worker) {
    return gps::testing::WaitForJobMidRun(db, worker);
  };
  const auto outcome = [&](const std::string& job, const std::string& worker) {
    return QueryText(db, "SELECT group_concat(outcome) FROM attempts WHERE job_id = '" + job +
                             "' AND worker = '" + worker + "'");
  };
  const auto ended_ms = [&](const std::string& job, const std::string& worker) -> std::int64_t {
    const std::string text = QueryText(db, "SELECT max(ended_ms) FROM attempts WHERE job_id = '" +
                                               job + "' AND worker = '" + worker + "'");
    return text.empty() || text == "NULL" ? -1 : std::stoll(text);
  };
  const std::string worker0 = "slurm-" + array + "_0", worker1 = "slurm-" + array + "_1",
                    worker2 = "slurm-" + array + "_2";

  // scancel of task 0 mid-job: SIGTERM (then SIGKILL after KillWait = 5 s).
  const std::string cancelled_job = mid_job(worker0);
  ASSERT_FALSE(cancelled_job.empty()) << coordinator->Log();
  const std::int64_t scancel_ms = NowMs();
  ASSERT_EQ(cluster_->Run({"scancel", task(0)}).exit_code, 0);
  ASSERT_TRUE(WaitFor([&] { return outcome(cancelled_job, worker0) != "running"; }, 30'000))
      << coordinator->Log();
  EXPECT_EQ(outcome(cancelled_job, worker0), "handed_back") << task_log(0);
  const std::int64_t scancel_requeue_ms = ended_ms(cancelled_job, worker0) - scancel_ms;

  // scontrol requeue of task 1 mid-job: the same signals; Slurm holds a requeued job for about
  // two minutes (its BeginTime), released here at once so that the task rejoins as a new worker.
  const std::string requeued_job = mid_job(worker1);
  ASSERT_FALSE(requeued_job.empty()) << coordinator->Log();
  const std::int64_t requeue_ms = NowMs();
  ASSERT_EQ(cluster_->Run({"scontrol", "requeue", task(1)}).exit_code, 0);
  ASSERT_TRUE(WaitFor([&] { return outcome(requeued_job, worker1) != "running"; }, 30'000))
      << coordinator->Log();
  EXPECT_EQ(outcome(requeued_job, worker1), "handed_back") << task_log(1);
  const std::int64_t requeue_requeue_ms = ended_ms(requeued_job, worker1) - requeue_ms;
  ASSERT_TRUE(WaitFor([&] { return cluster_->State(task(1)) == "PENDING"; }, 30'000));
  ASSERT_EQ(cluster_->Run({"scontrol", "update", "JobId=" + task(1), "StartTime=now"}).exit_code,
            0);
  const std::string rejoined = worker1 + "-r1";
  EXPECT_TRUE(WaitFor(
      [&] { return QueryInt(db, "SELECT count(*) FROM workers WHERE name = '" + rejoined + "'"); },
      60'000))
      << task_log(1);

  // Task 2's time limit: Slurm checks limits about every 30 s, so the SIGTERM comes up to 30 s
  // after the limit; the padding sweep keeps the task busy until then.
  ASSERT_TRUE(WaitFor([&] { return Contains(task_log(2), "DUE TO TIME LIMIT"); }, kTimeoutMs))
      << task_log(2);
  ASSERT_TRUE(WaitFor([&] { return Contains(task_log(2), "SIGTERM: handing back"); }, 20'000))
      << task_log(2);
  const std::string limit_log = task_log(2);
  EXPECT_TRUE(Contains(limit_log, "SIGTERM: handing back 1 running jobs")) << limit_log;
  const std::int64_t limit_signal_ms = LogLineMs(limit_log, "SIGTERM: handing back");
  std::string limited_job;
  EXPECT_TRUE(WaitFor(
      [&] {
        limited_job = QueryText(db, "SELECT job_id FROM attempts WHERE worker = '" + worker2 +
                                        "' AND outcome = 'handed_back'");
        return !limited_job.empty();
      },
      20'000))
      << limit_log;
  ASSERT_TRUE(WaitFor([&] { return cluster_->State(task(2)).empty(); }, 30'000));
  const std::int64_t limit_requeue_ms = ended_ms(limited_job, worker2) - limit_signal_ms;

  // The sweep completes on the remaining workers (task 3 and task 1's second run).
  ASSERT_TRUE(WaitFor(
      [&] {
        return QueryInt(db,
                        "SELECT count(*) FROM jobs j JOIN experiments e ON e.experiment_id = "
                        "j.experiment_id JOIN sweeps s ON s.sweep_id = e.sweep_id WHERE s.name "
                        "= 'slurmtest' AND j.state = 'done'") == jobs;
      },
      kTimeoutMs))
      << coordinator->Log();
  // Slurm's drain warning (what --signal=B:USR1@SECONDS sends before a time limit), here by hand to
  // task 3: it finishes the job it runs, takes no other, and ends with status 0.
  const std::string worker3 = "slurm-" + array + "_3";
  const int attempts3 =
      QueryInt(db, "SELECT count(*) FROM attempts WHERE worker = '" + worker3 + "'");
  ASSERT_EQ(cluster_->Run({"scancel", "--signal=USR1", "--batch", task(3)}).exit_code, 0);
  ASSERT_TRUE(WaitFor([&] { return cluster_->State(task(3)).empty(); }, 60'000)) << task_log(3);
  EXPECT_TRUE(Contains(task_log(3), "SIGUSR1: draining")) << task_log(3);
  EXPECT_EQ(outcome(QueryText(db, "SELECT job_id FROM attempts WHERE worker = '" + worker3 +
                                      "' ORDER BY started_ms DESC LIMIT 1"),
                    worker3),
            "completed")
      << task_log(3);
  EXPECT_LE(QueryInt(db, "SELECT count(*) FROM attempts WHERE worker = '" + worker3 + "'"),
            attempts3 + 1);
  const std::string shown = cluster_->Run({"scontrol", "show", "job", task(3)}).out;
  EXPECT_TRUE(Contains(shown, "JobState=COMPLETED") && Contains(shown, "ExitCode=0:0")) << shown;
  ASSERT_EQ(gps::testing::RunProcess(
                {GPSFARM_BINARY, "cancel", "--sweep", "padding", "--coordinator", endpoint})
                .exit_code,
            0);
  ASSERT_EQ(cluster_->Run({"scancel", array}).exit_code, 0);
  ASSERT_TRUE(WaitFor([&] { return cluster_->TasksLeft(array) == 0; }, 60'000));
  coordinator->Signal(SIGTERM);
  EXPECT_EQ(coordinator->Wait(30'000), 0) << coordinator->Log();

  // Every job of both sweeps done at most once, exactly one completed attempt per done job; no
  // attempt lost to a lease; each done job charged exactly one attempt (hand-backs are refunded).
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome IN ('lost', 'running')"), 0)
      << coordinator->Log();
  EXPECT_EQ(QueryInt(db,
                     "SELECT count(*) FROM jobs j WHERE j.state = 'done' AND (SELECT count(*) "
                     "FROM attempts a WHERE a.job_id = j.job_id AND a.outcome = 'completed') <> 1"),
            0);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'done' AND attempts_used <> 1"),
            0);
  // Each handed-back job was re-run by another worker and completed there (a padding job only if
  // it was done before the padding sweep was cancelled).
  for (const auto& [job, worker] :
       {std::pair{cancelled_job, worker0}, std::pair{requeued_job, worker1},
        std::pair{limited_job, worker2}}) {
    const bool done =
        QueryText(db, "SELECT state FROM jobs WHERE job_id = '" + job + "'") == "done";
    EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE job_id = '" + job +
                               "' AND outcome = 'completed' AND worker <> '" + worker + "'"),
              done ? 1 : 0)
        << "job " << job << " handed back by " << worker;
  }
  // The sweep's rows equal the undisturbed run's (the padding sweep's jobs are not in it).
  std::set<std::string> sweep_jobs;
  for (const std::string& hex : Query(reference_db, "SELECT job_hex FROM jobs")) {
    sweep_jobs.insert(hex);
  }
  std::vector<std::string> rows;
  for (const std::string& row : gps::testing::FinalStoreRows(db)) {
    if (sweep_jobs.count(row.substr(0, row.find('|'))) > 0) rows.push_back(row);
  }
  EXPECT_EQ(rows.size(), reference.size());
  EXPECT_TRUE(rows == reference) << "the disturbed run's rows differ from the undisturbed run's";

  const int rerun = QueryInt(db,
                             "SELECT count(DISTINCT job_id) FROM attempts WHERE outcome = "
                             "'handed_back'");
  std::printf(
      "[ figures  ] scancel -> job requeued: %lld ms; scontrol requeue -> job requeued: %lld ms; "
      "time limit %d min: SIGTERM %.1f s after task start, job requeued %lld ms after it; jobs "
      "handed back and re-run: %d; attempts lost to a lease: %d; requeued task rejoined as %s\n",
      static_cast<long long>(scancel_requeue_ms), static_cast<long long>(requeue_requeue_ms),
      limit_min, (limit_signal_ms - LogLineMs(limit_log, "worker " + worker2 + " with")) / 1000.0,
      static_cast<long long>(limit_requeue_ms), rerun,
      QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'lost'"), rejoined.c_str());
}

// Ctrl-C of `gpsfarm run --launcher slurm`: the array is cancelled, its workers hand their jobs
// back before the coordinator stops, and the run exits 130 saying how to continue.
TEST_F(Slurm, InterruptedLauncherCancelsTheArrayAndHandsTheJobsBack) {
  const fs::path sweep = WriteSweep("sweep.yaml", "interrupted", 4);
  auto run = Gpsfarm({"run", sweep.string(), "--launcher", "slurm", "--workers", "2", "--bind",
                      "tcp://127.0.0.1:*", "--db", "store.db"},
                     "run");
  const fs::path db = dir_ / "store.db";
  ASSERT_TRUE(WaitFor(
      [&] {
        return QueryInt(db,
                        "SELECT count(*) FROM attempts a JOIN iterations i ON i.job_id = "
                        "a.job_id AND i.attempt = a.attempt WHERE a.outcome = 'running'") >= 1;
      },
      kTimeoutMs))
      << run->Log();
  run->Signal(SIGINT);
  EXPECT_EQ(run->Wait(kTimeoutMs), 130) << run->Log();
  const std::string log = run->Log();
  const std::string array = ArrayIdIn(log);
  ASSERT_FALSE(array.empty()) << log;
  EXPECT_TRUE(Contains(log, "stopping the Slurm job array " + array)) << log;
  EXPECT_TRUE(Contains(log, "cancelled the Slurm job array " + array)) << log;
  EXPECT_TRUE(Contains(log, "run again:\n  gpsfarm run " + sweep.string() +
                                " --workers 2 --db store.db --launcher slurm --bind "
                                "'tcp://127.0.0.1:*'"))
      << log;
  EXPECT_EQ(cluster_->TasksLeft(array), 0);
  EXPECT_GE(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'handed_back'"), 1) << log;
  EXPECT_EQ(QueryInt(db,
                     "SELECT count(*) FROM attempts WHERE outcome NOT IN ('completed', "
                     "'handed_back')"),
            0)
      << log;
}

// sbatch refusing the array (an unknown partition) or missing (not on PATH): a clear message, exit
// 2, and the submitted sweep kept in the store for the next try.
TEST_F(Slurm, SbatchRefusingOrMissingIsAUsageErrorThatLosesNothing) {
  const fs::path sweep = WriteSweep("sweep.yaml", "refused", 1);
  auto refused = Gpsfarm({"run", sweep.string(), "--launcher", "slurm", "--workers", "1", "--bind",
                          "tcp://127.0.0.1:*", "--db", "store.db", "--partition", "nosuch"},
                         "refused");
  EXPECT_EQ(refused->Wait(kTimeoutMs), 2) << refused->Log();
  EXPECT_TRUE(Contains(refused->Log(), "sbatch refused the job array")) << refused->Log();
  EXPECT_TRUE(Contains(refused->Log(), "invalid partition")) << refused->Log();
  EXPECT_TRUE(Contains(refused->Log(), "nothing was lost")) << refused->Log();
  EXPECT_EQ(QueryInt(dir_ / "store.db", "SELECT count(*) FROM jobs WHERE state = 'queued'"), 2);

  const char* path = std::getenv("PATH");
  const std::string saved = path != nullptr ? path : "";
  setenv("PATH", dir_.c_str(), 1);  // no sbatch there
  auto missing = Gpsfarm({"run", sweep.string(), "--launcher", "slurm", "--workers", "1", "--bind",
                          "tcp://127.0.0.1:*", "--db", "store.db"},
                         "missing");
  const int status = missing->Wait(kTimeoutMs);
  setenv("PATH", saved.c_str(), 1);
  EXPECT_EQ(status, 2) << missing->Log();
  EXPECT_TRUE(Contains(missing->Log(), "sbatch not found on PATH")) << missing->Log();
  EXPECT_EQ(QueryInt(dir_ / "store.db", "SELECT count(*) FROM jobs WHERE state = 'queued'"), 2);
}

// With --keys the coordinator, the workers and the run itself speak CURVE (the guide's layout of
// ~/.gpsfarm); without keys the default bind (this host's name, not loopback) is refused before
// anything starts, as is a Slurm run without --workers.
TEST_F(Slurm, LauncherWithCurveKeysAndItsUsageErrors) {
  const fs::path sweep = WriteSweep("sweep.yaml", "curve", 1, /*held_out=*/1);
  const fs::path keys = dir_ / "keys";
  for (const char* name : {"coordinator", "slurm-workers"}) {
    const auto made =
        gps::testing::RunProcess({GPSFARM_BINARY, "keys", "--out", keys.string(), "--name", name});
    ASSERT_EQ(made.exit_code, 0) << made.err;
  }
  fs::create_directories(keys / "allowed");
  fs::copy_file(keys / "slurm-workers.pub", keys / "allowed" / "slurm-workers.pub");
  auto run = Gpsfarm({"run", sweep.string(), "--launcher", "slurm", "--workers", "1", "--bind",
                      "tcp://127.0.0.1:*", "--db", "curve.db", "--keys", keys.string()},
                     "curve");
  ASSERT_EQ(run->Wait(kTimeoutMs), 0) << run->Log();
  const fs::path db = dir_ / "curve.db";
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'done'"), 2);
  const std::string array = ArrayIdIn(run->Log());
  const std::string worker_log = ReadFile(dir_ / "curve-slurm" / ("worker-" + array + "_0.log"));
  EXPECT_TRUE(Contains(worker_log, "(CURVE, public key ")) << worker_log;

  auto open = Gpsfarm(
      {"run", sweep.string(), "--launcher", "slurm", "--workers", "1", "--db", "open.db"}, "open");
  EXPECT_EQ(open->Wait(kTimeoutMs), 2) << open->Log();
  EXPECT_TRUE(Contains(open->Log(), "which is not loopback: give --keys DIR")) << open->Log();
  auto count = Gpsfarm({"run", sweep.string(), "--launcher", "slurm", "--db", "open.db"}, "count");
  EXPECT_EQ(count->Wait(kTimeoutMs), 2) << count->Log();
  EXPECT_TRUE(Contains(count->Log(), "--launcher slurm needs --workers N")) << count->Log();
  EXPECT_FALSE(fs::exists(dir_ / "open.db"));
}

}  // namespace
