#include <sqlite3.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "gps/base/text.h"
#include "gps/farm/iteration.h"
#include "gps/store/writer.h"
#include "reader_impl.h"
#include "schema.h"
#include "statement.h"

namespace gps::store {

using internal::Code;
using internal::JobRow;
using internal::NormalizeJobHex;
using internal::ParseJobState;
using internal::ScopedReset;
using internal::Statement;

namespace {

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
    "INSERT INTO attempts(job_id, attempt, worker, host, started_ms, outcome, software_version, "
    "compute_level) VALUES(?1, ?2, ?3, (SELECT host FROM workers WHERE name = ?3), ?4, 'running', "
    "(SELECT software_version FROM workers WHERE name = ?3), ?5)";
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
// One row per iteration: the message and the columns derived from it (docs/store-schema.md).
constexpr const char* kInsertIterationSql =
    "INSERT INTO iterations(job_id, attempt, iteration, sampler, anchor, sample_count, "
    "sample_unstable, policy_unstable, test_unstable, step_mult, predicted_improvement, "
    "actual_improvement, seconds, received_ms, demonstration_cost, s_step, s_step_loss_before, "
    "s_step_loss_after, catch_up_s_step, policy_variance_mean, sample_costs, policy_costs, "
    "test_costs, result) "
    "VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, "
    "?20, ?21, ?22, ?23, ?24) ON CONFLICT DO NOTHING";
constexpr const char* kCancelCandidatesSql =
    "SELECT DISTINCT j.job_id, j.job_hex, j.state, j.current_attempt, j.worker "
    "FROM experiment_jobs ej JOIN experiments e ON e.experiment_id = ej.experiment_id "
    "JOIN sweeps s ON s.sweep_id = e.sweep_id JOIN jobs j ON j.job_id = ej.job_id "
    "WHERE s.name = ?1 AND j.state IN ('queued', 'running') ORDER BY j.job_id";

// A JSON array of numbers, each the shortest text that reads back as the same double; NaN (which
// JSON lacks) as null, ±inf as ±9e999 (which SQLite's JSON functions read as ±inf). For SQL's
// json_each over the cost columns.
void JsonArray(const std::vector<double>& values, std::string* out) {
  out->clear();
  out->push_back('[');
  char buf[32];
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (i > 0) out->push_back(',');
    if (std::isnan(values[i])) {
      out->append("null");
      continue;
    }
    if (std::isinf(values[i])) {  // SQLite's JSON spelling of an overflow: reads back as ±inf
      out->append(values[i] > 0 ? "9e999" : "-9e999");
      continue;
    }
    const std::to_chars_result r = std::to_chars(buf, buf + sizeof buf, values[i]);
    out->append(buf, r.ptr);
  }
  out->push_back(']');
}

Status ValidateIteration(const farm::IterationResult& r) {
  auto bad = [&](const std::string& what) {
    return Status::Error(Code::kInvalidArgument,
                         "iteration " + std::to_string(r.iteration()) + ": " + what);
  };
  if (r.iteration() < 1) return bad("iteration numbers start at 1");
  // The imitation baselines (worker/imitation) sample with the demonstrator or a mixture of it and
  // the learner, and have no C-step: no anchor (column anchor 'none') and no step multiplier.
  const std::string& sampler = r.sampler();
  if (sampler != "sub" && sampler != "global" && sampler != "demonstrator" &&
      sampler != "mixture") {
    return bad("sampler must be \"sub\", \"global\", \"demonstrator\" or \"mixture\"");
  }
  if (r.has_anchor() && r.anchor() != "sub" && r.anchor() != "global")
    return bad("anchor must be \"sub\" or \"global\", or absent (no C-step)");
  // The message is stored as it is and parsed on every read: a string field that is not UTF-8
  // would make the row unreadable (protobuf refuses to parse it), so it is refused here.
  if (!IsUtf8(r.sampler()) || !IsUtf8(r.anchor())) return bad("sampler or anchor is not UTF-8");
  for (const farm::ConditionResult& c : r.conditions()) {
    if (!IsUtf8(c.c_step_status())) return bad("c_step_status is not UTF-8");
    if (c.sample_unstable_size() > c.sample_cost_size() ||
        c.sample_distance_size() > c.sample_cost_size()) {
      return bad("a condition has more unstable flags or distance curves than sample costs");
    }
    for (const auto& [has, count] : {std::pair{c.has_dual_iterations(), c.dual_iterations()},
                                     std::pair{c.has_pd_fixes(), c.pd_fixes()},
                                     std::pair{c.has_dynamics_repairs(), c.dynamics_repairs()}}) {
      if (has && count < 0)
        return bad("dual_iterations, pd_fixes and dynamics_repairs must be >= 0");
    }
  }
  std::set<std::string> phases;
  for (const farm::PhaseSeconds& p : r.seconds()) {
    if (!IsUtf8(p.phase())) return bad("a phase name is not UTF-8");
    if (p.phase().empty() || !phases.insert(p.phase()).second)
      return bad("phase names must be unique and non-empty");
    if (std::isnan(p.seconds())) return bad("phase '" + p.phase() + "' has NaN seconds");
  }
  return Status::Ok();
}

}  // namespace

struct StoreWriter::Impl {
  std::unique_ptr<StoreReader> reader;  // owns the connection
  sqlite3* db = nullptr;
  std::string path;
  StoreOptions options;
  std::string json_scratch, bytes_scratch;  // reused by InsertIteration

  Statement find_sweep, insert_sweep, update_sweep, insert_submission, find_experiment,
      insert_experiment, insert_job, find_membership, insert_membership, upsert_worker, grant_job,
      insert_attempt, end_attempt, finish_job, requeue_job, attempt_history, insert_iteration,
      cancel_candidates;

  StoreReader::Impl& read() { return *reader->impl_; }
  Status SqliteError(const std::string& what) const { return reader->impl_->SqliteError(what); }
  Status Exec(const char* sql) { return reader->impl_->conn->Exec(sql); }
  Status LoadJob(const std::string& job_hex, JobRow* row) { return read().LoadJob(job_hex, row); }
  Status Details(const std::string& sweep, const std::string& experiment,
                 const std::string& job_hex, std::vector<JobDetail>* out,
                 std::vector<std::int64_t>* rowids, std::vector<std::string>* paper_codes) {
    return read().Details(sweep, experiment, job_hex, out, rowids, paper_codes);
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
        {&cancel_candidates, kCancelCandidatesSql},
    };
    for (const auto& [stmt, sql] : all) {
      if (stmt->Prepare(db, sql) != SQLITE_OK) return SqliteError(std::string("preparing ") + sql);
    }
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

  // One row: the message beside the columns derived from it (gps/farm/iteration.h).
  Status InsertIteration(std::int64_t job_rowid, int attempt, const farm::IterationResult& r,
                         TimeMs now_ms, bool* inserted) {
    using C = farm::ConditionResult;
    auto present = [](bool has, double v) { return has ? std::optional<double>(v) : std::nullopt; };
    Statement& it = insert_iteration;
    it.Bind(1, job_rowid);
    it.Bind(2, attempt);
    it.Bind(3, r.iteration());
    it.Bind(4, r.sampler());
    it.Bind(5, r.has_anchor() ? r.anchor() : std::string("none"));
    int samples = 0;
    for (const C& c : r.conditions()) samples += c.sample_cost_size();
    it.Bind(6, samples);
    it.Bind(7, farm::SampleUnstableCount(r));
    it.Bind(8, farm::PolicyUnstableCount(r));
    it.BindOptional(9, farm::TestUnstableCount(r));
    it.Bind(10, farm::MeanOverConditions(
                    r, [&](const C& c) { return present(c.has_step_mult(), c.step_mult()); }));
    it.Bind(11, farm::MeanOverConditions(r, [&](const C& c) {
              return present(c.has_predicted_improvement(), c.predicted_improvement());
            }));
    it.Bind(12, farm::MeanOverConditions(r, [&](const C& c) {
              return present(c.has_actual_improvement(), c.actual_improvement());
            }));
    it.Bind(13, farm::TotalSeconds(r));
    it.Bind(14, now_ms);
    it.Bind(15, r.demonstration_cost() ? 1 : 0);
    it.Bind(16, r.s_step() ? 1 : 0);
    it.Bind(17, r.has_s_step_loss_before() ? r.s_step_loss_before() : std::nan(""));
    it.Bind(18, r.has_s_step_loss_after() ? r.s_step_loss_after() : std::nan(""));
    it.BindOptional(19, r.has_catch_up_s_step() ? std::optional<int>(r.catch_up_s_step() ? 1 : 0)
                                                : std::nullopt);
    it.Bind(20, farm::MeanPolicyVariance(r));
    JsonArray(farm::SampleCosts(r), &json_scratch);
    it.Bind(21, json_scratch);
    JsonArray(farm::PolicyCosts(r), &json_scratch);
    it.Bind(22, json_scratch);
    JsonArray(farm::TestCosts(r), &json_scratch);
    it.Bind(23, json_scratch);
    if (!r.SerializeToString(&bytes_scratch)) {
      it.Reset();
      return Status::Error(Code::kInvalidArgument,
                           "iteration " + std::to_string(r.iteration()) + ": does not serialise");
    }
    it.BindBlob(24, bytes_scratch);
    Status s = Run(it, "inserting iteration");
    if (!s.ok()) return s;
    // ON CONFLICT DO NOTHING changed no row: this iteration of this attempt is already stored (a
    // replay), so it is skipped.
    *inserted = sqlite3_changes(db) == 1;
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

StoreWriter::StoreWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
StoreWriter::~StoreWriter() = default;

Status StoreWriter::Open(const std::string& path, const StoreOptions& options,
                         std::unique_ptr<StoreWriter>* store) {
  auto read = std::make_unique<StoreReader::Impl>();
  read->conn = std::make_unique<internal::Connection>();
  Status s = internal::OpenForWriting(path, options, read->conn.get());
  if (s.ok()) s = read->PrepareAll();
  if (!s.ok()) return s;
  auto impl = std::make_unique<Impl>();
  impl->db = read->conn->db;
  impl->reader.reset(new StoreReader(std::move(read)));
  impl->path = path;
  impl->options = options;
  if (s = impl->PrepareAll(); !s.ok()) return s;
  store->reset(new StoreWriter(std::move(impl)));
  return Status::Ok();
}

StoreReader& StoreWriter::reader() { return *impl_->reader; }

Status StoreWriter::AddSweep(const SweepSubmission& sweep, TimeMs now_ms, AddSweepResult* result) {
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

Status StoreWriter::TouchWorker(const std::string& name, const std::string& host, int slots,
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

Status StoreWriter::Grant(const std::string& job_id, int attempt, const std::string& worker,
                          TimeMs lease_expiry_ms, TimeMs now_ms, const std::string& compute_level) {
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
    im.insert_attempt.BindOptionalText(5, compute_level);
    return im.Run(im.insert_attempt, "recording attempt");
  });
}

Status StoreWriter::AppendBatches(const std::vector<IterationBatch>& batches, TimeMs now_ms,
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
          for (size_t i = 0; out.status.ok() && i < batch.iterations.size(); ++i) {
            out.status = ValidateIteration(batch.iterations[i]);
          }
          if (!out.status.ok()) continue;
          // A savepoint per batch: a batch that fails half-way leaves nothing behind, and the
          // other batches of the group commit still go in.
          if (Status sp = im.Exec("SAVEPOINT batch"); !sp.ok()) return sp;
          for (const farm::IterationResult& r : batch.iterations) {
            bool inserted = false;
            out.status = im.InsertIteration(row.rowid, batch.attempt, r, now_ms, &inserted);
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

Status StoreWriter::AppendIterations(const IterationBatch& batch, TimeMs now_ms,
                                     BatchOutcome* outcome) {
  std::vector<BatchOutcome> outcomes;
  Status s = AppendBatches({batch}, now_ms, &outcomes);
  if (outcome != nullptr) *outcome = outcomes.front();
  return s.ok() ? outcomes.front().status : s;
}

Status StoreWriter::Complete(const std::string& job_id, int attempt, TimeMs now_ms) {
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

Status StoreWriter::Requeue(const std::string& job_id, int attempt, AttemptOutcome outcome,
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

Status StoreWriter::Fail(const std::string& job_id, int attempt, AttemptOutcome outcome,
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

Status StoreWriter::CancelSweep(const std::string& sweep, TimeMs now_ms,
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

Status StoreWriter::CancelJob(const std::string& job_id, TimeMs now_ms, CancelledJob* cancelled) {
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

}  // namespace gps::store
