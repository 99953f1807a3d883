#pragma once

// Schema version 3 of the results store. Every table and column is documented in
// docs/store-schema.md; keep the two in step. Integer ids are internal; the job identity users see
// is jobs.job_hex. Version 3 keeps each iteration as one row: the wire's message (column `result`)
// beside the columns derived from it. The per-trajectory tables (trajectory_costs, condition_stats,
// phase_seconds, trajectory_distances) hold the iterations of files written by versions 1 and 2;
// version 3 writes none (they stay empty in a store it created).

namespace gps::store::internal {

/// "GPSF" as the SQLite header's application_id: marks the file as ours before any table is read.
inline constexpr int kApplicationId = 0x47505346;

inline constexpr const char* kSchemaSql = R"sql(
CREATE TABLE schema_info(
  key   TEXT PRIMARY KEY,
  value TEXT NOT NULL
) STRICT;

CREATE TABLE sweeps(
  sweep_id   INTEGER PRIMARY KEY,
  name       TEXT NOT NULL UNIQUE,
  file_text  TEXT NOT NULL,
  spec_hash  TEXT NOT NULL,
  created_ms INTEGER NOT NULL,
  updated_ms INTEGER NOT NULL
) STRICT;

CREATE TABLE submissions(
  submission_id INTEGER PRIMARY KEY,
  sweep_id      INTEGER NOT NULL REFERENCES sweeps(sweep_id),
  submitted_ms  INTEGER NOT NULL,
  spec_hash     TEXT NOT NULL,
  file_text     TEXT NOT NULL,
  new_jobs      INTEGER NOT NULL,
  existing_jobs INTEGER NOT NULL
) STRICT;

CREATE TABLE experiments(
  experiment_id INTEGER PRIMARY KEY,
  sweep_id      INTEGER NOT NULL REFERENCES sweeps(sweep_id),
  name          TEXT NOT NULL,
  paper_code    TEXT,
  config_text   TEXT NOT NULL,
  config_hash   TEXT NOT NULL,
  UNIQUE(sweep_id, name)
) STRICT;

CREATE TABLE jobs(
  job_id          INTEGER PRIMARY KEY,
  job_hex         TEXT NOT NULL UNIQUE,
  experiment_id   INTEGER NOT NULL REFERENCES experiments(experiment_id),
  seed            INTEGER NOT NULL,
  state           TEXT NOT NULL CHECK(state IN ('queued','running','done','failed','cancelled')),
  attempts_used   INTEGER NOT NULL DEFAULT 0 CHECK(attempts_used >= 0),
  max_attempts    INTEGER NOT NULL CHECK(max_attempts >= 1),
  current_attempt INTEGER NOT NULL DEFAULT 0 CHECK(current_attempt >= 0),
  worker          TEXT,
  lease_expiry_ms INTEGER,
  queued_ms       INTEGER NOT NULL,
  started_ms      INTEGER,
  finished_ms     INTEGER,
  error           TEXT
) STRICT;
CREATE INDEX jobs_by_state ON jobs(state);

CREATE TABLE experiment_jobs(
  experiment_id INTEGER NOT NULL REFERENCES experiments(experiment_id),
  seed          INTEGER NOT NULL,
  job_id        INTEGER NOT NULL REFERENCES jobs(job_id),
  PRIMARY KEY(experiment_id, seed)
) STRICT, WITHOUT ROWID;
CREATE INDEX experiment_jobs_by_job ON experiment_jobs(job_id);

CREATE TABLE workers(
  worker_id     INTEGER PRIMARY KEY,
  name          TEXT NOT NULL UNIQUE,
  host          TEXT NOT NULL,
  slots         INTEGER NOT NULL CHECK(slots >= 1),
  first_seen_ms INTEGER NOT NULL,
  last_seen_ms  INTEGER NOT NULL,
  software_version TEXT  -- schema version 2: the worker's gpsfarm build (git describe)
) STRICT;

CREATE TABLE attempts(
  job_id     INTEGER NOT NULL REFERENCES jobs(job_id),
  attempt    INTEGER NOT NULL CHECK(attempt >= 1),
  worker     TEXT NOT NULL,
  host       TEXT,
  started_ms INTEGER NOT NULL,
  ended_ms   INTEGER,
  outcome    TEXT NOT NULL
             CHECK(outcome IN ('running','completed','lost','failed','handed_back','cancelled')),
  error      TEXT,
  software_version TEXT,  -- schema version 2: the build that ran this attempt (from workers)
  compute_level TEXT,  -- schema version 3: compute.level it ran at (experiment.proto)
  PRIMARY KEY(job_id, attempt)
) STRICT, WITHOUT ROWID;

CREATE TABLE iterations(
  job_id                INTEGER NOT NULL,
  attempt               INTEGER NOT NULL,
  iteration             INTEGER NOT NULL CHECK(iteration >= 1),
  sampler               TEXT NOT NULL
                        CHECK(sampler IN ('sub','global','demonstrator','mixture')),
  anchor                TEXT NOT NULL CHECK(anchor IN ('sub','global','none')),
  sample_count          INTEGER NOT NULL,
  sample_unstable       INTEGER NOT NULL,
  policy_unstable       INTEGER NOT NULL,
  test_unstable         INTEGER,
  step_mult             REAL,  -- NULL: no C-step (anchor 'none', an imitation baseline)
  predicted_improvement REAL,
  actual_improvement    REAL,
  seconds               REAL NOT NULL,
  received_ms           INTEGER NOT NULL,
  -- schema version 2 (appended, so an upgraded version-1 file has the same column order)
  demonstration_cost    INTEGER CHECK(demonstration_cost IN (0, 1)),
  s_step                INTEGER CHECK(s_step IN (0, 1)),
  s_step_loss_before    REAL,
  s_step_loss_after     REAL,
  -- schema version 3: the message and what SQL wants of it without protobuf
  catch_up_s_step       INTEGER CHECK(catch_up_s_step IN (0, 1)),
  policy_variance_mean  REAL,
  sample_costs          TEXT,
  policy_costs          TEXT,
  test_costs            TEXT,
  result                BLOB,
  PRIMARY KEY(job_id, attempt, iteration),
  FOREIGN KEY(job_id, attempt) REFERENCES attempts(job_id, attempt)
) STRICT;  -- a rowid table: rows hold the message (~22 kB), and SQLite's WITHOUT ROWID tables are
           -- for rows under about 1/20 of a page (measured: a status-like scan 100x slower)

CREATE TABLE trajectory_costs(
  job_id    INTEGER NOT NULL,
  attempt   INTEGER NOT NULL,
  iteration INTEGER NOT NULL,
  kind      TEXT NOT NULL CHECK(kind IN ('sample','policy','test')),
  idx       INTEGER NOT NULL CHECK(idx >= 0),
  cost      REAL,
  PRIMARY KEY(job_id, attempt, iteration, kind, idx),
  FOREIGN KEY(job_id, attempt, iteration) REFERENCES iterations(job_id, attempt, iteration)
) STRICT, WITHOUT ROWID;

CREATE TABLE condition_stats(
  job_id          INTEGER NOT NULL,
  attempt         INTEGER NOT NULL,
  iteration       INTEGER NOT NULL,
  condition_index INTEGER NOT NULL CHECK(condition_index >= 0),
  epsilon         REAL,
  eta             REAL,
  kl              REAL,
  -- schema version 2
  step_mult             REAL,
  predicted_improvement REAL,
  actual_improvement    REAL,
  predicted_cost        REAL,
  dual_converged        INTEGER CHECK(dual_converged IN (0, 1)),
  dual_iterations       INTEGER,
  pd_fixes              INTEGER,
  dynamics_repairs      INTEGER,
  c_step_status         TEXT,
  PRIMARY KEY(job_id, attempt, iteration, condition_index),
  FOREIGN KEY(job_id, attempt, iteration) REFERENCES iterations(job_id, attempt, iteration)
) STRICT, WITHOUT ROWID;

CREATE TABLE phase_seconds(
  job_id    INTEGER NOT NULL,
  attempt   INTEGER NOT NULL,
  iteration INTEGER NOT NULL,
  phase     TEXT NOT NULL,
  position  INTEGER NOT NULL,
  seconds   REAL NOT NULL,
  PRIMARY KEY(job_id, attempt, iteration, phase),
  FOREIGN KEY(job_id, attempt, iteration) REFERENCES iterations(job_id, attempt, iteration)
) STRICT, WITHOUT ROWID;

CREATE TABLE trajectory_distances(
  job_id           INTEGER NOT NULL,
  attempt          INTEGER NOT NULL,
  iteration        INTEGER NOT NULL,
  kind             TEXT NOT NULL CHECK(kind IN ('sample','policy','test')),
  idx              INTEGER NOT NULL CHECK(idx >= 0),
  steps            INTEGER NOT NULL CHECK(steps >= 0),
  final_distance_m REAL,
  max_distance_m   REAL,
  distances        BLOB NOT NULL CHECK(length(distances) = 8 * steps),
  PRIMARY KEY(job_id, attempt, iteration, kind, idx),
  FOREIGN KEY(job_id, attempt, iteration) REFERENCES iterations(job_id, attempt, iteration)
) STRICT;
)sql";

// Upgrade of a version-1 file to version 2: the nullable columns above, nothing else. Rows stored
// by version 1 read back with those fields unknown (NULL).
inline constexpr const char* kUpgradeV1ToV2Sql = R"sql(
ALTER TABLE workers ADD COLUMN software_version TEXT;
ALTER TABLE attempts ADD COLUMN software_version TEXT;
ALTER TABLE iterations ADD COLUMN demonstration_cost INTEGER CHECK(demonstration_cost IN (0, 1));
ALTER TABLE iterations ADD COLUMN s_step INTEGER CHECK(s_step IN (0, 1));
ALTER TABLE iterations ADD COLUMN s_step_loss_before REAL;
ALTER TABLE iterations ADD COLUMN s_step_loss_after REAL;
ALTER TABLE condition_stats ADD COLUMN step_mult REAL;
ALTER TABLE condition_stats ADD COLUMN predicted_improvement REAL;
ALTER TABLE condition_stats ADD COLUMN actual_improvement REAL;
ALTER TABLE condition_stats ADD COLUMN predicted_cost REAL;
ALTER TABLE condition_stats ADD COLUMN dual_converged INTEGER CHECK(dual_converged IN (0, 1));
ALTER TABLE condition_stats ADD COLUMN dual_iterations INTEGER;
ALTER TABLE condition_stats ADD COLUMN pd_fixes INTEGER;
ALTER TABLE condition_stats ADD COLUMN dynamics_repairs INTEGER;
ALTER TABLE condition_stats ADD COLUMN c_step_status TEXT;
UPDATE schema_info SET value = '2' WHERE key = 'schema_version';
PRAGMA user_version = 2;
)sql";

// Upgrade of a version-2 file to version 3: the message column and its derived columns. The rows
// stored by version 1 and 2 stay in the per-trajectory tables (their `result` is NULL) and are
// read from there. Attempts gain the compute level they ran at (NULL for those of older files: the
// baseline, the only level then). The constraints of version 3's iterations table that ALTER TABLE
// cannot change (the samplers and the anchor 'none' of the imitation baselines, a NULL step_mult)
// are widened afterwards by kLegacyIterationConstraints.
inline constexpr const char* kUpgradeV2ToV3Sql = R"sql(
ALTER TABLE attempts ADD COLUMN compute_level TEXT;
ALTER TABLE iterations ADD COLUMN catch_up_s_step INTEGER CHECK(catch_up_s_step IN (0, 1));
ALTER TABLE iterations ADD COLUMN policy_variance_mean REAL;
ALTER TABLE iterations ADD COLUMN sample_costs TEXT;
ALTER TABLE iterations ADD COLUMN policy_costs TEXT;
ALTER TABLE iterations ADD COLUMN test_costs TEXT;
ALTER TABLE iterations ADD COLUMN result BLOB;
UPDATE schema_info SET value = '3' WHERE key = 'schema_version';
PRAGMA user_version = 3;
)sql";

// The constraints of the iterations table of version 1 and 2, as written in their CREATE TABLE,
// and version 3's (kSchemaSql), which also admit an imitation baseline's row. SQLite keeps a
// table's constraints only in the text of its CREATE TABLE: a file upgraded to version 3 by
// ALTER TABLE keeps the old ones (and refused baseline rows until this repair). Widening them
// changes nothing on disk (every stored row satisfies the wider ones), so the writer edits that
// text in place (PRAGMA writable_schema; sqlite.org/lang_altertable.html, "making other kinds of
// table schema changes") instead of copying the whole table.
struct ConstraintText {
  const char* legacy;
  const char* current;
};
inline constexpr ConstraintText kLegacyIterationConstraints[] = {
    {"CHECK(sampler IN ('sub','global'))",
     "CHECK(sampler IN ('sub','global','demonstrator','mixture'))"},
    {"CHECK(anchor IN ('sub','global'))", "CHECK(anchor IN ('sub','global','none'))"},
    {"step_mult             REAL NOT NULL", "step_mult             REAL"},
};

}  // namespace gps::store::internal
