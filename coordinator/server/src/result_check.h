#pragma once

// What the coordinator checks of a job's results before it believes them: the counts a
// worker reports are not evidence. Checked on the messages the store keeps, which are what the
// job's curve is made of, against the job's own resolved configuration.

#include <string>
#include <vector>

#include "gps/config/experiment.h"
#include "gps/store/types.h"
#include "proto/farm.pb.h"

namespace gps::server::internal {

/// What every stored iteration of a job holds, from its resolved configuration.
struct ExpectedResults {
  int iterations = 0;             ///< K: the iterations the job runs, numbered 1..K
  int conditions = 0;             ///< M: training conditions (condition rows, policy costs)
  int samples_per_condition = 0;  ///< N: sample costs are M·N
  int held_out = 0;               ///< test costs

  static ExpectedResults Of(const config::ExperimentConfig& config);
};

/// Why an iteration as it arrives cannot be part of the job: a condition without exactly N samples
/// (named by its position, which the flattened costs would not show). "" if every condition has N.
std::string SamplesPerConditionProblem(const farm::IterationResult& result,
                                       const ExpectedResults& expected);

/// Why one iteration cannot be part of the job ("iteration 3: 5 sample costs, but the
/// configuration asks for M*N = 2*3 = 6"), or "" if its number is in 1..K and every condition and
/// sample is present.
std::string RecordProblem(const farm::IterationResult& result, const ExpectedResults& expected);

/// Why the stored iterations of an attempt do not complete its job, or "" if they are exactly
/// 1..K, each with every condition and sample (RecordProblem).
std::string CompletionProblem(const std::vector<store::StoredIteration>& stored,
                              const ExpectedResults& expected);

}  // namespace gps::server::internal
