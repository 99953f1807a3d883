#pragma once

// What the in-process tests of the coordinator's components share: a clock they set, a Sender
// that keeps what it is given, and a real store in a fresh directory with a sweep submitted as
// the coordinator submits one (gps::server::StoredConfigText, ConfigHash).

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "farm_bench_support.h"  // tests/bench: SyntheticIteration
#include "gps/config/sweep.h"
#include "gps/scheduler/job_scheduler.h"
#include "gps/server/coordinator.h"
#include "gps/store/reader.h"
#include "gps/store/writer.h"
#include "sender.h"

namespace gps::server::testing {

class FakeClock final : public scheduler::Clock {
 public:
  scheduler::TimeMs NowMs() const override { return now; }
  scheduler::TimeMs now = 1'000'000;
};

// Keeps every message, in order; `fail` makes sends fail (the peer gone).
class FakeSender final : public internal::Sender {
 public:
  bool Send(const std::string& routing_id, farm::Envelope envelope) override {
    sent.emplace_back(routing_id, std::move(envelope));
    return !fail;
  }
  // The messages so far, emptied.
  std::vector<std::pair<std::string, farm::Envelope>> Take() { return std::exchange(sent, {}); }

  bool fail = false;
  std::vector<std::pair<std::string, farm::Envelope>> sent;
};

// A store in a directory of its own (removed at the end).
class StoreDir {
 public:
  explicit StoreDir(const std::string& name)
      : dir_(std::filesystem::temp_directory_path() / (name + "_" + std::to_string(getpid()))) {
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    EXPECT_TRUE(store::StoreWriter::Open(path(), {}, &writer).ok());
  }
  ~StoreDir() {
    writer.reset();
    std::filesystem::remove_all(dir_);
  }
  std::string path() const { return (dir_ / "farm.db").string(); }

  // Submits `sweep_text` at `now` as the coordinator does; the jobs it added, in queue order.
  std::vector<store::AddedJob> Submit(const std::string& sweep_text, scheduler::TimeMs now,
                                      int max_attempts = 3) {
    const config::Sweep sweep = config::LoadSweepText(sweep_text, "<test>");
    store::SweepSubmission submission;
    submission.name = sweep.name;
    submission.file_text = sweep_text;
    submission.spec_hash = sweep.name;
    submission.max_attempts = max_attempts;
    for (const config::SweepExperiment& experiment : sweep.experiments) {
      store::ExperimentSubmission e;
      e.name = experiment.name;
      e.config_text = StoredConfigText(experiment.config);
      e.config_hash = ConfigHash(experiment.config);
      submission.experiments.push_back(std::move(e));
    }
    for (const config::Job& job : sweep.Jobs()) {
      submission.experiments[job.experiment_index].jobs.push_back(
          {job.job_id, static_cast<std::int64_t>(job.seed)});
    }
    store::AddSweepResult added;
    EXPECT_TRUE(writer->AddSweep(submission, now, &added).ok());
    return added.added;
  }
  // What the store holds of an attempt, read by a reader of its own.
  std::vector<store::StoredIteration> Stored(const std::string& job_id, int attempt) const {
    std::unique_ptr<store::StoreReader> reader;
    EXPECT_TRUE(store::StoreReader::Open(path(), &reader).ok());
    std::vector<store::StoredIteration> stored;
    if (reader) {
      EXPECT_TRUE(reader->AttemptIterations(job_id, attempt, false, &stored).ok());
    }
    return stored;
  }

  std::unique_ptr<store::StoreWriter> writer;

 private:
  std::filesystem::path dir_;
};

// A Results message of small synthetic iterations (1 condition, 2 samples, 5 steps) of one attempt.
inline farm::Results SmallResults(std::mt19937& rng, const std::string& job_id, int attempt,
                                  const std::vector<int>& iterations) {
  bench::IterationShape shape;
  shape.conditions = 1;
  shape.samples_per_condition = 2;
  shape.held_out = 0;
  shape.steps = 5;
  farm::Results results;
  results.set_job_id(job_id);
  results.set_attempt(attempt);
  for (int i : iterations) {
    farm::IterationResult* r = results.add_iterations();
    *r = bench::SyntheticIteration(rng, shape);
    r->set_iteration(i);
  }
  return results;
}

}  // namespace gps::server::testing
