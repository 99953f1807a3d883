// The store opened read-only (StoreReader), as the dashboard and other readers open it
// beside a writing coordinator, and the reads the dashboard adds (attempts, workers, activity,
// data_version).

#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include <gtest/gtest.h>

#include "gps/store/reader.h"
#include "gps/store/writer.h"
#include "store_test_util.h"

namespace gps::store {
namespace {

using testing::ExecRaw;
using testing::JobHex;
using testing::MakeRecords;
using testing::MakeSweep;
using testing::ReadBytes;
using testing::TempDir;
using Code = Status::Code;

constexpr TimeMs kT0 = 1'700'000'000'000;

// The reader has no write operation at all: a caller cannot write through it (checked here at
// compile time for each of the writer's operations).
template <typename T, typename = void>
struct HasWrites : std::false_type {};
template <typename T>
struct HasWrites<T, std::void_t<decltype(&T::AddSweep)>> : std::true_type {};
template <typename T, typename = void>
struct HasAppend : std::false_type {};
template <typename T>
struct HasAppend<T, std::void_t<decltype(&T::AppendBatches)>> : std::true_type {};
template <typename T, typename = void>
struct HasComplete : std::false_type {};
template <typename T>
struct HasComplete<T, std::void_t<decltype(&T::Complete)>> : std::true_type {};
static_assert(HasWrites<StoreWriter>::value && HasAppend<StoreWriter>::value &&
              HasComplete<StoreWriter>::value);
static_assert(!HasWrites<StoreReader>::value && !HasAppend<StoreReader>::value &&
              !HasComplete<StoreReader>::value);

class ReadOnlyStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = dir_.File("farm.db");
    ASSERT_TRUE(StoreWriter::Open(path_, {}, &writer_).ok());
    AddSweepResult added;
    ASSERT_TRUE(writer_->AddSweep(MakeSweep("s", 2, 2), kT0, &added).ok());
    ASSERT_TRUE(writer_->TouchWorker("w1", "host-a", 2, kT0, "v1-abc").ok());
    ASSERT_TRUE(writer_->Grant(JobHex(0, 0), 1, "w1", kT0 + 60'000, kT0 + 1'000).ok());
    BatchOutcome outcome;
    ASSERT_TRUE(
        writer_->AppendIterations({JobHex(0, 0), 1, MakeRecords(1, 3)}, kT0 + 2'000, &outcome)
            .ok());
  }
  std::unique_ptr<StoreReader> OpenReader() {
    std::unique_ptr<StoreReader> reader;
    const Status s = StoreReader::Open(path_, &reader);
    EXPECT_TRUE(s.ok()) << s.ToString();
    return reader;
  }

  TempDir dir_;
  std::string path_;
  std::unique_ptr<StoreWriter> writer_;
};

TEST_F(ReadOnlyStoreTest, ReadsWhileTheWriterWritesAndSeesItsCommits) {
  std::unique_ptr<StoreReader> reader = OpenReader();
  ASSERT_NE(reader, nullptr);
  JobDetail detail;
  ASSERT_TRUE(reader->FindJob(JobHex(0, 0), &detail).ok());
  EXPECT_EQ(detail.state, JobState::kRunning);
  EXPECT_EQ(detail.last_iteration, 3);

  std::int64_t before = 0, unchanged = 0, after = 0;
  ASSERT_TRUE(reader->DataVersion(&before).ok());
  ASSERT_TRUE(reader->DataVersion(&unchanged).ok());
  EXPECT_EQ(before, unchanged);  // nobody committed in between
  BatchOutcome outcome;
  ASSERT_TRUE(
      writer_->AppendIterations({JobHex(0, 0), 1, MakeRecords(4, 4)}, kT0 + 3'000, &outcome).ok());
  ASSERT_TRUE(reader->DataVersion(&after).ok());
  EXPECT_NE(after, before);
  ASSERT_TRUE(reader->FindJob(JobHex(0, 0), &detail).ok());
  EXPECT_EQ(detail.last_iteration, 4);
}

TEST_F(ReadOnlyStoreTest, EveryWriteIsRefusedAndTheFileKeepsItsBytes) {
  writer_.reset();  // checkpointed and closed: the file alone holds everything
  const std::string bytes = ReadBytes(path_);
  std::unique_ptr<StoreReader> reader = OpenReader();
  ASSERT_NE(reader, nullptr);
  EXPECT_EQ(reader->mode(), ReadMode::kShared);
  // Writes are absent from the reader's type (the static_asserts above); its connection refuses
  // them too (PRAGMA query_only), whatever SQL it might be given.
  std::vector<CompletedRun> runs;
  EXPECT_TRUE(reader->CompletedRuns("s", "", true, &runs).ok());
  reader.reset();
  EXPECT_EQ(ReadBytes(path_), bytes);
}

TEST_F(ReadOnlyStoreTest, RefusesWhatItCannotReadWithoutWriting) {
  std::unique_ptr<StoreReader> reader;
  EXPECT_EQ(StoreReader::Open(dir_.File("absent.db"), &reader).code(), Code::kNotFound);
  EXPECT_FALSE(std::filesystem::exists(dir_.File("absent.db")));

  const std::string empty = dir_.File("empty.db");
  { std::ofstream touch(empty); }
  EXPECT_EQ(StoreReader::Open(empty, &reader).code(), Code::kNotAStore);
  EXPECT_EQ(std::filesystem::file_size(empty), 0u);

  // A version-1 store is upgraded only by a writer.
  writer_.reset();
  ExecRaw(path_, "UPDATE schema_info SET value = '1' WHERE key = 'schema_version'");
  const std::string bytes = ReadBytes(path_);
  const Status s = StoreReader::Open(path_, &reader);
  EXPECT_EQ(s.code(), Code::kSchemaMismatch) << s.ToString();
  EXPECT_EQ(ReadBytes(path_), bytes);
}

TEST_F(ReadOnlyStoreTest, AttemptsWorkersAndActivity) {
  ASSERT_TRUE(
      writer_->Requeue(JobHex(0, 0), 1, AttemptOutcome::kLost, "lease expired", kT0 + 4'000).ok());
  ASSERT_TRUE(writer_->TouchWorker("w2", "host-b", 1, kT0 + 4'500, "v2-def").ok());
  ASSERT_TRUE(writer_->Grant(JobHex(0, 0), 2, "w2", kT0 + 70'000, kT0 + 5'000).ok());
  BatchOutcome outcome;
  ASSERT_TRUE(
      writer_->AppendIterations({JobHex(0, 0), 2, MakeRecords(1, 2)}, kT0 + 6'000, &outcome).ok());
  std::unique_ptr<StoreReader> reader = OpenReader();
  ASSERT_NE(reader, nullptr);

  std::vector<AttemptRecord> attempts;
  ASSERT_TRUE(reader->Attempts(JobHex(0, 0), &attempts).ok());
  ASSERT_EQ(attempts.size(), 2u);
  EXPECT_EQ(attempts[0].attempt, 1);
  EXPECT_EQ(attempts[0].worker, "w1");
  EXPECT_EQ(attempts[0].host, "host-a");
  EXPECT_EQ(attempts[0].software_version, "v1-abc");
  EXPECT_EQ(attempts[0].outcome, AttemptOutcome::kLost);
  EXPECT_EQ(attempts[0].error, "lease expired");
  EXPECT_EQ(attempts[0].started_ms, kT0 + 1'000);
  EXPECT_EQ(attempts[0].ended_ms, kT0 + 4'000);
  EXPECT_EQ(attempts[0].iterations, 3);
  EXPECT_EQ(attempts[1].worker, "w2");
  EXPECT_EQ(attempts[1].software_version, "v2-def");
  EXPECT_EQ(attempts[1].outcome, AttemptOutcome::kRunning);
  EXPECT_FALSE(attempts[1].ended_ms.has_value());
  EXPECT_EQ(attempts[1].iterations, 2);
  EXPECT_EQ(reader->Attempts("ffffffffffffffff", &attempts).code(), Code::kNotFound);

  // MakeRecord's two curves: a sample curve (index 0) and a test curve (index 0), 81 steps.
  StoredIteration at;
  ASSERT_TRUE(reader->Iteration(JobHex(0, 0), 1, 2, &at).ok());
  ASSERT_EQ(at.result.conditions(0).sample_distance_size(), 1);
  const farm::DistanceCurve& sample = at.result.conditions(0).sample_distance(0);
  ASSERT_EQ(sample.distance_m_size(), 81);
  EXPECT_EQ(sample.distance_m(0),
            testing::MakeRecord(2).conditions(0).sample_distance(0).distance_m(0));
  EXPECT_EQ(at.result.test(0).distance().distance_m_size(), 81);
  EXPECT_EQ(reader->Iteration(JobHex(0, 0), 1, 9, &at).code(), Code::kNotFound);

  std::vector<WorkerRecord> workers;
  ASSERT_TRUE(reader->Workers(&workers).ok());
  ASSERT_EQ(workers.size(), 2u);
  EXPECT_EQ(workers[1].name, "w2");
  EXPECT_EQ(workers[1].host, "host-b");
  EXPECT_EQ(workers[1].slots, 1);
  EXPECT_EQ(workers[1].last_seen_ms, kT0 + 4'500);
  EXPECT_EQ(workers[1].software_version, "v2-def");

  // Attempt 1 stored 3 iterations at kT0 + 2 s, attempt 2 two at kT0 + 6 s.
  SweepActivity activity;
  ASSERT_TRUE(reader->Activity("s", kT0 + 5'000, &activity).ok());
  EXPECT_EQ(activity.iterations_since, 2);
  EXPECT_EQ(activity.first_since_ms, kT0 + 6'000);
  EXPECT_EQ(activity.last_ms, kT0 + 6'000);
  ASSERT_TRUE(reader->Activity("s", 0, &activity).ok());
  EXPECT_EQ(activity.iterations_since, 5);
  EXPECT_EQ(activity.first_since_ms, kT0 + 2'000);
  ASSERT_TRUE(reader->Activity("no such sweep", 0, &activity).ok());
  EXPECT_EQ(activity.iterations_since, 0);
  EXPECT_FALSE(activity.last_ms.has_value());
}

}  // namespace
}  // namespace gps::store
