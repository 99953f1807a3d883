// The imitation baselines (worker/imitation): BC recovers a known linear policy from noiseless
// demonstrations, DAgger's data set grows by exactly the states it visits, the β schedule of Ross
// et al. 2011, absent (not zero) C-step fields, and the same bits for the same seed — in-process,
// through the farm worker's job runner and through `gpsfarm train`.

#include "gps/imitation/imitation.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/farm_worker/job_runner.h"
#include "gps/mdgps/pretraining.h"
#include "gps/results/iteration_result.h"
#include "gps/train/train.h"
#include "proto/experiment.pb.h"

namespace gps::imitation {
namespace {

// A small run: few conditions and rollouts, a short S-step.
ImitationOptions Small(Algorithm algorithm) {
  ImitationOptions o = DefaultOptions(algorithm);
  o.base.conditions = 2;
  o.base.held_out_conditions = 2;
  o.base.iterations = 3;
  o.base.policy.iterations = 60;
  o.rollouts_per_condition = 2;
  return o;
}

// The schema holds the defaults (DefaultOptions); the struct's own zero state is rejected.
TEST(ImitationOptionsTest, DefaultOptionsAreValidAndTheZeroStateIsNot) {
  std::string why;
  EXPECT_TRUE(DefaultOptions(Algorithm::kBc).IsValid(&why)) << why;
  EXPECT_TRUE(DefaultOptions(Algorithm::kDagger).IsValid(&why)) << why;
  EXPECT_EQ(DefaultOptions(Algorithm::kDagger).algorithm, Algorithm::kDagger);
  EXPECT_FALSE(ImitationOptions{}.IsValid(&why));
  EXPECT_FALSE(why.empty());
}

std::vector<mdgps::IterationReport> RunAll(ImitationRun& run) {
  std::vector<mdgps::IterationReport> reports;
  const mdgps::RunStatus status = run.Run([&](const mdgps::IterationReport& r) {
    reports.push_back(r);
    return mdgps::IterationAction::kContinue;
  });
  EXPECT_TRUE(status.ok) << status.ToString();
  return reports;
}

// The wire message without its wall times, serialised: equal strings = equal bits.
std::string Bits(const mdgps::IterationReport& report) {
  farm::IterationResult r = results::ToIterationResult(report);
  r.clear_seconds();
  return r.SerializeAsString();
}

TEST(DaggerBeta, FollowsRossEtAlSchedule) {
  EXPECT_EQ(DaggerBeta(0.5, 1), 1.0);
  EXPECT_EQ(DaggerBeta(0.5, 2), 0.5);
  EXPECT_EQ(DaggerBeta(0.5, 3), 0.25);
  EXPECT_EQ(DaggerBeta(0.5, 11), std::pow(0.5, 10));
  EXPECT_EQ(DaggerBeta(0.0, 1), 1.0);  // β_1 = 1 for every p
  EXPECT_EQ(DaggerBeta(0.0, 2), 0.0);
  EXPECT_EQ(DaggerBeta(1.0, 30), 1.0);
}

TEST(ImitationRun, SamplerFollowsTheSchedule) {
  ImitationOptions o = Small(Algorithm::kDagger);
  o.base.iterations = 2;
  ImitationRun dagger(o, 1);
  const std::vector<mdgps::IterationReport> d = RunAll(dagger);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].sampler, mdgps::SamplerKind::kDemonstrator);  // β_1 = 1
  EXPECT_EQ(d[1].sampler, mdgps::SamplerKind::kMixture);
  o.beta_decay = 0.0;
  ImitationRun learner_only(o, 1);
  EXPECT_EQ(RunAll(learner_only)[1].sampler, mdgps::SamplerKind::kGlobalPolicy);
}

TEST(ImitationRun, BcRecoversALinearPolicyFromNoiselessDemonstrations) {
  ImitationOptions o = Small(Algorithm::kBc);
  o.base.conditions = 6;
  o.base.held_out_conditions = 1;
  o.base.iterations = 2;
  o.base.policy.hidden_sizes = {};  // a linear network can represent the demonstrator exactly
  o.base.policy.weight_decay = 0.0;
  o.base.policy.learning_rate = 3e-3;
  o.base.policy.iterations = 3000;
  o.rollouts_per_condition = 1;
  o.noise_variance = 0.0;
  // u = u_0 + K x: thrust feedback on x, z and v_z, no moments (the body stays level).
  const double hover = o.base.plant.mass_kg * o.base.plant.gravity_mps2;
  const auto linear = [hover](const sim::State& x) {
    sim::Action u = sim::Action::Zero();
    u(0) = hover + 0.3 * x(0) - 2.0 * x(2) - 1.5 * x(5);
    return u;
  };
  o.demonstrator_override = [linear](const sim::State& x, int) { return linear(x); };
  ImitationRun run(o, 3);
  RunAll(run);
  // The demonstrator's own flight from a condition the data never saw, and π_θ's actions there.
  const sim::SimplifiedQuadcopter plant(o.base.plant, o.base.dt_s, o.base.substeps);
  const control::Rollout flown = control::RunRollout(
      plant, o.demonstrator_override, sim::StateAtRest(Eigen::Vector3d(0.7, -1.1, 1.3)), o.base.T,
      o.base.target);
  policy::PolicyWorkspace ws = run.global_policy().MakeWorkspace(1);
  Eigen::VectorXd u(4);
  double worst = 0.0;
  for (int t = 0; t < o.base.T; ++t) {
    const sim::State x = flown.X.row(t).transpose();
    run.global_policy().Act(x, Eigen::VectorXd::Zero(4), u, ws);
    worst = std::max(worst, (u - linear(x)).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 0.02 * hover) << "largest action error " << worst << " N";
}

TEST(ImitationRun, DaggerDataGrowsByExactlyTheVisitedStates) {
  ImitationOptions o = Small(Algorithm::kDagger);
  const control::PolicyFunction demonstrator = mdgps::SourcePolicy(
      o.base.sub_policy_source, sim::SimplifiedQuadcopter(o.base.plant, o.base.dt_s, 1),
      sim::State::Zero(), o.base.T, o.base.target, 0, 0);  // high quality: the same every condition
  ImitationRun run(o, 5);
  const int M = o.base.conditions, R = o.rollouts_per_condition, T = o.base.T;
  int iterations = 0;
  const mdgps::RunStatus status = run.Run([&](const mdgps::IterationReport& report) {
    ++iterations;
    const policy::PolicyTrainingSet& data = run.data();
    EXPECT_EQ(data.rows(), report.iteration * M * R * T);
    // The newest M·R·T rows are this iteration's rollouts, step by step, labelled by the
    // demonstrator at the state.
    int row = (report.iteration - 1) * M * R * T;
    for (int m = 0; m < M; ++m) {
      for (int r = 0; r < R; ++r) {
        for (int t = 0; t < T; ++t, ++row) {
          const sim::State x = data.states.col(row);
          EXPECT_DOUBLE_EQ((x.head<3>() - o.base.target).norm(),
                           report.conditions[m].sample_distances(r, t));
          EXPECT_EQ(data.target_means.col(row), demonstrator(x, t));
        }
      }
    }
    return mdgps::IterationAction::kContinue;
  });
  EXPECT_TRUE(status.ok) << status.ToString();
  EXPECT_EQ(iterations, o.base.iterations);
}

TEST(ImitationRun, SameSeedSameBitsAndAbsentCStepFields) {
  for (Algorithm algorithm : {Algorithm::kBc, Algorithm::kDagger}) {
    SCOPED_TRACE(AlgorithmName(algorithm));
    ImitationRun a(Small(algorithm), 7), b(Small(algorithm), 7), c(Small(algorithm), 8);
    const auto ra = RunAll(a), rb = RunAll(b), rc = RunAll(c);
    ASSERT_EQ(ra.size(), rb.size());
    for (std::size_t i = 0; i < ra.size(); ++i) EXPECT_EQ(Bits(ra[i]), Bits(rb[i]));
    EXPECT_NE(Bits(ra.back()), Bits(rc.back()));
    EXPECT_EQ(a.global_policy().Serialize(), b.global_policy().Serialize());

    const farm::IterationResult r = results::ToIterationResult(ra.back());
    EXPECT_FALSE(r.has_anchor());
    EXPECT_FALSE(r.has_demonstration_cost());
    EXPECT_TRUE(r.has_s_step_loss_after());
    for (const farm::ConditionResult& cr : r.conditions()) {
      EXPECT_FALSE(cr.has_step_mult() || cr.has_eta() || cr.has_kl() || cr.has_c_step_status());
      EXPECT_EQ(cr.sample_cost_size(), 2);
    }
    const std::string json = results::IterationJson(r);
    EXPECT_NE(json.find("\"anchor\":null"), std::string::npos);
    EXPECT_NE(json.find("\"step_mult\":[null,null]"), std::string::npos);
  }
}

TEST(FromConfig, MapsTheBlocksAndRefusesMdgps) {
  config::ExperimentConfig c = config::Resolved(config::ExperimentConfig());
  EXPECT_THROW(FromConfig(c), std::invalid_argument);
  c.set_algorithm(config::ExperimentConfig::DAGGER);
  c.mutable_dagger()->set_beta_decay(0.25);
  ImitationOptions o = FromConfig(c);
  EXPECT_EQ(o.algorithm, Algorithm::kDagger);
  EXPECT_EQ(o.rollouts_per_condition, c.samples_per_condition());  // 0 → MD-GPS's N
  EXPECT_EQ(o.beta_decay, 0.25);
  c.set_algorithm(config::ExperimentConfig::BC);
  c.mutable_bc()->set_rollouts_per_condition(9);
  o = FromConfig(c);
  EXPECT_EQ(o.algorithm, Algorithm::kBc);
  EXPECT_EQ(o.rollouts_per_condition, 9);
  // Nothing is flown before iteration 1.
  EXPECT_EQ(config::CountRolloutsBeforeIteration1(c).total(), 0);
}

std::string WithoutTimes(const std::string& line) {
  return line.substr(0, line.find(",\"seconds\":"));
}

// The farm worker's runner and `gpsfarm train` (its library) give the same bits.
TEST(RunExperiment, WorkerPathAndTrainGiveTheSameBits) {
  const std::string sweep_path = std::string(GPS_SOURCE_DIR) + "/sweeps/baselines.yaml";
  const std::vector<std::string> sets = {"policy.iterations=40", "conditions.training=2",
                                         "conditions.held_out=2", "samples_per_condition=2"};
  config::Sweep sweep;
  ASSERT_TRUE(config::LoadSweep(sweep_path, {}, &sweep, {}).ok());
  for (const char* experiment : {"BC-D", "DAGGER-B"}) {
    SCOPED_TRACE(experiment);
    farm::Assign job;
    job.set_seed(2);
    *job.mutable_config() = sweep.FindExperiment(experiment)->config;
    config::ApplyOverrides(job.mutable_config(), sets);
    job.mutable_config()->set_iterations(2);
    std::vector<std::string> worker_lines;
    farm_worker::MdgpsJobRunner runner;
    const farm_worker::JobOutcome outcome = runner.Run(
        job,
        [&](farm::IterationResult r) {
          worker_lines.push_back(WithoutTimes(results::IterationJson(r)));
        },
        [] { return false; });
    EXPECT_EQ(outcome.kind, farm_worker::JobOutcome::Kind::kCompleted) << outcome.message;

    train::TrainOptions options;
    options.sweep_path = sweep_path;
    options.experiment = experiment;
    options.seed = 2;
    options.iterations = 2;
    options.sets = sets;
    options.quiet = true;
    options.jsonl_path = ::testing::TempDir() + "/imitation_train.jsonl";
    std::ostringstream out;
    const gps::Status status = train::RunTrain(options, out);
    ASSERT_TRUE(status.ok()) << status.ToString();
    std::ifstream in(options.jsonl_path);
    std::vector<std::string> train_lines;
    for (std::string line; std::getline(in, line);) train_lines.push_back(WithoutTimes(line));
    EXPECT_EQ(worker_lines, train_lines);
    EXPECT_EQ(train_lines.size(), 2u);
    std::remove(options.jsonl_path.c_str());
  }
}

// `gpsfarm train`'s table keeps its columns under their headings for a baseline's sampler
// ("demonstrator", the longest name) as for MD-GPS's.
TEST(RunExperiment, TrainTableColumnsStayUnderTheirHeadings) {
  for (const char* experiment : {"BC-D", "RQ-CTRL"}) {
    SCOPED_TRACE(experiment);
    train::TrainOptions options;
    options.sweep_path = std::string(GPS_SOURCE_DIR) + "/sweeps/baselines.yaml";
    options.experiment = experiment;
    options.iterations = 1;
    options.sets = {"policy.iterations=20", "conditions.training=2", "conditions.held_out=2",
                    "samples_per_condition=2"};
    std::ostringstream out;
    const gps::Status status = train::RunTrain(options, out);
    ASSERT_TRUE(status.ok()) << status.ToString();
    std::istringstream lines(out.str());
    std::string header, row;
    while (std::getline(lines, header) && header.rfind("iter ", 0) != 0) {
    }
    ASSERT_TRUE(std::getline(lines, row)) << out.str();
    const std::size_t anchor = header.find("anchor");
    ASSERT_NE(anchor, std::string::npos) << header;
    EXPECT_EQ(row[anchor - 1], ' ') << header << "\n" << row;
    EXPECT_NE(row[anchor], ' ') << header << "\n" << row;
    EXPECT_EQ(row.size(), header.size()) << header << "\n" << row;
  }
}

}  // namespace
}  // namespace gps::imitation
