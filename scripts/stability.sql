-- Unstable sampled trajectories per experiment of one sweep, over all iterations and in the last
-- ten, from a results store (docs/store-schema.md). Finished jobs only; the attempt that counts.
-- Usage: sqlite3 -header -column STORE.db ".param set :sweep thesis" ".read scripts/stability.sql"
SELECT e.name                                                   AS experiment,
       COUNT(DISTINCT j.job_id)                                 AS jobs,
       SUM(i.sample_count)                                      AS samples,
       SUM(i.sample_unstable)                                   AS unstable,
       ROUND(100.0 * SUM(i.sample_unstable) / SUM(i.sample_count), 2) AS unstable_pct,
       SUM(CASE WHEN i.iteration > MAX(0, last.k - 10) THEN i.sample_unstable ELSE 0 END)
                                                                AS unstable_last10,
       SUM(CASE WHEN i.iteration <= 10 THEN i.sample_unstable ELSE 0 END) AS unstable_first10
FROM sweeps s
JOIN experiments e ON e.sweep_id = s.sweep_id
JOIN experiment_jobs ej ON ej.experiment_id = e.experiment_id
JOIN jobs j ON j.job_id = ej.job_id AND j.state = 'done'
JOIN iterations i ON i.job_id = j.job_id AND i.attempt = j.current_attempt
JOIN (SELECT job_id, attempt, MAX(iteration) AS k FROM iterations GROUP BY job_id, attempt) last
  ON last.job_id = i.job_id AND last.attempt = i.attempt
WHERE s.name = :sweep
GROUP BY e.experiment_id
ORDER BY e.experiment_id;
