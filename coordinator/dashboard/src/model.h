#pragma once

// Private: the dashboard's data side. Answers one API request (path and query parameters) with a
// reply (status, content type, body) from the read-only store and, in a coordinator, its live
// state. No HTTP here, so the numbers can be checked without a socket; the HTTP layer is
// site.cc (what a request must pass) and dashboard.cc (the server).
//
// Caching, because the page asks every second: a job's iterations are read again only when its
// attempt or last stored iteration changed, the distance curves of one (job, attempt, iteration)
// are read once (stored rows never change), an experiment's statistics are recomputed only when
// one of its jobs changed, and whole replies of the expensive endpoints are kept until the store
// changes (PRAGMA data_version).

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "gps/config/sweep.h"
#include "gps/live/live_farm.h"
#include "gps/report/aggregate.h"
#include "gps/store/reader.h"

namespace gps::dashboard::internal {

/// Query parameters as the HTTP library parses them (repeated keys kept).
using Params = std::multimap<std::string, std::string>;

struct Reply {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::string download_name;  ///< non-empty: offered as a file of this name
};

/// A reply with {"error": message}.
Reply ErrorReply(int status, const std::string& message);

class Model {
 public:
  Model(std::unique_ptr<store::StoreReader> store, std::string store_name,
        std::shared_ptr<const live::LiveFarm> live, int poll_ms);

  /// Answers `path` (beginning with /api/). Thread-safe: one request at a time.
  Reply Handle(const std::string& path, const Params& params);

 private:
  // One sweep as submitted: its file parsed once per text.
  struct SweepModel {
    std::string name;
    std::string text;
    bool loaded = false;
    std::string load_error;  // why the stored text no longer loads
    config::Sweep sweep;
    // Per experiment name: iterations per job, rollouts before iteration 1, dt, paper codes.
    struct Experiment {
      int iterations = 0;
      std::int64_t pretraining_rollouts = 0;
      double dt_s = 0.0;
      std::string paper;
      std::string label;
    };
    std::map<std::string, Experiment> experiments;
  };
  // One job's stored iterations (no distance curves) as of (attempt, last iteration).
  struct JobCurve {
    int attempt = 0;
    int last_iteration = -1;
    std::vector<report::IterationData> iterations;
  };
  struct SummaryEntry {
    std::string fingerprint;
    report::ExperimentSummary summary;
    int seeds = 0;
    bool has_data = false;  // some included job stored an iteration (the report draws a series)
  };
  struct CachedReply {
    std::int64_t store_revision = 0;
    std::int64_t farm_revision = 0;
    Reply reply;
  };

  Reply Dispatch(const std::string& path, const Params& params);
  Reply Info();
  Reply Live();
  Reply Sweeps();
  Reply Sweep(const Params& params);
  Reply Matrix(const Params& params);
  Reply Curves(const Params& params);
  Reply Figure(const Params& params, bool csv);
  Reply Job(const Params& params);
  Reply Workers();

  // Bumps store_revision_ if another connection committed since the last look.
  void RefreshRevision();
  std::int64_t FarmRevision() const;
  const SweepModel& SweepOf(const std::string& name);  // throws NotFound
  const std::vector<store::JobDetail>& JobsOf(const std::string& sweep);
  const std::vector<report::IterationData>& IterationsOf(const store::JobDetail& job);
  const std::vector<std::vector<double>>& SampleDistances(const std::string& job_id, int attempt,
                                                          int iteration);
  // The report's statistics of one experiment over its done jobs (and running ones if `all`);
  // with `distances_only` only the distance statistics of `distance_iterations` are right.
  const SummaryEntry& Summary(const SweepModel& sweep, const std::string& experiment, bool all,
                              const std::vector<int>& distance_iterations, bool distances_only);

  std::mutex mutex_;
  std::unique_ptr<store::StoreReader> store_;
  std::string store_name_;
  std::shared_ptr<const live::LiveFarm> live_;
  int poll_ms_;

  std::int64_t data_version_ = -1;
  std::int64_t store_revision_ = 0;
  std::map<std::string, SweepModel> sweeps_;
  std::int64_t jobs_revision_ = -1;  // the revision jobs_ was read at
  std::map<std::string, std::vector<store::JobDetail>> jobs_;
  std::map<std::string, JobCurve> curves_;
  std::map<std::tuple<std::string, int, int>, std::vector<std::vector<double>>> distances_;
  std::map<std::string, SummaryEntry> summaries_;
  std::map<std::string, CachedReply> replies_;
};

}  // namespace gps::dashboard::internal
