#include "gps/store/results_store.h"

#include <sqlite3.h>
#include <sys/stat.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <set>
#include <string_view>
#include <tuple>
#include <utility>

#include "schema.sql.h"

namespace gps::store {

const char* ToString(JobState state) {
  switch (state) {
    case JobState::kQueued: return "queued";
    case JobState::kRunning: return "running";
    case JobState::kDone: return "done";
    case JobState::kFailed: return "failed";
    case JobState::kCancelled: return "cancelled";
  }
  return "?";
}

const char* ToString(AttemptOutcome outcome) {
  switch (outcome) {
    case AttemptOutcome::kRunning: return "running";
    case AttemptOutcome::kCompleted: return "completed";
    case AttemptOutcome::kLost: return "lost";
    case AttemptOutcome::kFailed: return "failed";
    case AttemptOutcome::kHandedBack: return "handed_back";
    case AttemptOutcome::kCancelled: return "cancelled";
  }
  return "?";
}

const char* ToString(TrajectoryKind kind) {
  switch (kind) {
    case TrajectoryKind::kSample: return "sample";
    case TrajectoryKind::kPolicy: return "policy";
    case TrajectoryKind::kTest: return "test";
  }
  return "?";
}

namespace {

using Code = Status::Code;

std::optional<JobState> ParseJobState(std::string_view text) {
  for (JobState s : {JobState::kQueued, JobState::kRunning, JobState::kDone, JobState::kFailed,
                     JobState::kCancelled}) {
    if (text == ToString(s)) return s;
  }
  return std::nullopt;
}

std::optional<AttemptOutcome> ParseOutcome(std::string_view text) {
  for (AttemptOutcome o :
       {AttemptOutcome::kRunning, AttemptOutcome::kCompleted, AttemptOutcome::kLost,
        AttemptOutcome::kFailed, AttemptOutcome::kHandedBack, AttemptOutcome::kCancelled}) {
    if (text == ToString(o)) return o;
  }
  return std::nullopt;
}

std::optional<TrajectoryKind> ParseKind(std::string_view text) {
  for (TrajectoryKind k :
       {TrajectoryKind::kSample, TrajectoryKind::kPolicy, TrajectoryKind::kTest}) {
    if (text == ToString(k)) return k;
  }
  return std::nullopt;
}

// Job ids are compared in lower case so that "AB12.." and "ab12.." are one job.
bool NormalizeJobHex(const std::string& in, std::string* out) {
  if (in.size() < 12 || in.size() > 128) return false;
  out->resize(in.size());
  for (size_t i = 0; i < in.size(); ++i) {
    char c = in[i];
    if (c >= 'A' && c <= 'F') c = static_cast<char>(c - 'A' + 'a');
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    (*out)[i] = c;
  }
  return true;
}

// One prepared statement, reset after every use so it can be reused (prepared once per connection).
class Statement {
 public:
  Statement() = default;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement() { sqlite3_finalize(stmt_); }

  int Prepare(sqlite3* db, const char* sql) {
    return sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt_, nullptr);
  }
  // Binding is 1-based like SQLite's own parameters.
  void Bind(int i, std::int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  void Bind(int i, int v) { sqlite3_bind_int64(stmt_, i, v); }
  // NaN binds as NULL (SQLite would do the same implicitly; being explicit documents it).
  void Bind(int i, double v) {
    if (std::isnan(v)) {
      sqlite3_bind_null(stmt_, i);
    } else {
      sqlite3_bind_double(stmt_, i, v);
    }
  }
  void Bind(int i, const std::string& v) {
    sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void Bind(int i, const char* v) { sqlite3_bind_text(stmt_, i, v, -1, SQLITE_STATIC); }
  void BindOptionalText(int i, const std::string& v) {
    if (v.empty()) {
      sqlite3_bind_null(stmt_, i);
    } else {
      Bind(i, v);
    }
  }
  void BindNull(int i) { sqlite3_bind_null(stmt_, i); }
  void BindOptional(int i, std::optional<int> v) {
    if (v) {
      Bind(i, *v);
    } else {
      BindNull(i);
    }
  }
  void BindBlob(int i, const std::string& bytes) {
    sqlite3_bind_blob(stmt_, i, bytes.data(), static_cast<int>(bytes.size()), SQLITE_TRANSIENT);
  }
  // SQLITE_ROW, SQLITE_DONE or an error code.
  int Step() { return sqlite3_step(stmt_); }
  void Reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }

  std::int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  bool IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  double Real(int col) const {
    return IsNull(col) ? std::numeric_limits<double>::quiet_NaN()
                       : sqlite3_column_double(stmt_, col);
  }
  std::optional<std::int64_t> OptInt(int col) const {
    if (IsNull(col)) return std::nullopt;
    return Int(col);
  }
  std::string Text(int col) const {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    if (p == nullptr) return {};
    return std::string(reinterpret_cast<const char*>(p),
                       static_cast<size_t>(sqlite3_column_bytes(stmt_, col)));
  }
  // The text without a copy; valid until the next Step or Reset.
  std::string_view TextView(int col) const {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    if (p == nullptr) return {};
    return {reinterpret_cast<const char*>(p),
            static_cast<size_t>(sqlite3_column_bytes(stmt_, col))};
  }
  const void* BlobData(int col) const { return sqlite3_column_blob(stmt_, col); }
  int BlobBytes(int col) const { return sqlite3_column_bytes(stmt_, col); }

 private:
  sqlite3_stmt* stmt_ = nullptr;
};

// Resets a statement on scope exit, so early returns never leave it mid-step.
class ScopedReset {
 public:
  explicit ScopedReset(Statement& s) : s_(s) {}
  ~ScopedReset() { s_.Reset(); }
  ScopedReset(const ScopedReset&) = delete;
  ScopedReset& operator=(const ScopedReset&) = delete;

 private:
  Statement& s_;
};

// The SQL of every reused statement. Parameters are numbered to keep call sites readable.
constexpr const char* kFindJobSql =
    "SELECT job_id, state, current_attempt, attempts_used, max_attempts FROM jobs WHERE job_hex = ?1";
constexpr const char* kFindSweepSql = "SELECT sweep_id FROM sweeps WHERE name = ?1";
constexpr const char* kInsertSweepSql =
    "INSERT INTO sweeps(name, file_text, spec_hash, created_ms, updated_ms) VALUES(?1, ?2, ?3, ?4, ?4)";
constexpr const char* kUpdateSweepSql =
    "UPDATE sweeps SET file_text = ?2, spec_hash = ?3, updated_ms = ?4 WHERE sweep_id = ?1";
constexpr const char* kInsertSubmissionSql =
    "INSERT INTO submissions(sweep_id, submitted_ms, spec_hash, file_text, new_jobs, existing_jobs) "
    "VALUES(?1, ?2, ?3, ?4, ?5, ?6)";
constexpr const char* kFindExperimentSql =
    "SELECT experiment_id, config_hash FROM experiments WHERE sweep_id = ?1 AND name = ?2";
constexpr const char* kInsertExperimentSql =
    "INSERT INTO experiments(sweep_id, name, paper_code, config_text, config_hash) "
    "VALUES(?1, ?2, ?3, ?4, ?5)";
constexpr const char* kInsertJobSql =
    "INSERT INTO jobs(job_hex, experiment_id, seed, state, max_attempts, queued_ms) "
    "VALUES(?1, ?2, ?3, 'queued', ?4, ?5)";
constexpr const char* kFindMembershipSql =
    "SELECT job_id FROM experiment_jobs WHERE experiment_id = ?1 AND seed = ?2";
constexpr const char* kInsertMembershipSql =
    "INSERT INTO experiment_jobs(experiment_id, seed, job_id) VALUES(?1, ?2, ?3)";
constexpr const char* kUpsertWorkerSql =
    "INSERT INTO workers(name, host, slots, first_seen_ms, last_seen_ms, software_version) "
    "VALUES(?1, ?2, ?3, ?4, ?4, ?5) "
    "ON CONFLICT(name) DO UPDATE SET host = excluded.host, slots = excluded.slots, "
    "last_seen_ms = excluded.last_seen_ms, software_version = excluded.software_version";
constexpr const char* kGrantJobSql =
    "UPDATE jobs SET state = 'running', current_attempt = ?2, attempts_used = attempts_used + 1, "
    "worker = ?3, lease_expiry_ms = ?4, started_ms = COALESCE(started_ms, ?5) WHERE job_id = ?1";
constexpr const char* kInsertAttemptSql =
    "INSERT INTO attempts(job_id, attempt, worker, host, started_ms, outcome, software_version) "
    "VALUES(?1, ?2, ?3, (SELECT host FROM workers WHERE name = ?3), ?4, 'running', "
    "(SELECT software_version FROM workers WHERE name = ?3))";
constexpr const char* kEndAttemptSql =
    "UPDATE attempts SET outcome = ?3, error = ?4, ended_ms = ?5 WHERE job_id = ?1 AND attempt = ?2";
constexpr const char* kFinishJobSql =
    "UPDATE jobs SET state = ?2, worker = NULL, lease_expiry_ms = NULL, finished_ms = ?3, error = ?4 "
    "WHERE job_id = ?1";
constexpr const char* kRequeueJobSql =
    "UPDATE jobs SET state = 'queued', worker = NULL, lease_expiry_ms = NULL, "
    "attempts_used = attempts_used - ?2 WHERE job_id = ?1";
constexpr const char* kAttemptHistorySql =
    "SELECT attempt, worker, outcome, error FROM attempts WHERE job_id = ?1 ORDER BY attempt";
constexpr const char* kInsertIterationSql =
    "INSERT INTO iterations(job_id, attempt, iteration, sampler, anchor, sample_count, "
    "sample_unstable, policy_unstable, test_unstable, step_mult, predicted_improvement, "
    "actual_improvement, seconds, received_ms, demonstration_cost, s_step, s_step_loss_before, "
    "s_step_loss_after) "
    "VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18) "
    "ON CONFLICT DO NOTHING";
constexpr const char* kInsertCostSql =
    "INSERT INTO trajectory_costs(job_id, attempt, iteration, kind, idx, cost) "
    "VALUES(?1, ?2, ?3, ?4, ?5, ?6)";
constexpr const char* kInsertConditionSql =
    "INSERT INTO condition_stats(job_id, attempt, iteration, condition_index, epsilon, eta, kl, "
    "step_mult, predicted_improvement, actual_improvement, predicted_cost, dual_converged, "
    "dual_iterations, pd_fixes, dynamics_repairs, c_step_status) "
    "VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16)";
constexpr const char* kInsertPhaseSql =
    "INSERT INTO phase_seconds(job_id, attempt, iteration, phase, position, seconds) "
    "VALUES(?1, ?2, ?3, ?4, ?5, ?6)";
constexpr const char* kInsertDistanceSql =
    "INSERT INTO trajectory_distances(job_id, attempt, iteration, kind, idx, steps, "
    "final_distance_m, max_distance_m, distances) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)";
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
// One job by ?1 = job hex. A separate statement so that SQLite can use the job_hex index (an
// "?x = '' OR" filter defeats it and scanned every job of the store on each grant and finish).
constexpr const char* kJobConfigTextSql =
    "SELECT e.config_text FROM jobs j JOIN experiments e ON e.experiment_id = j.experiment_id "
    "WHERE j.job_hex = ?1";
constexpr const char* kJobDetailsByHexSql =
    GPS_JOB_DETAILS_SELECT "WHERE j.job_hex = ?1 ORDER BY s.sweep_id, e.experiment_id, ej.seed";
#undef GPS_JOB_DETAILS_SELECT
constexpr const char* kCancelCandidatesSql =
    "SELECT DISTINCT j.job_id, j.job_hex, j.state, j.current_attempt, j.worker "
    "FROM experiment_jobs ej JOIN experiments e ON e.experiment_id = ej.experiment_id "
    "JOIN sweeps s ON s.sweep_id = e.sweep_id JOIN jobs j ON j.job_id = ej.job_id "
    "WHERE s.name = ?1 AND j.state IN ('queued', 'running') ORDER BY j.job_id";
constexpr const char* kReadIterationsSql =
    "SELECT iteration, sampler, anchor, sample_unstable, policy_unstable, test_unstable, step_mult, "
    "predicted_improvement, actual_improvement, seconds, demonstration_cost, s_step, "
    "s_step_loss_before, s_step_loss_after FROM iterations "
    "WHERE job_id = ?1 AND attempt = ?2 ORDER BY iteration";
constexpr const char* kReadCostsSql =
    "SELECT iteration, kind, idx, cost FROM trajectory_costs WHERE job_id = ?1 AND attempt = ?2";
constexpr const char* kReadConditionsSql =
    "SELECT iteration, condition_index, epsilon, eta, kl, step_mult, predicted_improvement, "
    "actual_improvement, predicted_cost, dual_converged, dual_iterations, pd_fixes, "
    "dynamics_repairs, c_step_status FROM condition_stats "
    "WHERE job_id = ?1 AND attempt = ?2";
constexpr const char* kReadPhasesSql =
    "SELECT iteration, phase, seconds FROM phase_seconds WHERE job_id = ?1 AND attempt = ?2 "
    "ORDER BY iteration, position";
constexpr const char* kAttemptsSql =
    "SELECT a.attempt, a.worker, a.host, a.started_ms, a.ended_ms, a.outcome, a.error, "
    "a.software_version, (SELECT count(*) FROM iterations i WHERE i.job_id = a.job_id AND "
    "i.attempt = a.attempt) FROM attempts a WHERE a.job_id = ?1 ORDER BY a.attempt";
constexpr const char* kDistancesAtSql =
    "SELECT kind, idx, distances FROM trajectory_distances WHERE job_id = ?1 AND attempt = ?2 "
    "AND iteration = ?3 ORDER BY kind, idx";
constexpr const char* kWorkersSql =
    "SELECT name, host, slots, first_seen_ms, last_seen_ms, software_version FROM workers "
    "ORDER BY name";
// The sweep's jobs as a set: two experiments of one sweep may share a job (equal configurations).
constexpr const char* kActivitySql =
    "SELECT count(*) FILTER (WHERE received_ms >= ?2), min(received_ms) FILTER (WHERE "
    "received_ms >= ?2), max(received_ms) FROM iterations WHERE job_id IN (SELECT ej.job_id "
    "FROM experiment_jobs ej JOIN experiments e ON e.experiment_id = ej.experiment_id "
    "JOIN sweeps s ON s.sweep_id = e.sweep_id WHERE s.name = ?1)";
constexpr const char* kReadDistancesSql =
    "SELECT iteration, kind, idx, distances FROM trajectory_distances "
    "WHERE job_id = ?1 AND attempt = ?2 ORDER BY iteration, kind, idx";

struct JobRow {
  std::int64_t rowid = 0;
  JobState state = JobState::kQueued;
  int current_attempt = 0;
  int attempts_used = 0;
  int max_attempts = 0;
};

Status ValidateRecord(const IterationRecord& r) {
  auto bad = [&](const std::string& what) {
    return Status::Error(Code::kInvalidArgument,
                         "iteration " + std::to_string(r.iteration) + ": " + what);
  };
  if (r.iteration < 1) return bad("iteration numbers start at 1");
  // The imitation baselines (worker/imitation) sample with the demonstrator or a mixture and have
  // no anchor ("none") and so no step multiplier (NaN, stored as NULL).
  if (r.sampler != "sub" && r.sampler != "global" && r.sampler != "demonstrator" &&
      r.sampler != "mixture") {
    return bad("sampler must be \"sub\", \"global\", \"demonstrator\" or \"mixture\"");
  }
  if (r.anchor != "sub" && r.anchor != "global" && r.anchor != "none")
    return bad("anchor must be \"sub\", \"global\" or \"none\"");
  if (r.sample_unstable < 0 || r.sample_unstable > static_cast<int>(r.sample_cost.size())) {
    return bad("sample_unstable outside [0, number of samples]");
  }
  if (r.policy_unstable < 0 || r.policy_unstable > static_cast<int>(r.policy_cost.size())) {
    return bad("policy_unstable outside [0, number of policy costs]");
  }
  if (r.test_unstable &&
      (*r.test_unstable < 0 || *r.test_unstable > static_cast<int>(r.test_cost.size()))) {
    return bad("test_unstable outside [0, number of test costs]");
  }
  for (const ConditionRecord& c : r.conditions) {
    for (const std::optional<int>* count : {&c.dual_iterations, &c.pd_fixes, &c.dynamics_repairs}) {
      if (*count && **count < 0)
        return bad("dual_iterations, pd_fixes and dynamics_repairs must be >= 0");
    }
  }
  if ((std::isnan(r.step_mult) && r.anchor != "none") || std::isnan(r.seconds_total))
    return bad("step_mult or seconds is NaN");
  std::set<std::string> phases;
  for (const auto& [phase, seconds] : r.phase_seconds) {
    if (phase.empty() || !phases.insert(phase).second)
      return bad("phase names must be unique and non-empty");
    if (std::isnan(seconds)) return bad("phase '" + phase + "' has NaN seconds");
  }
  std::set<std::pair<int, int>> curves;
  for (const DistanceCurve& c : r.distances) {
    if (c.index < 0 || !curves.insert({static_cast<int>(c.kind), c.index}).second) {
      return bad("distance curves must have unique non-negative (kind, index)");
    }
  }
  return Status::Ok();
}

}  // namespace

std::string EncodeDistances(const std::vector<double>& distances_m) {
  std::string bytes(distances_m.size() * 8, '\0');
  for (size_t i = 0; i < distances_m.size(); ++i) {
    std::uint64_t bits = std::bit_cast<std::uint64_t>(distances_m[i]);
    for (int b = 0; b < 8; ++b) bytes[i * 8 + b] = static_cast<char>((bits >> (8 * b)) & 0xFF);
  }
  return bytes;
}

std::vector<double> DecodeDistances(const void* data, int bytes) {
  const auto* p = static_cast<const unsigned char*>(data);
  std::vector<double> out(static_cast<size_t>(bytes / 8));
  for (size_t i = 0; i < out.size(); ++i) {
    std::uint64_t bits = 0;
    for (int b = 0; b < 8; ++b) bits |= static_cast<std::uint64_t>(p[i * 8 + b]) << (8 * b);
    out[i] = std::bit_cast<double>(bits);
  }
  return out;
}

struct ResultsStore::Impl {
  sqlite3* db = nullptr;
  std::string path;
  StoreOptions options;

  Statement find_job, find_sweep, insert_sweep, update_sweep, insert_submission, find_experiment,
      insert_experiment, insert_job, find_membership, insert_membership, upsert_worker, grant_job,
      insert_attempt, end_attempt, finish_job, requeue_job, attempt_history, insert_iteration,
      insert_cost, insert_condition, insert_phase, insert_distance, active_jobs, job_details,
      job_details_by_hex, cancel_candidates, read_iterations, read_costs, read_conditions,
      read_phases, read_distances, job_config_text, attempts, distances_at, workers, activity,
      data_version;

  ~Impl() {
    // Statements must be finalized before the connection closes; the members' destructors run after
    // this body, so close with sqlite3_close_v2, which defers until they are gone.
    if (db != nullptr) sqlite3_close_v2(db);
  }

  Status SqliteError(const std::string& what) const {
    return Status::Error(Code::kIoError, path + ": " + what + ": " + sqlite3_errmsg(db));
  }

  Status Exec(const char* sql) {
    char* err = nullptr;
    if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
      std::string message = err != nullptr ? err : sqlite3_errmsg(db);
      sqlite3_free(err);
      return Status::Error(Code::kIoError, path + ": " + sql + ": " + message);
    }
    return Status::Ok();
  }

  // Runs a statement that returns no rows (or whose rows are ignored).
  Status Run(Statement& s, const char* what) {
    ScopedReset reset(s);
    int rc = s.Step();
    while (rc == SQLITE_ROW) rc = s.Step();
    if (rc != SQLITE_DONE) return SqliteError(what);
    return Status::Ok();
  }

  Status PrepareAll() {
    const std::pair<Statement*, const char*> all[] = {
        {&find_job, kFindJobSql},
        {&find_sweep, kFindSweepSql},
        {&insert_sweep, kInsertSweepSql},
        {&update_sweep, kUpdateSweepSql},
        {&insert_submission, kInsertSubmissionSql},
        {&find_experiment, kFindExperimentSql},
        {&insert_experiment, kInsertExperimentSql},
        {&insert_job, kInsertJobSql},
        {&find_membership, kFindMembershipSql},
        {&insert_membership, kInsertMembershipSql},
        {&upsert_worker, kUpsertWorkerSql},
        {&grant_job, kGrantJobSql},
        {&insert_attempt, kInsertAttemptSql},
        {&end_attempt, kEndAttemptSql},
        {&finish_job, kFinishJobSql},
        {&requeue_job, kRequeueJobSql},
        {&attempt_history, kAttemptHistorySql},
        {&insert_iteration, kInsertIterationSql},
        {&insert_cost, kInsertCostSql},
        {&insert_condition, kInsertConditionSql},
        {&insert_phase, kInsertPhaseSql},
        {&insert_distance, kInsertDistanceSql},
        {&active_jobs, kActiveJobsSql},
        {&job_details, kJobDetailsSql},
        {&job_details_by_hex, kJobDetailsByHexSql},
        {&job_config_text, kJobConfigTextSql},
        {&cancel_candidates, kCancelCandidatesSql},
        {&read_iterations, kReadIterationsSql},
        {&read_costs, kReadCostsSql},
        {&read_conditions, kReadConditionsSql},
        {&read_phases, kReadPhasesSql},
        {&read_distances, kReadDistancesSql},
        {&attempts, kAttemptsSql},
        {&distances_at, kDistancesAtSql},
        {&workers, kWorkersSql},
        {&activity, kActivitySql},
        {&data_version, "PRAGMA data_version"},
    };
    for (const auto& [stmt, sql] : all) {
      if (stmt->Prepare(db, sql) != SQLITE_OK) return SqliteError(std::string("preparing ") + sql);
    }
    return Status::Ok();
  }

  // Looks a job up by its hex id; kNotFound if absent.
  Status LoadJob(const std::string& job_hex, JobRow* row) {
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

  // The job's running attempt must be `attempt`: the fence every attempt-scoped write passes.
  Status CheckRunningAttempt(const std::string& job_hex, int attempt, JobRow* row) {
    Status s = LoadJob(job_hex, row);
    if (!s.ok()) return s;
    if (row->state != JobState::kRunning || row->current_attempt != attempt) {
      return Status::Error(Code::kFenced, "job " + job_hex + " attempt " + std::to_string(attempt) +
                                              " is not its running attempt (current attempt " +
                                              std::to_string(row->current_attempt) + ", state " +
                                              ToString(row->state) + ")");
    }
    return Status::Ok();
  }

  // Runs `body` inside BEGIN IMMEDIATE ... COMMIT; rolls back if the body or the commit fails.
  template <typename Body>
  Status Transaction(Body&& body, bool with_test_hook = false) {
    // Every mutating call comes through here: one check keeps a read-only store read-only.
    if (options.read_only) {
      return Status::Error(Code::kWrongState, path + ": the store is open read-only");
    }
    Status s = Exec("BEGIN IMMEDIATE");
    if (!s.ok()) return s;
    s = body();
    if (s.ok()) {
      if (with_test_hook && options.before_commit_for_testing) options.before_commit_for_testing();
      s = Exec("COMMIT");
    }
    if (!s.ok() && !sqlite3_get_autocommit(db)) Exec("ROLLBACK");
    return s;
  }

  Status EndAttempt(std::int64_t job_rowid, int attempt, AttemptOutcome outcome,
                    const std::string& error, TimeMs now_ms) {
    end_attempt.Bind(1, job_rowid);
    end_attempt.Bind(2, attempt);
    end_attempt.Bind(3, ToString(outcome));
    end_attempt.BindOptionalText(4, error);
    end_attempt.Bind(5, now_ms);
    return Run(end_attempt, "ending attempt");
  }

  Status FinishJob(std::int64_t job_rowid, JobState state, TimeMs now_ms,
                   const std::string& error) {
    finish_job.Bind(1, job_rowid);
    finish_job.Bind(2, ToString(state));
    finish_job.Bind(3, now_ms);
    finish_job.BindOptionalText(4, error);
    return Run(finish_job, "finishing job");
  }

  // "attempt 1 on w1: lost: lease expired; attempt 2 on w2: failed: NaN" for jobs.error.
  Status AttemptHistory(std::int64_t job_rowid, std::string* summary) {
    ScopedReset reset(attempt_history);
    attempt_history.Bind(1, job_rowid);
    int rc;
    while ((rc = attempt_history.Step()) == SQLITE_ROW) {
      if (!summary->empty()) *summary += "; ";
      *summary += "attempt " + std::to_string(attempt_history.Int(0)) + " on " +
                  attempt_history.Text(1) + ": " + attempt_history.Text(2);
      if (!attempt_history.IsNull(3)) *summary += ": " + attempt_history.Text(3);
    }
    if (rc != SQLITE_DONE) return SqliteError("reading attempts");
    return Status::Ok();
  }

  Status InsertRecord(std::int64_t job_rowid, int attempt, const IterationRecord& r, TimeMs now_ms,
                      bool* inserted) {
    Statement& it = insert_iteration;
    it.Bind(1, job_rowid);
    it.Bind(2, attempt);
    it.Bind(3, r.iteration);
    it.Bind(4, r.sampler);
    it.Bind(5, r.anchor);
    it.Bind(6, static_cast<int>(r.sample_cost.size()));
    it.Bind(7, r.sample_unstable);
    it.Bind(8, r.policy_unstable);
    if (r.test_unstable) {
      it.Bind(9, *r.test_unstable);
    } else {
      it.BindNull(9);
    }
    it.Bind(10, r.step_mult);
    it.Bind(11, r.predicted_improvement);
    it.Bind(12, r.actual_improvement);
    it.Bind(13, r.seconds_total);
    it.Bind(14, now_ms);
    it.Bind(15, r.demonstration_cost ? 1 : 0);
    it.Bind(16, r.s_step ? 1 : 0);
    it.Bind(17, r.s_step_loss_before);
    it.Bind(18, r.s_step_loss_after);
    Status s = Run(it, "inserting iteration");
    if (!s.ok()) return s;
    // ON CONFLICT DO NOTHING changed no row: this iteration of this attempt is already stored, with
    // all its child rows (they were written in the same transaction), so the replay is skipped.
    *inserted = sqlite3_changes(db) == 1;
    if (!*inserted) return Status::Ok();

    auto bind_key = [&](Statement& st) {
      st.Bind(1, job_rowid);
      st.Bind(2, attempt);
      st.Bind(3, r.iteration);
    };
    const std::pair<TrajectoryKind, const std::vector<double>*> costs[] = {
        {TrajectoryKind::kSample, &r.sample_cost},
        {TrajectoryKind::kPolicy, &r.policy_cost},
        {TrajectoryKind::kTest, &r.test_cost}};
    for (const auto& [kind, values] : costs) {
      for (size_t i = 0; i < values->size(); ++i) {
        bind_key(insert_cost);
        insert_cost.Bind(4, ToString(kind));
        insert_cost.Bind(5, static_cast<int>(i));
        insert_cost.Bind(6, (*values)[i]);
        if (s = Run(insert_cost, "inserting trajectory cost"); !s.ok()) return s;
      }
    }
    for (size_t c = 0; c < r.conditions.size(); ++c) {
      const ConditionRecord& cr = r.conditions[c];
      Statement& st = insert_condition;
      bind_key(st);
      st.Bind(4, static_cast<int>(c));
      st.Bind(5, cr.epsilon);
      st.Bind(6, cr.eta);
      st.Bind(7, cr.kl);
      st.Bind(8, cr.step_mult);
      st.Bind(9, cr.predicted_improvement);
      st.Bind(10, cr.actual_improvement);
      st.Bind(11, cr.predicted_cost);
      st.BindOptional(
          12, cr.dual_converged ? std::optional<int>(*cr.dual_converged ? 1 : 0) : std::nullopt);
      st.BindOptional(13, cr.dual_iterations);
      st.BindOptional(14, cr.pd_fixes);
      st.BindOptional(15, cr.dynamics_repairs);
      st.BindOptionalText(16, cr.c_step_status);
      if (s = Run(st, "inserting condition stats"); !s.ok()) return s;
    }
    for (size_t p = 0; p < r.phase_seconds.size(); ++p) {
      bind_key(insert_phase);
      insert_phase.Bind(4, r.phase_seconds[p].first);
      insert_phase.Bind(5, static_cast<int>(p));
      insert_phase.Bind(6, r.phase_seconds[p].second);
      if (s = Run(insert_phase, "inserting phase seconds"); !s.ok()) return s;
    }
    for (const DistanceCurve& c : r.distances) {
      bind_key(insert_distance);
      insert_distance.Bind(4, ToString(c.kind));
      insert_distance.Bind(5, c.index);
      insert_distance.Bind(6, static_cast<int>(c.distances_m.size()));
      if (c.distances_m.empty()) {
        insert_distance.BindNull(7);
        insert_distance.BindNull(8);
      } else {
        insert_distance.Bind(7, c.distances_m.back());
        double max_d = -std::numeric_limits<double>::infinity();
        bool any_nan = false;
        for (double d : c.distances_m) {
          any_nan = any_nan || std::isnan(d);
          max_d = std::max(max_d, d);
        }
        insert_distance.Bind(8, any_nan ? std::numeric_limits<double>::quiet_NaN() : max_d);
      }
      insert_distance.BindBlob(9, EncodeDistances(c.distances_m));
      if (s = Run(insert_distance, "inserting distance curve"); !s.ok()) return s;
    }
    return Status::Ok();
  }

  // Reads all iterations of one attempt (with their arrays) in iteration order.
  // `with_details` false skips the per-condition and per-phase rows (curves need neither).
  Status ReadAttempt(std::int64_t job_rowid, int attempt, bool with_distances,
                     std::vector<IterationRecord>* out, bool with_details = true) {
    out->clear();
    {
      ScopedReset reset(read_iterations);
      read_iterations.Bind(1, job_rowid);
      read_iterations.Bind(2, attempt);
      int rc;
      while ((rc = read_iterations.Step()) == SQLITE_ROW) {
        IterationRecord r;
        r.iteration = static_cast<int>(read_iterations.Int(0));
        r.sampler = read_iterations.Text(1);
        r.anchor = read_iterations.Text(2);
        r.sample_unstable = static_cast<int>(read_iterations.Int(3));
        r.policy_unstable = static_cast<int>(read_iterations.Int(4));
        if (auto t = read_iterations.OptInt(5)) r.test_unstable = static_cast<int>(*t);
        r.step_mult = read_iterations.Real(6);
        r.predicted_improvement = read_iterations.Real(7);
        r.actual_improvement = read_iterations.Real(8);
        r.seconds_total = read_iterations.Real(9);
        r.demonstration_cost = read_iterations.OptInt(10).value_or(0) != 0;
        r.s_step = read_iterations.OptInt(11).value_or(0) != 0;
        r.s_step_loss_before = read_iterations.Real(12);
        r.s_step_loss_after = read_iterations.Real(13);
        out->push_back(std::move(r));
      }
      if (rc != SQLITE_DONE) return SqliteError("reading iterations");
    }
    auto find = [&](std::int64_t iteration) -> IterationRecord* {
      auto it = std::lower_bound(
          out->begin(), out->end(), iteration,
          [](const IterationRecord& r, std::int64_t i) { return r.iteration < i; });
      return (it != out->end() && it->iteration == iteration) ? &*it : nullptr;
    };
    auto put = [](std::vector<double>* v, std::int64_t idx, double value) {
      if (static_cast<std::int64_t>(v->size()) <= idx) {
        v->resize(static_cast<size_t>(idx + 1), std::numeric_limits<double>::quiet_NaN());
      }
      (*v)[static_cast<size_t>(idx)] = value;
    };
    {
      ScopedReset reset(read_costs);
      read_costs.Bind(1, job_rowid);
      read_costs.Bind(2, attempt);
      int rc;
      while ((rc = read_costs.Step()) == SQLITE_ROW) {
        IterationRecord* r = find(read_costs.Int(0));
        std::optional<TrajectoryKind> kind = ParseKind(read_costs.TextView(1));
        if (r == nullptr || !kind) continue;  // impossible under the foreign keys and CHECKs
        std::vector<double>* v = *kind == TrajectoryKind::kSample   ? &r->sample_cost
                                 : *kind == TrajectoryKind::kPolicy ? &r->policy_cost
                                                                    : &r->test_cost;
        put(v, read_costs.Int(2), read_costs.Real(3));
      }
      if (rc != SQLITE_DONE) return SqliteError("reading trajectory costs");
    }
    if (with_details) {
      ScopedReset reset(read_conditions);
      read_conditions.Bind(1, job_rowid);
      read_conditions.Bind(2, attempt);
      int rc;
      while ((rc = read_conditions.Step()) == SQLITE_ROW) {
        IterationRecord* r = find(read_conditions.Int(0));
        if (r == nullptr) continue;
        const Statement& q = read_conditions;
        const auto c = static_cast<size_t>(q.Int(1));
        if (r->conditions.size() <= c) r->conditions.resize(c + 1);
        ConditionRecord& cr = r->conditions[c];
        cr.epsilon = q.Real(2);
        cr.eta = q.Real(3);
        cr.kl = q.Real(4);
        cr.step_mult = q.Real(5);
        cr.predicted_improvement = q.Real(6);
        cr.actual_improvement = q.Real(7);
        cr.predicted_cost = q.Real(8);
        if (auto v = q.OptInt(9)) cr.dual_converged = *v != 0;
        auto opt_int = [&q](int col) -> std::optional<int> {
          if (auto v = q.OptInt(col)) return static_cast<int>(*v);
          return std::nullopt;
        };
        cr.dual_iterations = opt_int(10);
        cr.pd_fixes = opt_int(11);
        cr.dynamics_repairs = opt_int(12);
        cr.c_step_status = q.Text(13);
      }
      if (rc != SQLITE_DONE) return SqliteError("reading condition stats");
    }
    if (with_details) {
      ScopedReset reset(read_phases);
      read_phases.Bind(1, job_rowid);
      read_phases.Bind(2, attempt);
      int rc;
      while ((rc = read_phases.Step()) == SQLITE_ROW) {
        IterationRecord* r = find(read_phases.Int(0));
        if (r != nullptr) r->phase_seconds.emplace_back(read_phases.Text(1), read_phases.Real(2));
      }
      if (rc != SQLITE_DONE) return SqliteError("reading phase seconds");
    }
    if (with_distances) {
      ScopedReset reset(read_distances);
      read_distances.Bind(1, job_rowid);
      read_distances.Bind(2, attempt);
      int rc;
      while ((rc = read_distances.Step()) == SQLITE_ROW) {
        IterationRecord* r = find(read_distances.Int(0));
        std::optional<TrajectoryKind> kind = ParseKind(read_distances.TextView(1));
        if (r == nullptr || !kind) continue;
        DistanceCurve c;
        c.kind = *kind;
        c.index = static_cast<int>(read_distances.Int(2));
        c.distances_m = DecodeDistances(read_distances.BlobData(3), read_distances.BlobBytes(3));
        r->distances.push_back(std::move(c));
      }
      if (rc != SQLITE_DONE) return SqliteError("reading distance curves");
    }
    return Status::Ok();
  }

  // Rows of the detail query; the last column (the job's rowid) goes to `rowids` if given.
  Status Details(const std::string& sweep, const std::string& experiment,
                 const std::string& job_hex, std::vector<JobDetail>* out,
                 std::vector<std::int64_t>* rowids, std::vector<std::string>* paper_codes) {
    out->clear();
    // A job id, when given, is the whole filter (a job id names one job in every sweep).
    Statement& q = job_hex.empty() ? job_details : job_details_by_hex;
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

  Status CancelRows(
      const std::vector<std::tuple<std::int64_t, std::string, JobState, int, std::string>>& rows,
      TimeMs now_ms, std::vector<CancelledJob>* cancelled) {
    for (const auto& [rowid, hex, state, attempt, worker] : rows) {
      Status s;
      if (state == JobState::kRunning) {
        s = EndAttempt(rowid, attempt, AttemptOutcome::kCancelled, "cancelled by request", now_ms);
        if (!s.ok()) return s;
        cancelled->push_back({hex, attempt, worker});
      } else {
        cancelled->push_back({hex, 0, ""});
      }
      s = FinishJob(rowid, JobState::kCancelled, now_ms, "cancelled by request");
      if (!s.ok()) return s;
    }
    return Status::Ok();
  }
};

ResultsStore::ResultsStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ResultsStore::~ResultsStore() = default;

Status ResultsStore::Open(const std::string& path, const StoreOptions& options,
                          std::unique_ptr<ResultsStore>* store) {
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->options = options;
  const bool read_only = options.read_only;
  if (struct stat info{}; read_only && ::stat(path.c_str(), &info) != 0) {
    return Status::Error(Code::kNotFound, path + ": no store at this path");
  }
  int rc = sqlite3_open_v2(
      path.c_str(), &impl->db,
      (read_only ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
          SQLITE_OPEN_NOMUTEX,
      nullptr);
  if (rc != SQLITE_OK) {
    return Status::Error(
        Code::kIoError,
        path + ": cannot open: " + (impl->db ? sqlite3_errmsg(impl->db) : "out of memory"));
  }
  sqlite3_extended_result_codes(impl->db, 1);
  sqlite3_busy_timeout(impl->db, options.busy_timeout_ms);

  // Identify the file by reading only: nothing is written until we know it is ours (or empty).
  std::int64_t application_id = 0;
  std::int64_t table_count = 0;
  for (const auto& [query, value] :
       {std::pair<const char*, std::int64_t*>{"PRAGMA application_id", &application_id},
        {"SELECT count(*) FROM sqlite_schema", &table_count}}) {
    Statement probe;
    if (probe.Prepare(impl->db, query) != SQLITE_OK || probe.Step() != SQLITE_ROW) {
      return Status::Error(Code::kNotAStore, path + ": not a gpsfarm results store (SQLite: " +
                                                 sqlite3_errmsg(impl->db) + ")");
    }
    *value = probe.Int(0);
  }
  const bool fresh = application_id == 0 && table_count == 0;
  if (fresh && read_only) {
    return Status::Error(Code::kNotAStore, path +
                                               ": an empty file, not a gpsfarm results store "
                                               "(a read-only open creates nothing)");
  }
  if (!fresh && application_id != internal::kApplicationId) {
    char id[16];
    std::snprintf(id, sizeof id, "0x%08llx", static_cast<unsigned long long>(application_id));
    return Status::Error(Code::kNotAStore,
                         path +
                             ": not a gpsfarm results store (an SQLite database of another "
                             "application: application_id " +
                             id + ", " + std::to_string(table_count) +
                             " schema objects); refusing to touch it");
  }
  if (!fresh) {
    Statement version;
    if (version.Prepare(impl->db, "SELECT value FROM schema_info WHERE key = 'schema_version'") !=
            SQLITE_OK ||
        version.Step() != SQLITE_ROW) {
      return Status::Error(Code::kNotAStore, path +
                                                 ": gpsfarm store without a readable schema "
                                                 "version (damaged?): " +
                                                 sqlite3_errmsg(impl->db));
    }
    const std::string text = version.Text(0);
    version.Reset();
    if (text == "1" && read_only) {
      return Status::Error(Code::kSchemaMismatch,
                           path +
                               ": a version-1 store; a read-only open does not upgrade it to "
                               "version 2 (opening it once with the coordinator does)");
    }
    if (text == "1") {
      // Version 2 only adds nullable columns: upgrade in one transaction (all or nothing).
      Status up = impl->Exec(
          (std::string("BEGIN IMMEDIATE;") + internal::kUpgradeV1ToV2Sql + "COMMIT;").c_str());
      if (!up.ok()) {
        impl->Exec("ROLLBACK");
        return Status::Error(
            Code::kSchemaMismatch,
            path + ": upgrading store schema 1 to 2 failed (file unchanged): " + up.message());
      }
    } else if (text != std::to_string(kSchemaVersion)) {
      return Status::Error(Code::kSchemaMismatch,
                           path + ": store schema version " + text + " is not the version " +
                               std::to_string(kSchemaVersion) + " this gpsfarm understands" +
                               (std::atoi(text.c_str()) > kSchemaVersion
                                    ? " (written by a newer gpsfarm; upgrade to read it)"
                                    : "") +
                               "; the file was not modified");
    }
  }

  Status s;
  if (read_only) {
    // Journal mode and durability are the writer's settings; a reader only refuses to write. It
    // maps the file (reads without a copy per page: the dashboard reads whole curves).
    s = impl->Exec("PRAGMA query_only = ON");
    if (s.ok()) s = impl->Exec("PRAGMA mmap_size = 1073741824");
  } else {
    s = impl->Exec("PRAGMA journal_mode = WAL");
    if (s.ok()) s = impl->Exec("PRAGMA synchronous = FULL");
    if (s.ok()) s = impl->Exec("PRAGMA foreign_keys = ON");
  }
  if (s.ok()) s = impl->Exec("PRAGMA cache_size = -16000");
  if (!s.ok()) return s;
  if (fresh) {
    const std::string create =
        std::string("BEGIN IMMEDIATE;") + internal::kSchemaSql +
        "INSERT INTO schema_info VALUES('application', 'gpsfarm results store');"
        "INSERT INTO schema_info VALUES('schema_version', '" +
        std::to_string(kSchemaVersion) +
        "');"
        "PRAGMA application_id = " +
        std::to_string(internal::kApplicationId) +
        ";"
        "PRAGMA user_version = " +
        std::to_string(kSchemaVersion) +
        ";"
        "COMMIT;";
    s = impl->Exec(create.c_str());
    if (!s.ok()) {
      impl->Exec("ROLLBACK");
      return s;
    }
  }
  s = impl->PrepareAll();
  if (!s.ok()) return s;
  store->reset(new ResultsStore(std::move(impl)));
  return Status::Ok();
}

Status ResultsStore::AddSweep(const SweepSubmission& sweep, TimeMs now_ms, AddSweepResult* result) {
  *result = AddSweepResult();
  if (sweep.name.empty()) return Status::Error(Code::kInvalidArgument, "sweep without a name");
  if (sweep.max_attempts < 1)
    return Status::Error(Code::kInvalidArgument, "max_attempts must be >= 1");
  Impl& im = *impl_;
  return im.Transaction([&]() -> Status {
    Status s;
    {
      ScopedReset reset(im.find_sweep);
      im.find_sweep.Bind(1, sweep.name);
      int rc = im.find_sweep.Step();
      if (rc == SQLITE_ROW) {
        result->sweep_id = im.find_sweep.Int(0);
      } else if (rc != SQLITE_DONE) {
        return im.SqliteError("reading sweep");
      }
    }
    if (result->sweep_id == 0) {
      im.insert_sweep.Bind(1, sweep.name);
      im.insert_sweep.Bind(2, sweep.file_text);
      im.insert_sweep.Bind(3, sweep.spec_hash);
      im.insert_sweep.Bind(4, now_ms);
      if (s = im.Run(im.insert_sweep, "inserting sweep"); !s.ok()) return s;
      result->sweep_id = sqlite3_last_insert_rowid(im.db);
    } else {
      im.update_sweep.Bind(1, result->sweep_id);
      im.update_sweep.Bind(2, sweep.file_text);
      im.update_sweep.Bind(3, sweep.spec_hash);
      im.update_sweep.Bind(4, now_ms);
      if (s = im.Run(im.update_sweep, "updating sweep"); !s.ok()) return s;
    }
    std::set<std::string> names;
    for (const ExperimentSubmission& e : sweep.experiments) {
      if (e.name.empty() || !names.insert(e.name).second) {
        return Status::Error(
            Code::kInvalidArgument,
            "sweep " + sweep.name + ": experiment names must be unique and non-empty");
      }
      std::int64_t experiment_id = 0;
      {
        ScopedReset reset(im.find_experiment);
        im.find_experiment.Bind(1, result->sweep_id);
        im.find_experiment.Bind(2, e.name);
        int rc = im.find_experiment.Step();
        if (rc == SQLITE_ROW) {
          experiment_id = im.find_experiment.Int(0);
          if (im.find_experiment.Text(1) != e.config_hash) {
            return Status::Error(
                Code::kConflict,
                "sweep " + sweep.name + ", experiment " + e.name +
                    ": its resolved configuration changed since it was first submitted (hash " +
                    im.find_experiment.Text(1) + " -> " + e.config_hash +
                    "); give the changed experiment a new name or the sweep a new name");
          }
        } else if (rc != SQLITE_DONE) {
          return im.SqliteError("reading experiment");
        }
      }
      if (experiment_id == 0) {
        im.insert_experiment.Bind(1, result->sweep_id);
        im.insert_experiment.Bind(2, e.name);
        im.insert_experiment.BindOptionalText(3, e.paper_code);
        im.insert_experiment.Bind(4, e.config_text);
        im.insert_experiment.Bind(5, e.config_hash);
        if (s = im.Run(im.insert_experiment, "inserting experiment"); !s.ok()) return s;
        experiment_id = sqlite3_last_insert_rowid(im.db);
      }
      for (const JobSubmission& j : e.jobs) {
        std::string hex;
        if (!NormalizeJobHex(j.job_id, &hex)) {
          return Status::Error(Code::kInvalidArgument,
                               "experiment " + e.name + ", seed " + std::to_string(j.seed) + ": '" +
                                   j.job_id + "' is not a hexadecimal job id (>= 12 digits)");
        }
        JobRow existing;
        s = im.LoadJob(hex, &existing);
        std::int64_t job_rowid = 0;
        if (s.ok()) {
          ++result->existing_jobs;
          job_rowid = existing.rowid;
        } else if (s.code() == Code::kNotFound) {
          im.insert_job.Bind(1, hex);
          im.insert_job.Bind(2, experiment_id);
          im.insert_job.Bind(3, j.seed);
          im.insert_job.Bind(4, sweep.max_attempts);
          im.insert_job.Bind(5, now_ms);
          if (s = im.Run(im.insert_job, "inserting job"); !s.ok()) return s;
          job_rowid = sqlite3_last_insert_rowid(im.db);
          ++result->new_jobs;
          result->added.push_back(
              {hex, {result->sweep_id, experiment_id, j.seed}, sweep.max_attempts});
        } else {
          return s;
        }
        // Membership: the (experiment, seed) slot must hold this job and no other.
        std::int64_t member = 0;
        {
          ScopedReset reset(im.find_membership);
          im.find_membership.Bind(1, experiment_id);
          im.find_membership.Bind(2, j.seed);
          int rc = im.find_membership.Step();
          if (rc == SQLITE_ROW) {
            member = im.find_membership.Int(0);
          } else if (rc != SQLITE_DONE) {
            return im.SqliteError("reading experiment jobs");
          }
        }
        if (member == 0) {
          im.insert_membership.Bind(1, experiment_id);
          im.insert_membership.Bind(2, j.seed);
          im.insert_membership.Bind(3, job_rowid);
          if (s = im.Run(im.insert_membership, "inserting experiment job"); !s.ok()) return s;
        } else if (member != job_rowid) {
          return Status::Error(Code::kConflict, "experiment " + e.name + ", seed " +
                                                    std::to_string(j.seed) +
                                                    " already has another job id");
        }
      }
    }
    im.insert_submission.Bind(1, result->sweep_id);
    im.insert_submission.Bind(2, now_ms);
    im.insert_submission.Bind(3, sweep.spec_hash);
    im.insert_submission.Bind(4, sweep.file_text);
    im.insert_submission.Bind(5, result->new_jobs);
    im.insert_submission.Bind(6, result->existing_jobs);
    return im.Run(im.insert_submission, "inserting submission");
  });
}

Status ResultsStore::TouchWorker(const std::string& name, const std::string& host, int slots,
                                 TimeMs now_ms, const std::string& software_version) {
  if (name.empty() || slots < 1) {
    return Status::Error(Code::kInvalidArgument, "a worker needs a name and at least one slot");
  }
  Impl& im = *impl_;
  return im.Transaction([&] {
    im.upsert_worker.Bind(1, name);
    im.upsert_worker.Bind(2, host);
    im.upsert_worker.Bind(3, slots);
    im.upsert_worker.Bind(4, now_ms);
    im.upsert_worker.BindOptionalText(5, software_version);
    return im.Run(im.upsert_worker, "recording worker");
  });
}

Status ResultsStore::Grant(const std::string& job_id, int attempt, const std::string& worker,
                           TimeMs lease_expiry_ms, TimeMs now_ms) {
  if (worker.empty()) return Status::Error(Code::kInvalidArgument, "grant without a worker");
  Impl& im = *impl_;
  return im.Transaction([&]() -> Status {
    JobRow row;
    Status s = im.LoadJob(job_id, &row);
    if (!s.ok()) return s;
    if (row.state != JobState::kQueued) {
      return Status::Error(Code::kWrongState, "job " + job_id + " is " + ToString(row.state) +
                                                  ", not queued; cannot grant it");
    }
    if (attempt <= row.current_attempt) {
      return Status::Error(Code::kFenced, "job " + job_id + ": attempt " + std::to_string(attempt) +
                                              " is not after attempt " +
                                              std::to_string(row.current_attempt));
    }
    if (row.attempts_used >= row.max_attempts) {
      return Status::Error(Code::kWrongState, "job " + job_id + " has used all " +
                                                  std::to_string(row.max_attempts) + " attempts");
    }
    im.grant_job.Bind(1, row.rowid);
    im.grant_job.Bind(2, attempt);
    im.grant_job.Bind(3, worker);
    im.grant_job.Bind(4, lease_expiry_ms);
    im.grant_job.Bind(5, now_ms);
    if (s = im.Run(im.grant_job, "granting job"); !s.ok()) return s;
    im.insert_attempt.Bind(1, row.rowid);
    im.insert_attempt.Bind(2, attempt);
    im.insert_attempt.Bind(3, worker);
    im.insert_attempt.Bind(4, now_ms);
    return im.Run(im.insert_attempt, "recording attempt");
  });
}

Status ResultsStore::AppendBatches(const std::vector<IterationBatch>& batches, TimeMs now_ms,
                                   std::vector<BatchOutcome>* outcomes) {
  outcomes->assign(batches.size(), BatchOutcome());
  Impl& im = *impl_;
  Status s = im.Transaction(
      [&]() -> Status {
        for (size_t b = 0; b < batches.size(); ++b) {
          const IterationBatch& batch = batches[b];
          BatchOutcome& out = (*outcomes)[b];
          JobRow row;
          out.status = im.CheckRunningAttempt(batch.job_id, batch.attempt, &row);
          for (size_t i = 0; out.status.ok() && i < batch.records.size(); ++i) {
            out.status = ValidateRecord(batch.records[i]);
          }
          if (!out.status.ok()) continue;
          // A savepoint per batch: a batch that fails half-way leaves nothing behind, and the
          // other batches of the group commit still go in.
          if (Status sp = im.Exec("SAVEPOINT batch"); !sp.ok()) return sp;
          for (const IterationRecord& r : batch.records) {
            bool inserted = false;
            out.status = im.InsertRecord(row.rowid, batch.attempt, r, now_ms, &inserted);
            if (!out.status.ok()) break;
            ++(inserted ? out.inserted : out.duplicates);
          }
          if (!out.status.ok()) {
            out.inserted = out.duplicates = 0;
            if (Status rb = im.Exec("ROLLBACK TO batch"); !rb.ok()) return rb;
          }
          if (Status rel = im.Exec("RELEASE batch"); !rel.ok()) return rel;
        }
        return Status::Ok();
      },
      /*with_test_hook=*/true);
  if (!s.ok()) {
    for (BatchOutcome& o : *outcomes) o = BatchOutcome{s, 0, 0};
  }
  return s;
}

Status ResultsStore::AppendIterations(const IterationBatch& batch, TimeMs now_ms,
                                      BatchOutcome* outcome) {
  std::vector<BatchOutcome> outcomes;
  Status s = AppendBatches({batch}, now_ms, &outcomes);
  if (outcome != nullptr) *outcome = outcomes.front();
  return s.ok() ? outcomes.front().status : s;
}

Status ResultsStore::Complete(const std::string& job_id, int attempt, TimeMs now_ms) {
  Impl& im = *impl_;
  return im.Transaction([&]() -> Status {
    JobRow row;
    Status s = im.LoadJob(job_id, &row);
    if (!s.ok()) return s;
    if (row.state == JobState::kDone && row.current_attempt == attempt) return Status::Ok();
    if (s = im.CheckRunningAttempt(job_id, attempt, &row); !s.ok()) return s;
    if (s = im.EndAttempt(row.rowid, attempt, AttemptOutcome::kCompleted, "", now_ms); !s.ok())
      return s;
    return im.FinishJob(row.rowid, JobState::kDone, now_ms, "");
  });
}

Status ResultsStore::Requeue(const std::string& job_id, int attempt, AttemptOutcome outcome,
                             const std::string& reason, TimeMs now_ms) {
  if (outcome != AttemptOutcome::kLost && outcome != AttemptOutcome::kFailed &&
      outcome != AttemptOutcome::kHandedBack) {
    return Status::Error(Code::kInvalidArgument,
                         "Requeue takes outcome lost, failed or handed_back");
  }
  Impl& im = *impl_;
  return im.Transaction([&]() -> Status {
    JobRow row;
    Status s = im.CheckRunningAttempt(job_id, attempt, &row);
    if (!s.ok()) return s;
    if (s = im.EndAttempt(row.rowid, attempt, outcome, reason, now_ms); !s.ok()) return s;
    im.requeue_job.Bind(1, row.rowid);
    // A hand-back is the worker's choice (drain), not a failure: it does not use up the budget.
    im.requeue_job.Bind(2, outcome == AttemptOutcome::kHandedBack ? 1 : 0);
    return im.Run(im.requeue_job, "requeueing job");
  });
}

Status ResultsStore::Fail(const std::string& job_id, int attempt, AttemptOutcome outcome,
                          const std::string& reason, TimeMs now_ms) {
  if (outcome != AttemptOutcome::kLost && outcome != AttemptOutcome::kFailed) {
    return Status::Error(Code::kInvalidArgument, "Fail takes outcome lost or failed");
  }
  Impl& im = *impl_;
  return im.Transaction([&]() -> Status {
    JobRow row;
    Status s = im.CheckRunningAttempt(job_id, attempt, &row);
    if (!s.ok()) return s;
    if (s = im.EndAttempt(row.rowid, attempt, outcome, reason, now_ms); !s.ok()) return s;
    std::string summary;
    if (s = im.AttemptHistory(row.rowid, &summary); !s.ok()) return s;
    return im.FinishJob(row.rowid, JobState::kFailed, now_ms, summary);
  });
}

Status ResultsStore::CancelSweep(const std::string& sweep, TimeMs now_ms,
                                 std::vector<CancelledJob>* cancelled) {
  Impl& im = *impl_;
  cancelled->clear();
  return im.Transaction([&]() -> Status {
    {
      ScopedReset reset(im.find_sweep);
      im.find_sweep.Bind(1, sweep);
      if (im.find_sweep.Step() != SQLITE_ROW)
        return Status::Error(Code::kNotFound, "no sweep " + sweep);
    }
    std::vector<std::tuple<std::int64_t, std::string, JobState, int, std::string>> rows;
    {
      ScopedReset reset(im.cancel_candidates);
      im.cancel_candidates.Bind(1, sweep);
      int rc;
      while ((rc = im.cancel_candidates.Step()) == SQLITE_ROW) {
        rows.emplace_back(im.cancel_candidates.Int(0), im.cancel_candidates.Text(1),
                          ParseJobState(im.cancel_candidates.Text(2)).value_or(JobState::kQueued),
                          static_cast<int>(im.cancel_candidates.Int(3)),
                          im.cancel_candidates.Text(4));
      }
      if (rc != SQLITE_DONE) return im.SqliteError("reading jobs to cancel");
    }
    return im.CancelRows(rows, now_ms, cancelled);
  });
}

Status ResultsStore::CancelJob(const std::string& job_id, TimeMs now_ms, CancelledJob* cancelled) {
  Impl& im = *impl_;
  *cancelled = CancelledJob();
  return im.Transaction([&]() -> Status {
    JobRow row;
    Status s = im.LoadJob(job_id, &row);
    if (!s.ok()) return s;
    if (row.state != JobState::kQueued && row.state != JobState::kRunning) {
      return Status::Error(Code::kWrongState,
                           "job " + job_id + " is already " + ToString(row.state));
    }
    std::vector<JobDetail> details;
    std::string hex;
    NormalizeJobHex(job_id, &hex);
    if (s = im.Details("", "", hex, &details, nullptr, nullptr); !s.ok()) return s;
    const std::string worker = details.empty() ? std::string() : details.front().worker;
    std::vector<CancelledJob> one;
    s = im.CancelRows({{row.rowid, hex, row.state, row.current_attempt, worker}}, now_ms, &one);
    if (s.ok() && !one.empty()) *cancelled = one.front();
    return s;
  });
}

Status ResultsStore::ActiveJobs(std::vector<ActiveJob>* jobs) {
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

Status ResultsStore::ExperimentStatuses(const std::string& sweep,
                                        std::vector<ExperimentStatus>* out) {
  out->clear();
  std::vector<JobDetail> details;
  std::vector<std::string> paper_codes;
  Status s = impl_->Details(sweep, "", "", &details, nullptr, &paper_codes);
  if (!s.ok()) return s;
  for (size_t i = 0; i < details.size(); ++i) {
    const JobDetail& d = details[i];
    if (out->empty() || out->back().sweep != d.sweep || out->back().experiment != d.experiment) {
      out->push_back(ExperimentStatus{d.sweep, d.experiment, paper_codes[i], 0, 0, 0, 0, 0, {}});
    }
    ExperimentStatus& e = out->back();
    switch (d.state) {
      case JobState::kDone: ++e.done; break;
      case JobState::kRunning:
        ++e.running;
        e.running_iterations.emplace_back(d.seed, d.last_iteration);
        break;
      case JobState::kQueued: ++e.queued; break;
      case JobState::kFailed: ++e.failed; break;
      case JobState::kCancelled: ++e.cancelled; break;
    }
  }
  return Status::Ok();
}

Status ResultsStore::JobDetails(const std::string& sweep, const std::string& experiment,
                                std::vector<JobDetail>* out) {
  return impl_->Details(sweep, experiment, "", out, nullptr, nullptr);
}

Status ResultsStore::FindJob(const std::string& job_id, JobDetail* out) {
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

Status ResultsStore::CompletedRuns(const std::string& sweep, const std::string& experiment,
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
    s = impl_->ReadAttempt(rowids[i], d.current_attempt, with_distances, &run.iterations);
    if (!s.ok()) return s;
    out->push_back(std::move(run));
  }
  return Status::Ok();
}

Status ResultsStore::AttemptIterations(const std::string& job_id, int attempt, bool with_distances,
                                       std::vector<IterationRecord>* out) {
  JobRow row;
  Status s = impl_->LoadJob(job_id, &row);
  if (!s.ok()) return s;
  return impl_->ReadAttempt(row.rowid, attempt, with_distances, out);
}

Status ResultsStore::AttemptCosts(const std::string& job_id, int attempt,
                                  std::vector<IterationRecord>* out) {
  JobRow row;
  Status s = impl_->LoadJob(job_id, &row);
  if (!s.ok()) return s;
  return impl_->ReadAttempt(row.rowid, attempt, /*with_distances=*/false, out,
                            /*with_details=*/false);
}

Status ResultsStore::SweepTexts(const std::string& sweep,
                                std::vector<std::pair<std::string, std::string>>* out) {
  out->clear();
  Statement q;
  if (q.Prepare(
          impl_->db,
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

Status ResultsStore::JobConfigText(const std::string& job_id, std::string* text) {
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

Status ResultsStore::Settings(ConnectionSettings* out) {
  // Plain PRAGMA statements: not every pragma is available as a table-valued function.
  auto read = [&](const char* sql, std::string* text) -> Status {
    Statement q;
    if (q.Prepare(impl_->db, sql) != SQLITE_OK || q.Step() != SQLITE_ROW) {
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

Status ResultsStore::Attempts(const std::string& job_id, std::vector<AttemptRecord>* out) {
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
    out->push_back(std::move(a));
  }
  if (rc != SQLITE_DONE) return impl_->SqliteError("reading attempts");
  return Status::Ok();
}

Status ResultsStore::DistanceCurves(const std::string& job_id, int attempt, int iteration,
                                    std::vector<DistanceCurve>* out) {
  out->clear();
  JobRow row;
  if (Status s = impl_->LoadJob(job_id, &row); !s.ok()) return s;
  Statement& q = impl_->distances_at;
  ScopedReset reset(q);
  q.Bind(1, row.rowid);
  q.Bind(2, attempt);
  q.Bind(3, iteration);
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    std::optional<TrajectoryKind> kind = ParseKind(q.TextView(0));
    if (!kind) continue;  // impossible under the CHECK constraint
    DistanceCurve c;
    c.kind = *kind;
    c.index = static_cast<int>(q.Int(1));
    c.distances_m = DecodeDistances(q.BlobData(2), q.BlobBytes(2));
    out->push_back(std::move(c));
  }
  if (rc != SQLITE_DONE) return impl_->SqliteError("reading distance curves");
  return Status::Ok();
}

Status ResultsStore::Workers(std::vector<WorkerRecord>* out) {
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

Status ResultsStore::Activity(const std::string& sweep, TimeMs since_ms, SweepActivity* out) {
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

Status ResultsStore::DataVersion(std::int64_t* out) {
  Statement& q = impl_->data_version;
  ScopedReset reset(q);
  if (q.Step() != SQLITE_ROW) return impl_->SqliteError("reading PRAGMA data_version");
  *out = q.Int(0);
  return Status::Ok();
}

}  // namespace gps::store
