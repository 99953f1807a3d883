#pragma once

// The one conversion of an iteration's results from the wire to the store.

#include "gps/store/results_store.h"
#include "proto/farm.pb.h"

namespace gps::server::internal {

/// The wire's IterationResult as the store's row (docs/store-schema.md): one ConditionRecord per
/// ConditionResult, the trajectories' costs flattened condition-major with unstable counts, the
/// mean step multiplier and improvements, the phase times and their total, the distance curves by
/// trajectory kind.
store::IterationRecord ToRecord(const farm::IterationResult& r);

}  // namespace gps::server::internal
