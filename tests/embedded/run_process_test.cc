// `gpsfarm run` as a user runs it: the real binary as a child process, on tiny real
// MD-GPS sweeps, the store inspected read-only with the sqlite3 C API. Every wait is bounded;
// nothing asserts on wall-clock durations.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "gps/testing/farm_process.h"

namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;

// A child process of gpsfarm started in `cwd`, with stdout and stderr in one file.
class Process : public gps::testing::ChildProcess {
 public:
  Process(const std::vector<std::string>& args, const fs::path& cwd, const fs::path& log)
      : ChildProcess(GPSFARM_BINARY, args, log, cwd) {}
};

using gps::testing::WaitFor;

// No rows while the store does not exist or its coordinator has not created the tables yet.
std::vector<std::string> Query(const fs::path& db, const std::string& sql) {
  return gps::testing::QueryStore(db, sql, gps::testing::MissingStore::kNoRows);
}

int QueryInt(const fs::path& db, const std::string& sql) {
  return gps::testing::QueryStoreInt(db, sql, gps::testing::MissingStore::kNoRows);
}

std::vector<std::string> FinalRows(const fs::path& db) {
  return gps::testing::FinalStoreRows(db, gps::testing::MissingStore::kNoRows);
}

// Tiny real MD-GPS jobs: 2 experiments x 2 seeds x `iterations` iterations, well under a second each.
std::string SweepText(int iterations) {
  return gps::testing::TinySweepText({.iterations = iterations});
}

constexpr int kJobs = 4;
constexpr int kTimeoutMs = 180'000;

class Run : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("embedded_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  // A fresh directory `name` under the test directory holding the sweep file tiny.yaml.
  fs::path Workspace(const std::string& name, int iterations) {
    const fs::path path = dir_ / name;
    fs::create_directories(path);
    std::ofstream(path / "tiny.yaml") << SweepText(iterations);
    return path;
  }

  // Runs `gpsfarm ARGS` in `cwd` to completion; returns its exit status, output in `*log`.
  int Gpsfarm(const std::vector<std::string>& args, const fs::path& cwd, const std::string& tag,
              std::string* log) {
    Process p(args, cwd, dir_ / (tag + ".log"));
    const int status = p.Wait(kTimeoutMs);
    *log = p.Log();
    return status;
  }

  static int DoneJobs(const fs::path& db) {
    return QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'done'");
  }

  fs::path dir_;
};

// `gpsfarm run SWEEP --workers 2` completes a tiny sweep, writes the store and the
// report under the default names in the current directory, prints the summary, exits 0.
TEST_F(Run, CompletesATinySweepAndWritesTheStoreAndTheReport) {
  const fs::path work = Workspace("work", 2);
  std::string log;
  ASSERT_EQ(Gpsfarm({"run", "tiny.yaml", "--workers", "2"}, work, "run", &log), 0) << log;

  const fs::path db = work / "tiny.db";
  ASSERT_TRUE(fs::exists(db)) << log;
  EXPECT_EQ(DoneJobs(db), kJobs);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts"), kJobs);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'completed'"), kJobs);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM iterations"), kJobs * 2);
  // Two local workers took part, under the durable names gpsfarm run gives them.
  EXPECT_EQ(Query(db, "SELECT DISTINCT worker FROM attempts ORDER BY 1"),
            (std::vector<std::string>{"run-1", "run-2"}));

  const fs::path report = work / "tiny-report";
  EXPECT_TRUE(fs::exists(report / "index.html")) << log;
  std::ifstream csv(report / "iterations.csv");
  std::vector<std::string> lines;
  for (std::string line; std::getline(csv, line);) lines.push_back(line);
  ASSERT_EQ(lines.size(), 1u + 2 * 2) << "header + (2 experiments x 2 iterations)";
  EXPECT_EQ(lines[0].rfind("experiment,paper,iteration,seeds,samples,cost_median", 0), 0u)
      << lines[0];
  EXPECT_EQ(lines[1].rfind("CTRL,,1,2,12,", 0), 0u) << lines[1];
  EXPECT_EQ(lines[4].rfind("RANDOM,,2,2,12,", 0), 0u) << lines[4];

  // The summary: one row per experiment with both jobs done at the final iteration; the progress
  // line (not a TTY: plain lines) reached the end.
  EXPECT_NE(log.find("CTRL                     -              2/2     2 "), std::string::npos)
      << log;
  EXPECT_NE(log.find("RANDOM                   -              2/2     2 "), std::string::npos)
      << log;
  EXPECT_NE(log.find("jobs 4/4 done (0 running) | iterations 8/8"), std::string::npos) << log;
  EXPECT_NE(log.find("report written to tiny-report/index.html"), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(work / "tiny-run.log"));

  // Running it again: nothing new, nothing rerun, the same rows, exit 0.
  const std::vector<std::string> before = FinalRows(db);
  ASSERT_EQ(Gpsfarm({"run", "tiny.yaml", "--workers", "2"}, work, "again", &log), 0) << log;
  EXPECT_NE(log.find("4 jobs (0 new, 4 already done, 0 to run); 0 local workers"),
            std::string::npos)
      << log;
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts"), kJobs);
  EXPECT_EQ(FinalRows(db), before);
}

// SIGINT mid-run stops the workers (jobs handed back) and the coordinator, leaves
// the store consistent and exits non-zero saying how to continue; the same command then completes
// the sweep without rerunning done jobs, with the same final rows as an undisturbed run.
TEST_F(Run, InterruptedRunContinuesAndEndsWithTheSameRowsAsAnUndisturbedRun) {
  // Four iterations per job so that the signal surely lands before the last job ends.
  constexpr int kIterations = 4;
  const fs::path reference_dir = Workspace("reference", kIterations);
  std::string log;
  ASSERT_EQ(Gpsfarm({"run", "tiny.yaml", "--workers", "2"}, reference_dir, "reference", &log), 0)
      << log;
  const std::vector<std::string> reference = FinalRows(reference_dir / "tiny.db");
  ASSERT_FALSE(reference.empty());

  const fs::path work = Workspace("work", kIterations);
  const fs::path db = work / "store.db";
  const std::vector<std::string> args = {"run",  "tiny.yaml", "--workers", "2",
                                         "--db", "store.db",  "--out",     "out"};
  {
    Process run(args, work, dir_ / "interrupted.log");
    ASSERT_TRUE(
        WaitFor([&] { return QueryInt(db, "SELECT count(*) FROM iterations") >= 1; }, kTimeoutMs))
        << run.Log();
    run.Signal(SIGINT);
    EXPECT_EQ(run.Wait(kTimeoutMs), 130) << run.Log();
    log = run.Log();
  }
  EXPECT_NE(log.find("run again:\n  gpsfarm run tiny.yaml --workers 2 --db store.db --out out"),
            std::string::npos)
      << log;
  const int done_at_interrupt = DoneJobs(db);
  ASSERT_LT(done_at_interrupt, kJobs) << "the sweep ended before the signal; make the jobs longer";
  // Consistent: every attempt ended as completed or handed back (none left running or lost: the
  // workers gave theirs back before the coordinator stopped), and no job failed.
  EXPECT_EQ(QueryInt(db,
                     "SELECT count(*) FROM attempts WHERE outcome NOT IN ('completed', "
                     "'handed_back')"),
            0);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state NOT IN ('done', 'queued')"), 0);
  EXPECT_FALSE(fs::exists(work / "out")) << "no report for an interrupted run";
  const std::vector<std::string> done_jobs =
      Query(db,
            "SELECT j.job_hex, count(a.attempt) FROM jobs j JOIN attempts a ON a.job_id = j.job_id "
            "WHERE j.state = 'done' GROUP BY j.job_hex ORDER BY 1");
  EXPECT_EQ(static_cast<int>(done_jobs.size()), done_at_interrupt);

  ASSERT_EQ(Gpsfarm(args, work, "continued", &log), 0) << log;
  EXPECT_NE(log.find("4 jobs (0 new, " + std::to_string(done_at_interrupt) + " already done"),
            std::string::npos)
      << log;
  EXPECT_EQ(DoneJobs(db), kJobs);
  EXPECT_EQ(FinalRows(db), reference);
  // Jobs done before the interruption kept their attempts: none was rerun.
  const std::vector<std::string> after =
      Query(db,
            "SELECT j.job_hex, count(a.attempt) FROM jobs j JOIN attempts a ON a.job_id = j.job_id "
            "GROUP BY j.job_hex ORDER BY 1");
  for (const std::string& row : done_jobs) {
    EXPECT_NE(std::find(after.begin(), after.end(), row), after.end()) << row;
  }
  EXPECT_TRUE(fs::exists(work / "out" / "index.html"));
}

// The same sweep run by `gpsfarm run` and by a coordinator plus two
// `gpsfarm worker` processes gives identical numbers (same seeds → same numbers).
TEST_F(Run, RunAndACoordinatorWithTwoWorkersGiveIdenticalRows) {
  const fs::path work = Workspace("work", 2);
  std::string log;
  ASSERT_EQ(Gpsfarm({"run", "tiny.yaml", "--workers", "2", "--db", "run.db"}, work, "run", &log), 0)
      << log;
  const std::vector<std::string> by_run = FinalRows(work / "run.db");
  ASSERT_FALSE(by_run.empty());

  const fs::path farm_db = work / "farm.db";
  const fs::path endpoint_file = work / "endpoint";
  Process coordinator({"coordinator", "--db", farm_db.string(), "--bind", "tcp://127.0.0.1:*",
                       "--endpoint-file", endpoint_file.string()},
                      work, dir_ / "coordinator.log");
  ASSERT_TRUE(WaitFor([&] { return fs::exists(endpoint_file); }, 30'000)) << coordinator.Log();
  std::string endpoint;
  std::ifstream(endpoint_file) >> endpoint;
  ASSERT_EQ(Gpsfarm({"submit", "tiny.yaml", "--coordinator", endpoint}, work, "submit", &log), 0)
      << log;
  Process w1({"worker", "--connect", endpoint, "--slots", "1", "--name", "w1"}, work,
             dir_ / "w1.log");
  Process w2({"worker", "--connect", endpoint, "--slots", "1", "--name", "w2"}, work,
             dir_ / "w2.log");
  ASSERT_TRUE(WaitFor([&] { return DoneJobs(farm_db) == kJobs; }, kTimeoutMs)) << coordinator.Log();
  for (Process* p : {&w1, &w2, &coordinator}) {
    p->Signal(SIGTERM);
    EXPECT_EQ(p->Wait(30'000), 0);
  }
  EXPECT_EQ(FinalRows(farm_db), by_run);
}

// A job that fails is listed in the summary with its reason, the others complete and are reported,
// and the exit status says that not every job completed. The failure used is a configuration the
// sweep loader accepts but MD-GPS refuses (a deterministic failure: one attempt, no retry).
TEST_F(Run, FailedJobsAreListedWithTheirReasonAndTheExitStatusIsNotZero) {
  const fs::path work = dir_ / "work";
  fs::create_directories(work);
  std::string text = SweepText(2);
  text +=
      "  BROKEN:\n"
      "    set:\n"
      "      policy.network.activation: tanh\n";
  std::ofstream(work / "tiny.yaml") << text;
  std::string log;
  ASSERT_EQ(Gpsfarm({"run", "tiny.yaml", "--workers", "2"}, work, "run", &log), 1) << log;

  const fs::path db = work / "tiny.db";
  EXPECT_EQ(DoneJobs(db), kJobs);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM jobs WHERE state = 'failed'"), 2);
  EXPECT_EQ(QueryInt(db, "SELECT count(*) FROM attempts WHERE outcome = 'failed'"), 2);
  EXPECT_NE(log.find("BROKEN                   -              0/2     - "), std::string::npos)
      << log;
  EXPECT_NE(log.find("FAILED    BROKEN seed 0 (job "), std::string::npos) << log;
  EXPECT_NE(log.find("FAILED    BROKEN seed 1 (job "), std::string::npos) << log;
  EXPECT_NE(log.find("invalid configuration: policy.network.activation"), std::string::npos) << log;
  EXPECT_NE(log.find("2 of 6 jobs did not complete"), std::string::npos) << log;
  // The completed experiments are still summarised and reported.
  EXPECT_NE(log.find("CTRL                     -              2/2     2 "), std::string::npos)
      << log;
  EXPECT_TRUE(fs::exists(work / "tiny-report" / "index.html")) << log;
}

// Bad input is refused before anything starts, and one store takes one `gpsfarm run` at a time.
TEST_F(Run, RefusesBadInputAndASecondRunOnTheSameStore) {
  const fs::path work = Workspace("work", 2);
  std::string log;
  EXPECT_EQ(Gpsfarm({"run", "missing.yaml"}, work, "missing", &log), 2) << log;
  EXPECT_EQ(Gpsfarm({"run", "tiny.yaml", "--workers", "two"}, work, "workers", &log), 2) << log;
  EXPECT_NE(log.find("--workers: expected a count >= 1, got 'two'"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(work / "tiny.db"));

  Process first({"run", "tiny.yaml", "--workers", "1"}, work, dir_ / "first.log");
  ASSERT_TRUE(WaitFor([&] { return fs::exists(work / "tiny.db"); }, 30'000)) << first.Log();
  EXPECT_EQ(Gpsfarm({"run", "tiny.yaml", "--workers", "1"}, work, "second", &log), 2) << log;
  EXPECT_NE(log.find("another `gpsfarm run` is using the store tiny.db"), std::string::npos) << log;
  EXPECT_EQ(first.Wait(kTimeoutMs), 0) << first.Log();
  EXPECT_EQ(DoneJobs(work / "tiny.db"), kJobs);
}

}  // namespace
