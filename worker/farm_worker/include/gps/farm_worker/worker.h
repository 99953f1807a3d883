#pragma once

// `gpsfarm worker --connect ADDR [--slots N]`: a farm worker process.
//
// The main thread owns the DEALER socket (ZeroMQ sockets are not thread-safe); each job runs on its
// own thread and hands iteration results to the main thread through a mutex-guarded queue. Results
// stay in an in-memory spool until the coordinator acknowledges them (after its commit), so they
// survive a coordinator restart. Liveness: a Heartbeat every heartbeat_ms lists only jobs whose
// training thread is alive and has made progress within stall_ms; if no reply arrives for
// coordinator_timeout_ms the worker reconnects on a new socket with exponential back-off, says
// Hello with the jobs it still runs, and replays the unacknowledged spool if the coordinator lets it
// keep them. Signals (docs/farm-guide.md, "Stopping a worker"): SIGTERM hands every running job back
// at once and exits within seconds (a batch scheduler's cancel, preemption or time limit gives a
// few seconds before SIGKILL); SIGINT drains (no new jobs; running ones finish) and a second SIGINT
// hands back; SIGUSR1 drains (Slurm's --signal warning before a time limit). CURVE:
// with --curve-secret and --server-key every socket, including each reconnect's new one, is a
// CURVE client; a failed handshake (key refused, CURVE on one side only) is logged as such. The worker keeps retrying, so it joins once
// its key is listed (the coordinator re-reads its allow-list on SIGHUP, or at a restart).

#include <cstdint>
#include <string>
#include <vector>

#include "gps/base/status.h"
#include "gps/farm_worker/job_runner.h"

namespace gps::farm_worker {

struct WorkerOptions {
  std::string connect = "tcp://127.0.0.1:5555";
  int slots = 0;     ///< jobs at once; 0 = the number of hardware threads
  std::string name;  ///< durable worker name; empty = "<hostname>:<pid>"
  std::int64_t heartbeat_ms = 1'000;
  std::int64_t coordinator_timeout_ms = 5'000;  ///< silence after which the worker reconnects
  std::int64_t max_backoff_ms = 8'000;          ///< reconnect back-off cap (starts at 250 ms)
  std::int64_t resend_ms = 3'000;               ///< re-send unacknowledged messages after this
  std::int64_t stall_ms = 600'000;  ///< a job without progress this long stops renewing its lease
  std::string curve_secret_file;    ///< own CURVE secret key (gpsfarm keys NAME.key); empty: none
  std::string server_key_file;      ///< the coordinator's CURVE public key (its NAME.pub)
  /// For tests (hidden --pretend-levels): the compute levels this worker treats its CPU as
  /// running, in place of the CPU's own (only levels the CPU runs count). Empty: the CPU's.
  std::vector<std::string> pretend_levels;
  /// For tests (hidden --advertise-levels): the levels its Hello lists whatever it runs, as a
  /// worker whose coordinator ignored them would be granted; empty: the levels it runs.
  std::vector<std::string> advertise_levels;

  bool IsValid(std::string* why) const;
};

/// Runs the worker until it has drained, or handed its jobs back after SIGTERM or a second SIGINT.
/// Logs to stderr. Fails with kInvalidArgument for invalid options, the error of
/// farm::LoadCurveClientKeys for keys that do not load, and kVersionMismatch when the coordinator
/// speaks another protocol version. After a hand-back the training threads of the jobs handed back
/// may still be inside an iteration, using `runner`: the caller ends the process without unwinding
/// (std::_Exit), as `gpsfarm worker` does.
Status RunWorker(const WorkerOptions& options, JobRunner& runner);

}  // namespace gps::farm_worker
