#pragma once

// What a running coordinator tells besides the store: a snapshot of its connected workers and
// leases (gps/live/live_farm.h, plain types), published through a LiveStateSink that whoever
// starts the coordinator provides. `gpsfarm coordinator --http` (app/) connects the web dashboard
// to it; the coordinator knows only this interface. Besides Publish, the sink is told when the
// coordinator listens and when it stops, so that what it serves can start once the store exists
// and the first snapshot is there, and stop after the last commit.

#include "gps/base/status.h"
#include "gps/live/live_farm.h"

namespace gps::server {

class LiveStateSink {
 public:
  virtual ~LiveStateSink() = default;

  /// Once, when the coordinator listens (its store open, its endpoint bound and the first snapshot
  /// published), before it serves. An error ends the coordinator (its message logged, exit status
  /// usage).
  virtual Status Open() = 0;
  /// The coordinator's latest state, on its loop's thread, at most every half second. Must not
  /// wait for anything: the loop waits for it.
  virtual void Publish(live::FarmSnapshot snapshot) = 0;
  /// Once at shutdown (after an Open that succeeded), after the last commit, before the coordinator
  /// returns.
  virtual void Close() = 0;
};

}  // namespace gps::server
