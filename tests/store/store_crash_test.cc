// Crash safety with a real separate process: a child writes iteration batches and is SIGKILLed, once
// provably inside a write transaction (stopped just before COMMIT) and once at an arbitrary moment.
// Reopening the file must show whole batches only, every iteration with all its child rows.

#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "gps/store/writer.h"
#include "store_test_util.h"

namespace gps::store {
namespace {

using testing::JobHex;
using testing::MakeRecord;
using testing::MakeSweep;
using testing::QueryInt;
using testing::QueryText;
using testing::TempDir;

constexpr TimeMs kT0 = 1'700'000'000'000;
constexpr int kRecordsPerBatch = 20;
// Rows per iteration in each child table (MakeRecord's defaults: 20 + 4 + 8 costs, 4 conditions,
// 3 phases; the child uses 32 distance curves).
constexpr int kCostsPerIteration = 32;
constexpr int kCurvesPerIteration = 32;

// Parent side: a store with one running job (attempt 1), then closed so the child is the only writer.
void PrepareStore(const std::string& path) {
  std::unique_ptr<StoreWriter> store;
  ASSERT_TRUE(StoreWriter::Open(path, StoreOptions(), &store).ok());
  AddSweepResult added;
  ASSERT_TRUE(store->AddSweep(MakeSweep("s", 1, 1), kT0, &added).ok());
  ASSERT_TRUE(store->Grant(JobHex(0, 0), 1, "child", kT0 + 60'000, kT0).ok());
}

// Child side: append batches forever, writing 'c' to `fd` after each commit. If `stop_in_batch` >= 0
// that batch is made large (so SQLite spills uncommitted pages into the WAL) and the child writes 'h'
// from inside its transaction, just before COMMIT, and waits there to be killed.
[[noreturn]] void ChildWriter(const std::string& path, int fd, int stop_in_batch) {
  int batch_index = 0;
  StoreOptions options;
  options.before_commit_for_testing = [&] {
    if (batch_index == stop_in_batch) {
      (void)!write(fd, "h", 1);
      for (;;) pause();
    }
  };
  std::unique_ptr<StoreWriter> store;
  if (!StoreWriter::Open(path, options, &store).ok()) _exit(3);
  int next_iteration = 1;
  for (;; ++batch_index) {
    const int records = batch_index == stop_in_batch ? 10 * kRecordsPerBatch : kRecordsPerBatch;
    IterationBatch batch{JobHex(0, 0), 1, {}};
    for (int i = 0; i < records; ++i) {
      batch.iterations.push_back(MakeRecord(next_iteration++, 0, 20, kCurvesPerIteration, 81));
    }
    if (!store->AppendIterations(batch, kT0).ok()) _exit(4);
    (void)!write(fd, "c", 1);
  }
}

// Forks the writer, reads its reports until `until` returns true for the byte read, then SIGKILLs it.
// Returns how many commits the child reported.
template <typename Until>
int RunAndKill(const std::string& path, int stop_in_batch, Until until) {
  int fds[2];
  EXPECT_EQ(pipe(fds), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    ChildWriter(path, fds[1], stop_in_batch);
  }
  close(fds[1]);
  int commits = 0;
  char byte = 0;
  while (read(fds[0], &byte, 1) == 1) {
    if (byte == 'c') ++commits;
    if (until(byte, commits)) break;
  }
  kill(pid, SIGKILL);
  int wstatus = 0;
  waitpid(pid, &wstatus, 0);
  close(fds[0]);
  EXPECT_TRUE(WIFSIGNALED(wstatus) && WTERMSIG(wstatus) == SIGKILL) << "child exited " << wstatus;
  return commits;
}

// After the crash: integrity ok, only whole batches, every child table complete for every iteration.
void ExpectConsistent(const std::string& path, int min_iterations) {
  std::unique_ptr<StoreWriter> store;
  Status s = StoreWriter::Open(path, StoreOptions(), &store);  // recovers the WAL
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(QueryText(path, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(QueryInt(path, "SELECT count(*) FROM pragma_foreign_key_check"), 0);
  const std::int64_t iterations = QueryInt(path, "SELECT count(*) FROM iterations");
  EXPECT_GE(iterations, min_iterations);
  EXPECT_EQ(iterations % kRecordsPerBatch, 0) << "a partial batch survived";
  EXPECT_EQ(QueryInt(path, "SELECT max(iteration) FROM iterations"), iterations);
  // Every stored iteration is whole: its message, every cost in the SQL columns, every
  // condition, phase and curve in the message.
  EXPECT_EQ(QueryInt(path, "SELECT count(*) FROM iterations WHERE result IS NULL"), 0);
  EXPECT_EQ(QueryInt(path,
                     "SELECT sum(json_array_length(sample_costs) + "
                     "json_array_length(policy_costs) + json_array_length(test_costs)) "
                     "FROM iterations"),
            iterations * kCostsPerIteration);
  std::vector<StoredIteration> stored;
  ASSERT_TRUE(store->reader().AttemptIterations(JobHex(0, 0), 1, true, &stored).ok());
  ASSERT_EQ(static_cast<std::int64_t>(stored.size()), iterations);
  for (const StoredIteration& it : stored) {
    EXPECT_EQ(it.result.conditions_size(), 4);
    EXPECT_EQ(it.result.seconds_size(), 3);
    int curves = 0;
    for (const farm::ConditionResult& c : it.result.conditions()) {
      curves += c.sample_distance_size() + (c.policy_distance().distance_m_size() > 0);
    }
    for (const farm::HeldOutResult& h : it.result.test())
      curves += h.distance().distance_m_size() > 0;
    EXPECT_EQ(curves, kCurvesPerIteration);
  }
  // The job is still running attempt 1 and a restarted writer continues where the child stopped.
  std::vector<farm::IterationResult> next;
  for (int i = 1; i <= kRecordsPerBatch; ++i) {
    next.push_back(MakeRecord(static_cast<int>(iterations) + i, 0, 20, kCurvesPerIteration, 81));
  }
  BatchOutcome out;
  ASSERT_TRUE(store->AppendIterations({JobHex(0, 0), 1, next}, kT0, &out).ok());
  EXPECT_EQ(out.inserted, kRecordsPerBatch);
}

TEST(StoreCrashTest, KilledInsideATransactionLeavesNoPartialBatch) {
  TempDir dir;
  const std::string path = dir.File("farm.db");
  PrepareStore(path);
  const int stop_in_batch = 3;
  const int commits = RunAndKill(path, stop_in_batch, [](char byte, int) { return byte == 'h'; });
  ASSERT_EQ(commits, stop_in_batch);
  ExpectConsistent(path, stop_in_batch * kRecordsPerBatch);
  // Exactly the committed batches, none of the 200 iterations of the killed one.
  EXPECT_EQ(QueryInt(path, "SELECT count(*) FROM iterations"),
            stop_in_batch * kRecordsPerBatch + kRecordsPerBatch);
}

TEST(StoreCrashTest, KilledAtAnArbitraryMomentKeepsEveryAcknowledgedBatch) {
  TempDir dir;
  const std::string path = dir.File("farm.db");
  PrepareStore(path);
  const int acknowledged = 5;
  const int commits = RunAndKill(
      path, -1, [&](char, int commits_so_far) { return commits_so_far >= acknowledged; });
  ASSERT_EQ(commits, acknowledged);
  // Everything acknowledged before the kill is there; a batch in flight is all or nothing.
  ExpectConsistent(path, acknowledged * kRecordsPerBatch);
}

}  // namespace
}  // namespace gps::store
