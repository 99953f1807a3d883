// Every setting of proto/experiment.proto is read by something, and the option structs take their
// defaults from the schema (sweeps/README.md, "Every key is read"). The configuration reaches the code only
// through gps::mdgps::FromConfig (MD-GPS) and the plant and demonstrator builders it shares with
// `gpsfarm fly` (RotorPlantFromConfig, DemonstratorFromConfig); every field of what they return is
// written out as text below, so a setting that changes none of it is read by nothing.

#include <cctype>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <gtest/gtest.h>

#include "gps/config/diagnostics.h"
#include "gps/config/experiment.h"
#include "gps/imitation/imitation.h"
#include "gps/mdgps/mdgps.h"
#include "proto/experiment.pb.h"

namespace gps::mdgps {
namespace {

namespace pb = google::protobuf;

// Comparable text of the option structs: one `name=value` line per member, doubles exact.
class Text {
 public:
  void Add(const std::string& name, double v) {
    char buffer[40];
    std::snprintf(buffer, sizeof buffer, "%.17g", v);
    Line(name, buffer);
  }
  void Add(const std::string& name, int v) { Line(name, std::to_string(v)); }
  void Add(const std::string& name, bool v) { Line(name, v ? "true" : "false"); }
  template <typename Enum>
  void AddEnum(const std::string& name, Enum v) {
    Line(name, std::to_string(static_cast<int>(v)));
  }
  void Add(const std::string& name, const Eigen::MatrixXd& m) {
    for (Eigen::Index i = 0; i < m.size(); ++i) Add(name + "[" + std::to_string(i) + "]", m(i));
  }
  void Add(const std::string& name, const std::vector<int>& v) {
    std::string s;
    for (int x : v) s += std::to_string(x) + ",";
    Line(name, s);
  }
  void Add(const std::string& name, const IterationWindow& w) {
    Add(name + ".first", w.first);
    Add(name + ".last", w.last);
  }
  void Add(const std::string& name, const control::ControllerGains& g) {
    Add(name + ".K_p", Eigen::MatrixXd(g.K_p));
    Add(name + ".K_v", Eigen::MatrixXd(g.K_v));
    Add(name + ".K_omega", Eigen::MatrixXd(g.K_omega));
    Add(name + ".K_xy", Eigen::MatrixXd(g.K_xy));
    Add(name + ".K_z", Eigen::MatrixXd(g.K_z));
    Add(name + ".reference_x_axis", Eigen::MatrixXd(g.reference_x_axis));
  }
  void Add(const std::string& name, const sim::QuadcopterParams& p) {
    Add(name + ".mass_kg", p.mass_kg);
    Add(name + ".gravity_mps2", p.gravity_mps2);
    Add(name + ".inertia_kgm2", Eigen::MatrixXd(p.inertia_kgm2));
    Add(name + ".drag", Eigen::MatrixXd(p.drag_Ns2pm2));
    Add(name + ".action_limit", Eigen::MatrixXd(p.action_limit));
  }
  void Add(const std::string& name, const DemonstrationSource& s) {
    AddEnum(name + ".kind", s.spec.kind);
    Add(name + ".target_offset_m", s.spec.target_offset_m);
    Add(name + ".noise_variance", s.spec.noise_variance);
    AddEnum(name + ".squiggly", s.spec.squiggly);
    Add(name + ".squiggly_std", s.spec.squiggly_std);
    Add(name + ".gains", s.spec.gains);
    Add(name + ".random_variance", s.random_variance);
  }
  void Add(const std::string& name, const dynamics::GmmPriorOptions& p) {
    Add(name + ".max_trajectories", p.max_trajectories);
    Add(name + ".min_clusters", p.min_clusters);
    Add(name + ".max_clusters", p.max_clusters);
    Add(name + ".min_samples_per_cluster", p.min_samples_per_cluster);
    Add(name + ".strength", p.strength);
    Add(name + ".gmm.em_max_iterations", p.gmm.em_max_iterations);
    Add(name + ".gmm.em_tolerance", p.gmm.em_tolerance);
    Add(name + ".gmm.em_jitter", p.gmm.em_jitter);
    Add(name + ".gmm.em_reboot_mass", p.gmm.em_reboot_mass);
    Add(name + ".gmm.warm_start", p.gmm.warm_start);
  }
  const std::string& str() const { return text_; }

 private:
  void Line(const std::string& name, const std::string& value) {
    text_ += name + "=" + value + "\n";
  }
  std::string text_;
};

std::string Describe(const MdgpsOptions& o) {
  Text t;
  t.Add("plant", o.plant);
  t.Add("dt_s", o.dt_s);
  t.Add("substeps", o.substeps);
  t.Add("T", o.T);
  t.Add("conditions", o.conditions);
  t.Add("held_out_conditions", o.held_out_conditions);
  t.Add("position_half_range_m", o.position_half_range_m);
  t.Add("samples_per_condition", o.samples_per_condition);
  t.Add("iterations", o.iterations);
  t.Add("target", Eigen::MatrixXd(o.target));
  t.Add("unstable_distance_m", o.unstable_distance_m);
  t.Add("sub_policy_source", o.sub_policy_source);
  const control::SubPolicyOptions& s = o.sub_policy;
  t.Add("sub_policy.regression_rollouts", s.regression_rollouts);
  t.Add("sub_policy.regression_noise_variance", s.regression_noise_variance);
  t.Add("sub_policy.ridge_lambda", s.ridge_lambda);
  t.Add("sub_policy.ridge_lambda_relative", s.ridge_lambda_relative);
  t.Add("sub_policy.pooling_half_width", s.pooling_half_width);
  t.Add("sub_policy.sub_policy_variance", s.sub_policy_variance);
  t.Add("sub_policy.variance_discount", s.variance_discount);
  t.AddEnum("sub_policy.schedule_direction", s.schedule_direction);
  t.Add("demonstration_cost_iterations", o.demonstration_cost_iterations);
  t.Add("noise.smooth", o.noise.smooth);
  t.Add("noise.smooth_sigma_steps", o.noise.smooth_sigma_steps);
  t.Add("noise.renormalise", o.noise.renormalise);
  t.Add("noise.truncate_sigmas", o.noise.truncate_sigmas);
  t.Add("dynamics_prior", o.dynamics_prior);
  t.Add("dynamics_fit.regularization", o.dynamics_fit.regularization);
  t.Add("dynamics_fit.initial_state_variance", o.dynamics_fit.initial_state_variance);
  t.AddEnum("dynamics_fit.initial_state_form", o.dynamics_fit.initial_state_form);
  t.Add("policy_prior", o.policy_prior);
  t.AddEnum("policy_sample_mode", o.policy_sample_mode);
  t.Add("policy_fit.state_regularization", o.policy_fit.state_regularization);
  const traj::CStepOptions& c = o.c_step;
  t.AddEnum("c_step.dual_search", c.dual_search);
  t.AddEnum("c_step.kl_form", c.kl_form);
  t.Add("c_step.eta_min", c.eta_min);
  t.Add("c_step.eta_max", c.eta_max);
  t.Add("c_step.max_iterations", c.max_iterations);
  t.Add("c_step.kl_tolerance", c.kl_tolerance);
  t.Add("c_step.bisection_step_cap", c.bisection_step_cap);
  t.Add("c_step.pd_fix_initial", c.pd_fix_initial);
  t.Add("c_step.max_entropy_weight", c.max_entropy_weight);
  t.Add("c_step.relative_cov_jitter", c.relative_cov_jitter);
  t.Add("c_step.anchor_fallback", c.anchor_fallback);
  t.Add("eta_initial", o.eta_initial);
  t.AddEnum("step_rule", o.step_rule);
  t.Add("step.adaptation_factor", o.step.adaptation_factor);
  t.Add("step.min_step_mult", o.step.min_step_mult);
  t.Add("step.max_step_mult", o.step.max_step_mult);
  t.Add("step.min_improvement_gap", o.step.min_improvement_gap);
  t.Add("step.kl_step", o.step.kl_step);
  t.Add("initial_step_mult", o.initial_step_mult);
  const policy::GlobalPolicyOptions& p = o.policy;
  t.Add("policy.hidden_sizes", p.hidden_sizes);
  t.AddEnum("policy.init", p.init);
  t.Add("policy.learning_rate", p.learning_rate);
  t.Add("policy.beta1", p.beta1);
  t.Add("policy.beta2", p.beta2);
  t.Add("policy.epsilon", p.epsilon);
  t.Add("policy.weight_decay", p.weight_decay);
  t.Add("policy.batch_size", p.batch_size);
  t.Add("policy.iterations", p.iterations);
  t.AddEnum("policy.covariance", p.covariance);
  t.Add("policy.constant_variance", p.constant_variance);
  t.Add("policy.freeze_covariance_at", p.freeze_covariance_at);
  t.AddEnum("policy.shuffle", p.shuffle);
  t.Add("policy.observation_std_floor", p.observation_std_floor);
  t.Add("policy.initial_variance", p.initial_variance);
  t.AddEnum("policy.compute_level", p.compute_level);
  t.Add("supervised", o.supervised);
  t.Add("anchor_sub_policy", o.anchor_sub_policy);
  t.Add("sample_sub_policy", o.sample_sub_policy);
  t.AddEnum("first_iteration", o.first_iteration);
  t.Add("pretrain_policy", o.pretrain_policy);
  t.Add("pretrain_policy_rollouts", o.pretrain_policy_rollouts);
  t.Add("pretrain_dynamics", o.pretrain_dynamics);
  t.Add("pretrain_dynamics_rollouts", o.pretrain_dynamics_rollouts);
  t.Add("generating", o.generating);
  t.Add("imitation", o.imitation);
  t.Add("rollout_noise_variance", o.rollout_noise_variance);
  return t.str();
}

std::string Describe(const RotorPlantSettings& r) {
  Text t;
  t.Add("body", r.params.body);
  t.Add("lift_coefficient", r.params.lift_coefficient);
  t.Add("drag_torque_coefficient", r.params.drag_torque_coefficient);
  t.Add("propeller_inertia_kgm2", r.params.propeller_inertia_kgm2);
  t.Add("max_motor_torque_nm", r.params.max_motor_torque_nm);
  t.Add("arm_x_m", r.params.arm_x_m);
  t.Add("arm_y_m", r.params.arm_y_m);
  t.Add("rate_gain", r.params.rate_gain);
  t.AddEnum("yaw_allocation", r.params.yaw_allocation);
  t.Add("integration_step_s", r.integration_step_s);
  return t.str();
}

// Everything the configuration maps to, through the functions the worker and `fly` call.
std::string Mapped(const config::ExperimentConfig& c) {
  std::string out;
  try {
    out += "mdgps:\n" + Describe(FromConfig(c));
  } catch (const std::invalid_argument& e) {
    out += std::string("mdgps refused: ") + e.what() + "\n";
  }
  // The imitation baselines (worker/imitation): `algorithm` picks the runner; `bc.*` and
  // `dagger.*` are read by their algorithm, so each is mapped as if chosen.
  out +=
      std::string("algorithm: ") + config::ExperimentConfig::Algorithm_Name(c.algorithm()) + "\n";
  for (const auto algorithm : {config::ExperimentConfig::BC, config::ExperimentConfig::DAGGER}) {
    config::ExperimentConfig as = c;
    as.set_algorithm(algorithm);
    try {
      const imitation::ImitationOptions o = imitation::FromConfig(as);
      char line[160];
      std::snprintf(line, sizeof line, "%s: rollouts %d noise %.17g beta_decay %.17g\n",
                    config::ExperimentConfig::Algorithm_Name(algorithm).c_str(),
                    o.rollouts_per_condition, o.noise_variance, o.beta_decay);
      out += line;
    } catch (const std::invalid_argument& e) {
      out += std::string("imitation refused: ") + e.what() + "\n";
    }
  }
  out += "rotor plant:\n" + Describe(RotorPlantFromConfig(c));
  Text gains;
  gains.Add("demonstrator", DemonstratorFromConfig(c));
  return out + gains.str();
}

// A leaf field of ExperimentConfig: the chain of fields from the root.
using FieldPath = std::vector<const pb::FieldDescriptor*>;

void CollectLeaves(const pb::Descriptor* d, FieldPath prefix, std::vector<FieldPath>* out) {
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    FieldPath path = prefix;
    path.push_back(f);
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE && !f->is_repeated()) {
      CollectLeaves(f->message_type(), path, out);
    } else {
      out->push_back(path);
    }
  }
}

std::string Name(const FieldPath& path) {
  std::string name;
  for (const auto* f : path) name += (name.empty() ? "" : ".") + f->name();
  return name;
}

// Candidate values for a field other than `config`'s, inside the .proto's bounds; written as
// the value of an override (`key=value`), so the loader's own range and cross-field checks apply.
std::vector<std::string> Candidates(const pb::Message& parent, const pb::FieldDescriptor* f) {
  const pb::Reflection* r = parent.GetReflection();
  std::vector<std::string> out;
  auto number = [](double v) {
    char buffer[40];
    std::snprintf(buffer, sizeof buffer, "%.17g", v);
    return std::string(buffer);
  };
  switch (f->cpp_type()) {
    case pb::FieldDescriptor::CPPTYPE_DOUBLE: {
      const double v = r->GetDouble(parent, f);
      for (double c : {v * 1.5, v * 0.5, v + 1.0, v + 0.1, v - 0.1, v * 0.999, 0.5}) {
        if (c != v) out.push_back(number(c));
      }
      break;
    }
    case pb::FieldDescriptor::CPPTYPE_INT32: {
      if (f->is_repeated()) {
        out = {"[64]", "[32, 32, 32]"};
        break;
      }
      const int v = r->GetInt32(parent, f);
      for (int c : {v + 1, v - 1, v * 2, 1}) {
        if (c != v) out.push_back(std::to_string(c));
      }
      break;
    }
    case pb::FieldDescriptor::CPPTYPE_BOOL:
      out.push_back(r->GetBool(parent, f) ? "false" : "true");
      break;
    case pb::FieldDescriptor::CPPTYPE_ENUM: {
      const int v = r->GetEnumValue(parent, f);
      for (int i = 0; i < f->enum_type()->value_count(); ++i) {
        const pb::EnumValueDescriptor* e = f->enum_type()->value(i);
        if (e->number() == v) continue;
        std::string lower = e->name();
        for (char& ch : lower) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
        out.push_back(lower);
      }
      break;
    }
    default: ADD_FAILURE() << f->full_name() << ": a field type this test cannot perturb";
  }
  return out;
}

const pb::Message& Parent(const pb::Message& root, const FieldPath& path) {
  const pb::Message* m = &root;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    m = &m->GetReflection()->GetMessage(*m, path[i]);
  }
  return *m;
}

TEST(ConfigCoverageTest, EverySettingChangesWhatTheWorkerAndFlyRun) {
  const config::ExperimentConfig defaults = config::DefaultExperimentConfig();
  const std::string base = Mapped(defaults);
  std::vector<FieldPath> leaves;
  CollectLeaves(config::ExperimentConfig::descriptor(), {}, &leaves);
  ASSERT_GT(leaves.size(), 100u);
  int perturbed = 0;
  for (const FieldPath& path : leaves) {
    const std::string key = Name(path);
    SCOPED_TRACE(key);
    const std::vector<std::string> candidates = Candidates(Parent(defaults, path), path.back());
    // An enum with a single value (optimizer.kind: adam) offers no other value to set.
    if (candidates.empty() && path.back()->cpp_type() == pb::FieldDescriptor::CPPTYPE_ENUM) {
      continue;
    }
    bool valid = false;
    bool changed = false;
    std::vector<std::string> tried;
    for (const std::string& value : candidates) {
      config::ExperimentConfig c = defaults;
      try {
        config::ApplyOverride(&c, key + "=" + value);
      } catch (const config::SweepError&) {
        continue;  // out of the .proto's bounds or against a cross-field rule
      }
      valid = true;
      tried.push_back(value);
      if (Mapped(c) != base) {
        changed = true;
        break;
      }
    }
    EXPECT_TRUE(valid) << key << ": no candidate value passes the configuration's checks";
    if (valid) {
      ++perturbed;
      std::string values;
      for (const auto& v : tried) values += " " + v;
      EXPECT_TRUE(changed) << key << " is read by nothing: setting it to" << values
                           << " changes neither MdgpsOptions nor the plant or the demonstrator";
    }
  }
  EXPECT_GT(perturbed, 100);
}

// The lines of `a` (a struct's default state) that differ from `b` (the schema's defaults).
std::string DifferentLines(const std::string& a, const std::string& b) {
  std::istringstream x(a), y(b);
  std::string line_a, line_b, out;
  while (std::getline(x, line_a) && std::getline(y, line_b)) {
    if (line_a != line_b) out += "  struct default " + line_a + ", schema " + line_b + "\n";
  }
  return out;
}

// The option structs hold no defaults (sweeps/README.md "One definition per setting"): the schema's, through
// DefaultOptions(), pass IsValid; a default-constructed struct, all zeros, fails it loudly.
TEST(ConfigCoverageTest, DefaultOptionsAreTheSchemasAndTheZeroStateIsInvalid) {
  const MdgpsOptions defaults = DefaultOptions();
  std::string why;
  EXPECT_TRUE(defaults.IsValid(&why)) << why;
  EXPECT_EQ(Describe(defaults), Describe(FromConfig(config::DefaultExperimentConfig())));
  EXPECT_FALSE(MdgpsOptions{}.IsValid(&why));
  EXPECT_FALSE(why.empty());
}

// The plant's and the demonstrator's own defaults (sim::RotorParams, ControllerGains::Smooth) are
// the schema's.
TEST(ConfigCoverageTest, PlantAndDemonstratorDefaultToTheSchema) {
  const config::ExperimentConfig defaults = config::DefaultExperimentConfig();
  const RotorPlantSettings rotor = RotorPlantFromConfig(defaults);
  EXPECT_EQ(DifferentLines(Describe(RotorPlantSettings{sim::RotorParams{}, 1e-5}), Describe(rotor)),
            "");
  // The rotor plant's own default step (its constructor's) is the schema's.
  EXPECT_EQ(sim::RotorQuadcopter().internal_steps(),
            sim::RotorQuadcopter({}, 0.03, rotor.integration_step_s).internal_steps());
  Text a, b;
  a.Add("gains", control::ControllerGains::Smooth());
  b.Add("gains", DemonstratorFromConfig(defaults));
  EXPECT_EQ(DifferentLines(a.str(), b.str()), "");
}

}  // namespace
}  // namespace gps::mdgps
