#include "gps/farm_worker/job_runner.h"

#include <cmath>
#include <stdexcept>

namespace gps::farm_worker {

namespace {

void AddCurve(const Eigen::Ref<const Eigen::VectorXd>& distance, farm::DistanceCurve* curve) {
  curve->mutable_distance_m()->Reserve(static_cast<int>(distance.size()));
  for (Eigen::Index t = 0; t < distance.size(); ++t) curve->add_distance_m(distance[t]);
}

}  // namespace

farm::IterationResult ToIterationResult(const mdgps::IterationReport& report) {
  farm::IterationResult r;
  r.set_iteration(report.iteration);
  r.set_sampler(report.sampler == mdgps::SamplerKind::kSubPolicy ? "sub" : "global");
  r.set_anchor(report.anchor == mdgps::AnchorKind::kPreviousSubPolicy ? "sub" : "global");
  r.set_demonstration_cost(report.demonstration_cost);
  for (double c : report.SampleCosts()) r.add_sample_cost(c);
  r.set_sample_unstable(report.unstable_count);
  int policy_unstable = 0;
  for (const mdgps::ConditionReport& c : report.conditions) {
    for (Eigen::Index n = 0; n < c.sample_distances.rows(); ++n) {
      AddCurve(c.sample_distances.row(n).transpose(), r.add_sample_distance());
    }
    r.add_policy_cost(c.policy.cost);
    policy_unstable += c.policy.unstable ? 1 : 0;
    AddCurve(c.policy.distance, r.add_policy_distance());
    r.add_step_mult(c.step_mult);
    r.add_epsilon(c.epsilon);
    r.add_eta(c.eta);
    r.add_kl(c.kl);
    r.add_predicted_improvement(c.predicted_improvement);
    r.add_actual_improvement(c.actual_improvement);
    r.add_predicted_cost(c.predicted_cost);
    r.add_dual_converged(c.dual_converged);
    r.add_dual_iterations(c.dual_iterations);
    r.add_pd_fixes(c.pd_fixes);
    r.add_dynamics_repairs(c.dynamics_repairs);
    r.add_c_step_status(c.c_step_status);
  }
  r.set_policy_unstable(policy_unstable);
  int test_unstable = 0;
  for (const mdgps::PolicyEvaluation& e : report.test) {
    r.add_test_cost(e.cost);
    test_unstable += e.unstable ? 1 : 0;
    AddCurve(e.distance, r.add_test_distance());
  }
  r.set_test_unstable(test_unstable);
  r.set_s_step(report.s_step);
  if (report.s_step) {
    r.set_s_step_loss_before(report.s_step_loss_before);
    r.set_s_step_loss_after(report.s_step_loss_after);
  }
  for (int p = 0; p < mdgps::kNumPhases; ++p) {
    farm::PhaseSeconds* phase = r.add_seconds();
    phase->set_phase(mdgps::PhaseName(static_cast<mdgps::Phase>(p)));
    phase->set_seconds(report.seconds[p]);
  }
  return r;
}

JobOutcome MdgpsJobRunner::Run(const farm::Assign& job,
                               const std::function<void(farm::IterationResult)>& on_iteration,
                               const std::function<bool()>& should_stop) {
  JobOutcome outcome;
  try {
    const mdgps::MdgpsOptions options = mdgps::FromConfig(job.config());
    mdgps::MdgpsRun run(options, job.seed());
    const mdgps::RunStatus status = run.Run([&](const mdgps::IterationReport& report) {
      on_iteration(ToIterationResult(report));
      return should_stop() ? mdgps::IterationAction::kStop : mdgps::IterationAction::kContinue;
    });
    if (status.stopped) {
      outcome.kind = JobOutcome::Kind::kStopped;
    } else if (!status.ok) {
      outcome.kind = JobOutcome::Kind::kFailed;
      outcome.deterministic = true;  // same (options, seed) give the same numbers
      outcome.message = "numerical failure: " + status.ToString();
    }
  } catch (const std::invalid_argument& e) {
    outcome.kind = JobOutcome::Kind::kFailed;
    outcome.deterministic = true;
    outcome.message = std::string("invalid configuration: ") + e.what();
  } catch (const std::exception& e) {
    outcome.kind = JobOutcome::Kind::kFailed;
    outcome.deterministic = false;
    outcome.message = std::string("worker error: ") + e.what();
  }
  return outcome;
}

}  // namespace gps::farm_worker
