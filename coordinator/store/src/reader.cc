#include <sqlite3.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "gps/farm/iteration.h"
#include "gps/store/reader.h"
#include "reader_impl.h"
#include "schema.h"
#include "statement.h"

namespace gps::store {

using internal::Code;
using internal::JobRow;
using internal::NormalizeJobHex;
using internal::ParseJobState;
using internal::ParseKind;
using internal::ParseOutcome;
using internal::ScopedReset;
using internal::Statement;

namespace {

constexpr const char* kFindJobSql =
    "SELECT job_id, state, current_attempt, attempts_used, max_attempts FROM jobs WHERE job_hex = ?1";
constexpr const char* kActiveJobsSql =
    "SELECT j.job_hex, e.sweep_id, j.experiment_id, j.seed, j.state, j.current_attempt, "
    "j.attempts_used, j.max_attempts, j.worker FROM jobs j JOIN experiments e USING(experiment_id) "
    "WHERE j.state IN ('queued', 'running') ORDER BY e.sweep_id, j.experiment_id, j.seed";
#define GPS_JOB_DETAILS_SELECT                                                            \
  "SELECT s.name, e.name, e.paper_code, ej.seed, j.job_hex, j.state, j.current_attempt, " \
  "j.attempts_used, j.max_attempts, j.worker, "                                           \
  "COALESCE((SELECT max(i.iteration) FROM iterations i "                                  \
  "          WHERE i.job_id = j.job_id AND i.attempt = j.current_attempt), 0), "          \
  "j.lease_expiry_ms, j.started_ms, j.finished_ms, j.error, j.job_id "                    \
  "FROM experiment_jobs ej JOIN experiments e ON e.experiment_id = ej.experiment_id "     \
  "JOIN sweeps s ON s.sweep_id = e.sweep_id JOIN jobs j ON j.job_id = ej.job_id "
// Filters: ?1 sweep name, ?2 experiment name; '' means any.
constexpr const char* kJobDetailsSql = GPS_JOB_DETAILS_SELECT
    "WHERE (?1 = '' OR s.name = ?1) AND (?2 = '' OR e.name = ?2) "
    "ORDER BY s.sweep_id, e.experiment_id, ej.seed";
// The same for running jobs only: `status` needs the iteration reached by those alone (a queued
// job's next attempt starts from its first iteration), and the correlated maximum over
// iterations, once per job, was most of a status request's time at 5,000 jobs.
constexpr const char* kRunningJobDetailsSql = GPS_JOB_DETAILS_SELECT
    "WHERE (?1 = '' OR s.name = ?1) AND (?2 = '' OR e.name = ?2) "
    "AND j.state = 'running' ORDER BY s.sweep_id, e.experiment_id, ej.seed";
// One job by ?1 = job hex. A separate statement so that SQLite can use the job_hex index (an
// "?x = '' OR" filter defeats it and scanned every job of the store on each grant and finish).
constexpr const char* kJobConfigTextSql =
    "SELECT e.config_text FROM jobs j JOIN experiments e ON e.experiment_id = j.experiment_id "
    "WHERE j.job_hex = ?1";
constexpr const char* kJobDetailsByHexSql =
    GPS_JOB_DETAILS_SELECT "WHERE j.job_hex = ?1 ORDER BY s.sweep_id, e.experiment_id, ej.seed";
#undef GPS_JOB_DETAILS_SELECT
// Jobs per state of each experiment of ?1 (any sweep if ''), in sweep then file order, with the
// least job id of each (a key to the experiment's configuration).
constexpr const char* kExperimentCountsSql =
    "SELECT s.name, e.name, e.paper_code, j.state, count(*), min(j.job_hex) "
    "FROM experiment_jobs ej JOIN experiments e ON e.experiment_id = ej.experiment_id "
    "JOIN sweeps s ON s.sweep_id = e.sweep_id JOIN jobs j ON j.job_id = ej.job_id "
    "WHERE (?1 = '' OR s.name = ?1) "
    "GROUP BY s.sweep_id, e.experiment_id, j.state ORDER BY s.sweep_id, e.experiment_id";

// The iterations of one attempt (?3 > 0: only that iteration). `%s` is the message column, or NULL
// in a version-2 file (which has none: every row is read from the per-trajectory tables).
constexpr const char* kReadIterationsSql =
    "SELECT iteration, sampler, anchor, sample_unstable, policy_unstable, test_unstable, step_mult, "
    "predicted_improvement, actual_improvement, seconds, demonstration_cost, s_step, "
    "s_step_loss_before, s_step_loss_after, received_ms, sample_count, %s FROM iterations "
    "WHERE job_id = ?1 AND attempt = ?2 AND (?3 = 0 OR iteration = ?3) ORDER BY iteration";
// The per-trajectory rows of iterations stored by schema versions 1 and 2.
constexpr const char* kReadCostsSql =
    "SELECT iteration, kind, idx, cost FROM trajectory_costs WHERE job_id = ?1 AND attempt = ?2 "
    "AND (?3 = 0 OR iteration = ?3)";
constexpr const char* kReadConditionsSql =
    "SELECT iteration, condition_index, epsilon, eta, kl, step_mult, predicted_improvement, "
    "actual_improvement, predicted_cost, dual_converged, dual_iterations, pd_fixes, "
    "dynamics_repairs, c_step_status FROM condition_stats "
    "WHERE job_id = ?1 AND attempt = ?2 AND (?3 = 0 OR iteration = ?3) "
    "ORDER BY iteration, condition_index";
constexpr const char* kReadPhasesSql =
    "SELECT iteration, phase, seconds FROM phase_seconds WHERE job_id = ?1 AND attempt = ?2 "
    "AND (?3 = 0 OR iteration = ?3) ORDER BY iteration, position";
constexpr const char* kReadDistancesSql =
    "SELECT iteration, kind, idx, distances FROM trajectory_distances "
    "WHERE job_id = ?1 AND attempt = ?2 AND (?3 = 0 OR iteration = ?3) ORDER BY iteration, kind, idx";
constexpr const char* kAttemptsSql =
    "SELECT a.attempt, a.worker, a.host, a.started_ms, a.ended_ms, a.outcome, a.error, "
    "a.software_version, (SELECT count(*) FROM iterations i WHERE i.job_id = a.job_id AND "
    "i.attempt = a.attempt), %s FROM attempts a WHERE a.job_id = ?1 ORDER BY a.attempt";
constexpr const char* kWorkersSql =
    "SELECT name, host, slots, first_seen_ms, last_seen_ms, software_version FROM workers "
    "ORDER BY name";
// The sweep's jobs as a set: two experiments of one sweep may share a job (equal configurations).
constexpr const char* kActivitySql =
    "SELECT count(*) FILTER (WHERE received_ms >= ?2), min(received_ms) FILTER (WHERE "
    "received_ms >= ?2), max(received_ms) FROM iterations WHERE job_id IN (SELECT ej.job_id "
    "FROM experiment_jobs ej JOIN experiments e ON e.experiment_id = ej.experiment_id "
    "JOIN sweeps s ON s.sweep_id = e.sweep_id WHERE s.name = ?1)";

// The rows of one iteration of a schema-1/2 file, gathered from the per-trajectory tables.
struct LegacyRows {
  int sample_count = 0;
  bool version_1 = false;  // the row predates the version-2 columns (NULL there means unknown)
  std::vector<double> sample, policy, test;  // by idx; NaN where a row is missing
  std::vector<farm::ConditionResult> conditions;
  std::vector<std::pair<std::string, double>> phases;
  std::vector<std::pair<int, std::vector<double>>> curves[3];  // by kind, (idx, curve)
};

void Put(std::vector<double>* v, std::int64_t idx, double value) {
  if (static_cast<std::int64_t>(v->size()) <= idx) {
    v->resize(static_cast<std::size_t>(idx + 1), std::numeric_limits<double>::quiet_NaN());
  }
  (*v)[static_cast<std::size_t>(idx)] = value;
}

void SetCurve(const std::vector<double>& values, farm::DistanceCurve* curve) {
  curve->mutable_distance_m()->Add(values.begin(), values.end());
}

// The message of an iteration stored as rows by schema 1 or 2: the sample costs split into the
// conditions in order (index = condition·N + sample), a curve where one was stored. The unstable
// flags were kept only as counts (the row's columns), so they stay absent, as do the fields those
// versions never stored (policy variance, catch-up S-step).
void Rebuild(LegacyRows& rows, farm::IterationResult* r) {
  const int conditions = static_cast<int>(
      std::max(rows.policy.size(), rows.conditions.size()) == 0 && !rows.sample.empty()
          ? 1
          : std::max(rows.policy.size(), rows.conditions.size()));
  const int samples = static_cast<int>(rows.sample.size());
  const int per_condition = conditions == 0 ? 0 : (samples + conditions - 1) / conditions;
  rows.conditions.resize(static_cast<std::size_t>(conditions));
  for (int m = 0; m < conditions; ++m) {
    farm::ConditionResult* c = r->add_conditions();
    c->Swap(&rows.conditions[static_cast<std::size_t>(m)]);
    for (int n = m * per_condition; n < std::min(samples, (m + 1) * per_condition); ++n) {
      c->add_sample_cost(rows.sample[static_cast<std::size_t>(n)]);
    }
    if (static_cast<std::size_t>(m) < rows.policy.size()) {
      c->set_policy_cost(rows.policy[static_cast<std::size_t>(m)]);
    }
  }
  for (double cost : rows.test) r->add_test()->set_cost(cost);
  for (const auto& [idx, curve] : rows.curves[static_cast<int>(TrajectoryKind::kSample)]) {
    if (per_condition == 0) break;
    farm::ConditionResult* c = r->mutable_conditions(std::min(idx / per_condition, conditions - 1));
    const int n = idx - (idx / per_condition) * per_condition;
    while (c->sample_distance_size() <= n) c->add_sample_distance();
    SetCurve(curve, c->mutable_sample_distance(n));
  }
  for (const auto& [idx, curve] : rows.curves[static_cast<int>(TrajectoryKind::kPolicy)]) {
    if (idx < conditions) SetCurve(curve, r->mutable_conditions(idx)->mutable_policy_distance());
  }
  for (const auto& [idx, curve] : rows.curves[static_cast<int>(TrajectoryKind::kTest)]) {
    while (r->test_size() <= idx) r->add_test();
    SetCurve(curve, r->mutable_test(idx)->mutable_distance());
  }
  for (const auto& [phase, seconds] : rows.phases) {
    farm::PhaseSeconds* p = r->add_seconds();
    p->set_phase(phase);
    p->set_seconds(seconds);
  }
}

}  // namespace

Status StoreReader::Impl::PrepareAll() {
  char iterations_sql[1024];
  std::snprintf(iterations_sql, sizeof iterations_sql, kReadIterationsSql,
                conn->schema_version >= 3 ? "result" : "NULL");
  // Version 3 added attempts.compute_level; a version-2 file read as it is has none.
  char attempts_sql[512];
  std::snprintf(attempts_sql, sizeof attempts_sql, kAttemptsSql,
                conn->schema_version >= 3 ? "a.compute_level" : "NULL");
  const std::pair<Statement*, const char*> all[] = {
      {&find_job, kFindJobSql},
      {&active_jobs, kActiveJobsSql},
      {&job_details, kJobDetailsSql},
      {&job_details_by_hex, kJobDetailsByHexSql},
      {&running_job_details, kRunningJobDetailsSql},
      {&experiment_counts, kExperimentCountsSql},
      {&job_config_text, kJobConfigTextSql},
      {&read_iterations, iterations_sql},
      {&read_costs, kReadCostsSql},
      {&read_conditions, kReadConditionsSql},
      {&read_phases, kReadPhasesSql},
      {&read_distances, kReadDistancesSql},
      {&attempts, attempts_sql},
      {&workers, kWorkersSql},
      {&activity, kActivitySql},
      {&data_version, "PRAGMA data_version"},
  };
  for (const auto& [stmt, sql] : all) {
    if (stmt->Prepare(conn->db, sql) != SQLITE_OK)
      return SqliteError(std::string("preparing ") + sql);
  }
  return Status::Ok();
}

// Looks a job up by its hex id; kNotFound if absent.
Status StoreReader::Impl::LoadJob(const std::string& job_hex, JobRow* row) {
  std::string hex;
  if (!NormalizeJobHex(job_hex, &hex)) {
    return Status::Error(Code::kInvalidArgument, "'" + job_hex + "' is not a hexadecimal job id");
  }
  ScopedReset reset(find_job);
  find_job.Bind(1, hex);
  int rc = find_job.Step();
  if (rc == SQLITE_DONE) return Status::Error(Code::kNotFound, "no job " + hex);
  if (rc != SQLITE_ROW) return SqliteError("reading job");
  row->rowid = find_job.Int(0);
  row->state = ParseJobState(find_job.Text(1)).value_or(JobState::kFailed);
  row->current_attempt = static_cast<int>(find_job.Int(2));
  row->attempts_used = static_cast<int>(find_job.Int(3));
  row->max_attempts = static_cast<int>(find_job.Int(4));
  return Status::Ok();
}

// Rows of the detail query; the last column (the job's rowid) goes to `rowids` if given.
Status StoreReader::Impl::Details(const std::string& sweep, const std::string& experiment,
                                  const std::string& job_hex, std::vector<JobDetail>* out,
                                  std::vector<std::int64_t>* rowids,
                                  std::vector<std::string>* paper_codes, bool running_only) {
  out->clear();
  // A job id, when given, is the whole filter (a job id names one job in every sweep).
  Statement& q = !job_hex.empty() ? job_details_by_hex
                 : running_only   ? running_job_details
                                  : job_details;
  ScopedReset reset(q);
  if (job_hex.empty()) {
    q.Bind(1, sweep);
    q.Bind(2, experiment);
  } else {
    q.Bind(1, job_hex);
  }
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    if (!job_hex.empty() && ((!sweep.empty() && q.Text(0) != sweep) ||
                             (!experiment.empty() && q.Text(1) != experiment))) {
      continue;
    }
    JobDetail d;
    d.sweep = q.Text(0);
    d.experiment = q.Text(1);
    if (paper_codes != nullptr) paper_codes->push_back(q.Text(2));
    d.seed = q.Int(3);
    d.job_id = q.Text(4);
    d.state = ParseJobState(q.Text(5)).value_or(JobState::kFailed);
    d.current_attempt = static_cast<int>(q.Int(6));
    d.attempts_used = static_cast<int>(q.Int(7));
    d.max_attempts = static_cast<int>(q.Int(8));
    d.worker = q.Text(9);
    d.last_iteration = static_cast<int>(q.Int(10));
    d.lease_expiry_ms = q.OptInt(11);
    d.started_ms = q.OptInt(12);
    d.finished_ms = q.OptInt(13);
    d.error = q.Text(14);
    if (rowids != nullptr) rowids->push_back(q.Int(15));
    out->push_back(std::move(d));
  }
  if (rc != SQLITE_DONE) return SqliteError("reading jobs");
  return Status::Ok();
}

Status StoreReader::Impl::ReadAttempt(std::int64_t job_rowid, int attempt, int iteration,
                                      bool with_distances, std::vector<StoredIteration>* out) {
  out->clear();
  std::map<int, LegacyRows> legacy;  // iterations without a message, by iteration
  {
    Statement& q = read_iterations;
    ScopedReset reset(q);
    q.Bind(1, job_rowid);
    q.Bind(2, attempt);
    q.Bind(3, iteration);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) {
      StoredIteration& it = out->emplace_back();
      IterationColumns& c = it.columns;
      c.sample_unstable = static_cast<int>(q.Int(3));
      c.policy_unstable = static_cast<int>(q.Int(4));
      if (auto t = q.OptInt(5)) c.test_unstable = static_cast<int>(*t);
      c.step_mult = q.Real(6);
      c.predicted_improvement = q.Real(7);
      c.actual_improvement = q.Real(8);
      c.seconds = q.Real(9);
      c.received_ms = q.Int(14);
      if (!q.IsNull(16)) {
        if (!it.result.ParseFromArray(q.BlobData(16), q.BlobBytes(16))) {
          return Status::Error(
              Code::kIoError, conn->path + ": job row " + std::to_string(job_rowid) + " attempt " +
                                  std::to_string(attempt) + " iteration " +
                                  std::to_string(q.Int(0)) + ": the stored message does not parse");
        }
        continue;
      }
      // An iteration of a schema-1/2 file: the scalars are the row, the arrays are rows elsewhere.
      it.from_legacy_rows = true;
      farm::IterationResult& r = it.result;
      r.set_iteration(static_cast<int>(q.Int(0)));
      r.set_sampler(q.Text(1));
      r.set_anchor(q.Text(2));
      r.set_demonstration_cost(q.OptInt(10).value_or(0) != 0);
      r.set_s_step(q.OptInt(11).value_or(0) != 0);
      if (!q.IsNull(12)) r.set_s_step_loss_before(q.Real(12));
      if (!q.IsNull(13)) r.set_s_step_loss_after(q.Real(13));
      LegacyRows& rows = legacy[r.iteration()];
      rows.version_1 = q.IsNull(11);
      rows.sample_count = static_cast<int>(q.Int(15));
    }
    if (rc != SQLITE_DONE) return SqliteError("reading iterations");
  }
  if (!with_distances) {
    for (StoredIteration& it : *out) {
      for (farm::ConditionResult& c : *it.result.mutable_conditions()) {
        c.clear_sample_distance();
        c.clear_policy_distance();
      }
      for (farm::HeldOutResult& h : *it.result.mutable_test()) h.clear_distance();
    }
  }
  if (legacy.empty()) return Status::Ok();
  auto bind = [&](Statement& st) {
    st.Bind(1, job_rowid);
    st.Bind(2, attempt);
    st.Bind(3, iteration);
  };
  auto rows_of = [&](std::int64_t i) -> LegacyRows* {
    auto it = legacy.find(static_cast<int>(i));
    return it == legacy.end() ? nullptr : &it->second;
  };
  {
    ScopedReset reset(read_costs);
    bind(read_costs);
    int rc;
    while ((rc = read_costs.Step()) == SQLITE_ROW) {
      LegacyRows* rows = rows_of(read_costs.Int(0));
      std::optional<TrajectoryKind> kind = ParseKind(read_costs.TextView(1));
      if (rows == nullptr || !kind) continue;  // impossible under the foreign keys and CHECKs
      std::vector<double>* v = *kind == TrajectoryKind::kSample   ? &rows->sample
                               : *kind == TrajectoryKind::kPolicy ? &rows->policy
                                                                  : &rows->test;
      Put(v, read_costs.Int(2), read_costs.Real(3));
    }
    if (rc != SQLITE_DONE) return SqliteError("reading trajectory costs");
  }
  {
    Statement& q = read_conditions;
    ScopedReset reset(q);
    bind(q);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) {
      LegacyRows* rows = rows_of(q.Int(0));
      if (rows == nullptr) continue;
      const auto m = static_cast<std::size_t>(q.Int(1));
      if (rows->conditions.size() <= m) rows->conditions.resize(m + 1);
      farm::ConditionResult& c = rows->conditions[m];
      // NULL is NaN for the doubles (SQLite has no NaN), except the version-2 columns of a
      // version-1 row, which are unknown: absent.
      c.set_epsilon(q.Real(2));
      c.set_eta(q.Real(3));
      c.set_kl(q.Real(4));
      if (!rows->version_1) {
        c.set_step_mult(q.Real(5));
        c.set_predicted_improvement(q.Real(6));
        c.set_actual_improvement(q.Real(7));
        c.set_predicted_cost(q.Real(8));
      }
      if (auto v = q.OptInt(9)) c.set_dual_converged(*v != 0);
      if (auto v = q.OptInt(10)) c.set_dual_iterations(static_cast<int>(*v));
      if (auto v = q.OptInt(11)) c.set_pd_fixes(static_cast<int>(*v));
      if (auto v = q.OptInt(12)) c.set_dynamics_repairs(static_cast<int>(*v));
      if (!q.IsNull(13)) c.set_c_step_status(q.Text(13));
    }
    if (rc != SQLITE_DONE) return SqliteError("reading condition stats");
  }
  {
    ScopedReset reset(read_phases);
    bind(read_phases);
    int rc;
    while ((rc = read_phases.Step()) == SQLITE_ROW) {
      LegacyRows* rows = rows_of(read_phases.Int(0));
      if (rows != nullptr) rows->phases.emplace_back(read_phases.Text(1), read_phases.Real(2));
    }
    if (rc != SQLITE_DONE) return SqliteError("reading phase seconds");
  }
  if (with_distances) {
    ScopedReset reset(read_distances);
    bind(read_distances);
    int rc;
    while ((rc = read_distances.Step()) == SQLITE_ROW) {
      LegacyRows* rows = rows_of(read_distances.Int(0));
      std::optional<TrajectoryKind> kind = ParseKind(read_distances.TextView(1));
      if (rows == nullptr || !kind) continue;
      rows->curves[static_cast<int>(*kind)].emplace_back(
          static_cast<int>(read_distances.Int(2)),
          DecodeDistances(read_distances.BlobData(3), read_distances.BlobBytes(3)));
    }
    if (rc != SQLITE_DONE) return SqliteError("reading distance curves");
  }
  for (StoredIteration& it : *out) {
    if (!it.from_legacy_rows) continue;
    LegacyRows& rows = legacy[it.result.iteration()];
    // sample_count is the row's own count; a missing cost row reads as NaN, as before.
    if (static_cast<int>(rows.sample.size()) < rows.sample_count) {
      rows.sample.resize(static_cast<std::size_t>(rows.sample_count),
                         std::numeric_limits<double>::quiet_NaN());
    }
    Rebuild(rows, &it.result);
  }
  return Status::Ok();
}

// ---- StoreReader -------------------------------------------------------------------------------

StoreReader::StoreReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
StoreReader::~StoreReader() = default;

Status StoreReader::Open(const std::string& path, const ReaderOptions& options,
                         std::unique_ptr<StoreReader>* reader) {
  auto impl = std::make_unique<Impl>();
  impl->conn = std::make_unique<internal::Connection>();
  Status s = internal::OpenForReading(path, options, impl->conn.get(), &impl->mode);
  if (s.ok()) s = impl->PrepareAll();
  if (!s.ok()) return s;
  reader->reset(new StoreReader(std::move(impl)));
  return Status::Ok();
}

ReadMode StoreReader::mode() const { return impl_->mode; }
int StoreReader::schema_version() const { return impl_->conn->schema_version; }

Status StoreReader::ActiveJobs(std::vector<ActiveJob>* jobs) {
  Impl& im = *impl_;
  jobs->clear();
  ScopedReset reset(im.active_jobs);
  int rc;
  while ((rc = im.active_jobs.Step()) == SQLITE_ROW) {
    ActiveJob j;
    j.job_id = im.active_jobs.Text(0);
    j.position = {im.active_jobs.Int(1), im.active_jobs.Int(2), im.active_jobs.Int(3)};
    j.state = ParseJobState(im.active_jobs.Text(4)).value_or(JobState::kQueued);
    j.current_attempt = static_cast<int>(im.active_jobs.Int(5));
    j.attempts_used = static_cast<int>(im.active_jobs.Int(6));
    j.max_attempts = static_cast<int>(im.active_jobs.Int(7));
    j.worker = im.active_jobs.Text(8);
    jobs->push_back(std::move(j));
  }
  if (rc != SQLITE_DONE) return im.SqliteError("reading active jobs");
  return Status::Ok();
}

Status StoreReader::ExperimentStatuses(const std::string& sweep, std::vector<ExperimentStatus>* out,
                                       std::vector<JobDetail>* running) {
  out->clear();
  std::map<std::pair<std::string, std::string>, std::size_t> index;  // (sweep, experiment)
  {
    Statement& q = impl_->experiment_counts;
    ScopedReset reset(q);
    q.Bind(1, sweep);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) {
      std::string sweep_name = q.Text(0), experiment = q.Text(1);
      if (out->empty() || out->back().sweep != sweep_name || out->back().experiment != experiment) {
        index[{sweep_name, experiment}] = out->size();
        out->push_back(ExperimentStatus{
            std::move(sweep_name), std::move(experiment), q.Text(2), 0, 0, 0, 0, 0, {}, q.Text(5)});
      }
      ExperimentStatus& e = out->back();
      e.any_job_id = std::min(e.any_job_id, q.Text(5));
      const int count = static_cast<int>(q.Int(4));
      switch (ParseJobState(q.Text(3)).value_or(JobState::kFailed)) {
        case JobState::kDone: e.done += count; break;
        case JobState::kRunning: e.running += count; break;
        case JobState::kQueued: e.queued += count; break;
        case JobState::kFailed: e.failed += count; break;
        case JobState::kCancelled: e.cancelled += count; break;
      }
    }
    if (rc != SQLITE_DONE) return impl_->SqliteError("counting jobs");
  }
  std::vector<JobDetail> own;
  std::vector<JobDetail>& details = running != nullptr ? *running : own;
  if (Status s = impl_->Details(sweep, "", "", &details, nullptr, nullptr, true); !s.ok()) return s;
  for (const JobDetail& d : details) {  // by seed within each experiment
    const auto it = index.find({d.sweep, d.experiment});
    if (it != index.end())
      (*out)[it->second].running_iterations.emplace_back(d.seed, d.last_iteration);
  }
  return Status::Ok();
}

Status StoreReader::JobDetails(const std::string& sweep, const std::string& experiment,
                               std::vector<JobDetail>* out) {
  return impl_->Details(sweep, experiment, "", out, nullptr, nullptr, false);
}

Status StoreReader::FindJob(const std::string& job_id, JobDetail* out) {
  std::string hex;
  if (!NormalizeJobHex(job_id, &hex)) {
    return Status::Error(Code::kInvalidArgument, "'" + job_id + "' is not a hexadecimal job id");
  }
  std::vector<JobDetail> details;
  Status s = impl_->Details("", "", hex, &details, nullptr, nullptr);
  if (!s.ok()) return s;
  if (details.empty()) return Status::Error(Code::kNotFound, "no job " + hex);
  *out = details.front();
  return Status::Ok();
}

Status StoreReader::SweepTexts(const std::string& sweep,
                               std::vector<std::pair<std::string, std::string>>* out) {
  out->clear();
  Statement q;
  if (q.Prepare(
          impl_->conn->db,
          "SELECT name, file_text FROM sweeps WHERE ?1 = '' OR name = ?1 ORDER BY sweep_id") !=
      SQLITE_OK) {
    return impl_->SqliteError("reading sweeps");
  }
  q.Bind(1, sweep);
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) out->emplace_back(q.Text(0), q.Text(1));
  if (rc != SQLITE_DONE) return impl_->SqliteError("reading sweeps");
  if (!sweep.empty() && out->empty())
    return Status::Error(Status::Code::kNotFound, "no sweep named '" + sweep + "'");
  return Status::Ok();
}

Status StoreReader::JobConfigText(const std::string& job_id, std::string* text) {
  std::string hex;
  if (!NormalizeJobHex(job_id, &hex)) {
    return Status::Error(Code::kInvalidArgument, "'" + job_id + "' is not a hexadecimal job id");
  }
  Statement& q = impl_->job_config_text;
  ScopedReset reset(q);
  q.Bind(1, hex);
  const int rc = q.Step();
  if (rc == SQLITE_DONE) return Status::Error(Code::kNotFound, "no job " + hex);
  if (rc != SQLITE_ROW) return impl_->SqliteError("reading the configuration of job " + hex);
  *text = q.Text(0);
  return Status::Ok();
}

Status StoreReader::Settings(ConnectionSettings* out) {
  // Plain PRAGMA statements: not every pragma is available as a table-valued function.
  auto read = [&](const char* sql, std::string* text) -> Status {
    Statement q;
    if (q.Prepare(impl_->conn->db, sql) != SQLITE_OK || q.Step() != SQLITE_ROW) {
      return impl_->SqliteError(std::string("reading ") + sql);
    }
    *text = q.Text(0);
    return Status::Ok();
  };
  std::string synchronous, timeout, foreign_keys, version;
  Status s = read("PRAGMA journal_mode", &out->journal_mode);
  if (s.ok()) s = read("PRAGMA synchronous", &synchronous);
  if (s.ok()) s = read("PRAGMA busy_timeout", &timeout);
  if (s.ok()) s = read("PRAGMA foreign_keys", &foreign_keys);
  if (s.ok()) s = read("SELECT value FROM schema_info WHERE key = 'schema_version'", &version);
  if (!s.ok()) return s;
  out->synchronous = std::atoi(synchronous.c_str());
  out->busy_timeout_ms = std::atoi(timeout.c_str());
  out->foreign_keys = foreign_keys == "1";
  out->schema_version = std::atoi(version.c_str());
  return Status::Ok();
}

Status StoreReader::Attempts(const std::string& job_id, std::vector<AttemptRecord>* out) {
  out->clear();
  JobRow row;
  if (Status s = impl_->LoadJob(job_id, &row); !s.ok()) return s;
  Statement& q = impl_->attempts;
  ScopedReset reset(q);
  q.Bind(1, row.rowid);
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    AttemptRecord a;
    a.attempt = static_cast<int>(q.Int(0));
    a.worker = q.Text(1);
    a.host = q.Text(2);
    a.started_ms = q.Int(3);
    a.ended_ms = q.OptInt(4);
    a.outcome = ParseOutcome(q.Text(5)).value_or(AttemptOutcome::kFailed);
    a.error = q.Text(6);
    a.software_version = q.Text(7);
    a.iterations = static_cast<int>(q.Int(8));
    a.compute_level = q.Text(9);
    out->push_back(std::move(a));
  }
  if (rc != SQLITE_DONE) return impl_->SqliteError("reading attempts");
  return Status::Ok();
}

Status StoreReader::Workers(std::vector<WorkerRecord>* out) {
  out->clear();
  Statement& q = impl_->workers;
  ScopedReset reset(q);
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    out->push_back(
        {q.Text(0), q.Text(1), static_cast<int>(q.Int(2)), q.Int(3), q.Int(4), q.Text(5)});
  }
  if (rc != SQLITE_DONE) return impl_->SqliteError("reading workers");
  return Status::Ok();
}

Status StoreReader::Activity(const std::string& sweep, TimeMs since_ms, SweepActivity* out) {
  *out = SweepActivity();
  Statement& q = impl_->activity;
  ScopedReset reset(q);
  q.Bind(1, sweep);
  q.Bind(2, since_ms);
  if (q.Step() != SQLITE_ROW) return impl_->SqliteError("reading the activity of sweep " + sweep);
  out->iterations_since = q.Int(0);
  out->first_since_ms = q.OptInt(1);
  out->last_ms = q.OptInt(2);
  return Status::Ok();
}

Status StoreReader::DataVersion(std::int64_t* out) {
  Statement& q = impl_->data_version;
  ScopedReset reset(q);
  if (q.Step() != SQLITE_ROW) return impl_->SqliteError("reading PRAGMA data_version");
  *out = q.Int(0);
  return Status::Ok();
}

Status StoreReader::CompletedRuns(const std::string& sweep, const std::string& experiment,
                                  bool with_distances, std::vector<CompletedRun>* out) {
  out->clear();
  std::vector<JobDetail> details;
  std::vector<std::int64_t> rowids;
  std::vector<std::string> paper_codes;
  Status s = impl_->Details(sweep, experiment, "", &details, &rowids, &paper_codes);
  if (!s.ok()) return s;
  for (size_t i = 0; i < details.size(); ++i) {
    const JobDetail& d = details[i];
    if (d.state != JobState::kDone) continue;
    // A done job's current attempt is the one that completed it (Complete requires it), so this is
    // the "curve of the COMPLETED attempt"; rows of lost attempts stay in the file but not here.
    CompletedRun run{d.sweep, d.experiment, paper_codes[i], d.seed, d.job_id, d.current_attempt,
                     {}};
    s = impl_->ReadAttempt(rowids[i], d.current_attempt, 0, with_distances, &run.iterations);
    if (!s.ok()) return s;
    out->push_back(std::move(run));
  }
  return Status::Ok();
}

Status StoreReader::AttemptIterations(const std::string& job_id, int attempt, bool with_distances,
                                      std::vector<StoredIteration>* out) {
  JobRow row;
  Status s = impl_->LoadJob(job_id, &row);
  if (!s.ok()) return s;
  return impl_->ReadAttempt(row.rowid, attempt, 0, with_distances, out);
}

Status StoreReader::Iteration(const std::string& job_id, int attempt, int iteration,
                              StoredIteration* out) {
  JobRow row;
  Status s = impl_->LoadJob(job_id, &row);
  if (!s.ok()) return s;
  if (iteration < 1) return Status::Error(Code::kInvalidArgument, "iterations start at 1");
  std::vector<StoredIteration> one;
  if (s = impl_->ReadAttempt(row.rowid, attempt, iteration, true, &one); !s.ok()) return s;
  if (one.empty()) {
    return Status::Error(Code::kNotFound, "job " + job_id + " attempt " + std::to_string(attempt) +
                                              " has no iteration " + std::to_string(iteration));
  }
  *out = std::move(one.front());
  return Status::Ok();
}

}  // namespace gps::store
