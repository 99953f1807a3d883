#include "gps/base/compute_level.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/policy/global_policy.h"
#include "gps/policy/mlp.h"
#include "gps/testing/schema_defaults.h"

namespace gps::policy {
namespace {

constexpr ComputeLevel kLevels[] = {ComputeLevel::kBaseline, ComputeLevel::kX86_64_v3,
                                    ComputeLevel::kX86_64_v4};

bool SameBits(const Eigen::Ref<const Eigen::MatrixXd>& a,
              const Eigen::Ref<const Eigen::MatrixXd>& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
  for (Eigen::Index j = 0; j < a.cols(); ++j) {
    for (Eigen::Index i = 0; i < a.rows(); ++i) {
      if (std::memcmp(&a.coeffRef(i, j), &b.coeffRef(i, j), sizeof(double)) != 0) return false;
    }
  }
  return true;
}

// What the CPU reports, independently of CheckComputeLevel's own list.
bool CpuHasLevel(ComputeLevel level) {
  if (level == ComputeLevel::kBaseline) return true;
#if defined(__x86_64__)
  const bool v3 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
                  __builtin_cpu_supports("bmi2");
  if (level == ComputeLevel::kX86_64_v3) return v3;
  return v3 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
         __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
#else
  return false;
#endif
}

// A vector whose data starts at the given offset (in doubles) from a 64-byte boundary: the same
// values at another alignment.
struct Shifted {
  Shifted(const Eigen::MatrixXd& m, int shift)
      : storage(static_cast<std::size_t>(m.size()) + 16, 0.0) {
    std::size_t start = 0;
    while ((reinterpret_cast<std::uintptr_t>(storage.data() + start) % 64) / 8 !=
           static_cast<std::uintptr_t>(shift)) {
      ++start;
    }
    data = storage.data() + start;
    for (Eigen::Index i = 0; i < m.size(); ++i) data[i] = m.data()[i];
    rows = m.rows();
    cols = m.cols();
  }
  Eigen::Map<Eigen::MatrixXd> map() { return Eigen::Map<Eigen::MatrixXd>(data, rows, cols); }
  std::vector<double> storage;
  double* data = nullptr;
  Eigen::Index rows = 0, cols = 0;
};

// One forward, backward (with input gradient) and Adam step of the default network at `level`,
// with every caller-owned buffer at `shift` doubles from a 64-byte boundary.
struct StepResult {
  Eigen::MatrixXd output, input_gradient;
  Eigen::VectorXd gradient, theta, m, v;
};

StepResult OneStep(ComputeLevel level, int batch, int shift) {
  RandomStream init(7, "compute-level/init");
  Mlp mlp(Mlp::DefaultLayerSizes());
  mlp.Initialize(MlpInit::kHeElu, init);
  EXPECT_TRUE(mlp.SetComputeLevel(level).ok());
  RandomStream data(7, "compute-level/data");
  Eigen::MatrixXd inputs(13, batch), output_gradient(4, batch);
  data.FillNormal(inputs);
  data.FillNormal(output_gradient);
  Eigen::MatrixXd zeros_grad = Eigen::MatrixXd::Zero(mlp.num_parameters(), 1);
  Shifted in(inputs, shift), og(output_gradient, shift), grad(zeros_grad, shift),
      m(zeros_grad, shift), v(zeros_grad, shift);
  Eigen::MatrixXd zeros_in = Eigen::MatrixXd::Zero(13, batch);
  Shifted input_gradient(zeros_in, shift);
  MlpWorkspace ws = mlp.MakeWorkspace(batch);
  mlp.Forward(in.map(), ws);
  StepResult result;
  result.output = ws.output();
  mlp.Backward(og.map(), ws, grad.map().col(0), input_gradient.map());
  mlp.AdamUpdate(grad.map().col(0), 0.9, 0.999, 1e-3, 1e-8, m.map().col(0), v.map().col(0));
  result.input_gradient = input_gradient.map();
  result.gradient = grad.map().col(0);
  result.theta = mlp.parameters();
  result.m = m.map().col(0);
  result.v = v.map().col(0);
  return result;
}

TEST(ComputeLevel, NamesRoundTrip) {
  for (ComputeLevel level : kLevels) {
    ComputeLevel parsed = ComputeLevel::kBaseline;
    ASSERT_TRUE(ParseComputeLevel(ComputeLevelName(level), &parsed));
    EXPECT_EQ(parsed, level);
  }
  ComputeLevel parsed = ComputeLevel::kX86_64_v3;
  EXPECT_FALSE(ParseComputeLevel("avx2", &parsed));
  EXPECT_EQ(parsed, ComputeLevel::kX86_64_v3);
}

TEST(ComputeLevel, CheckAgreesWithTheCpuAndRefusesWithAReason) {
  EXPECT_TRUE(CheckComputeLevel(ComputeLevel::kBaseline).ok());
  for (ComputeLevel level : {ComputeLevel::kX86_64_v3, ComputeLevel::kX86_64_v4}) {
    const Status status = CheckComputeLevel(level);
    EXPECT_EQ(status.ok(), CpuHasLevel(level)) << ComputeLevelName(level);
    if (status.ok()) continue;
    EXPECT_NE(status.message().find(ComputeLevelName(level)), std::string::npos)
        << status.message();
    // Refused: the network stays at the baseline, and a policy cannot be made at that level.
    Mlp mlp({3, 2});
    EXPECT_FALSE(mlp.SetComputeLevel(level).ok());
    EXPECT_EQ(mlp.compute_level(), ComputeLevel::kBaseline);
    GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
    options.compute_level = level;
    std::string why;
    EXPECT_FALSE(options.IsValid(&why));
    EXPECT_NE(why.find("compute level"), std::string::npos) << why;
    RandomStream stream(1, "compute-level/refuse");
    EXPECT_THROW(GlobalPolicy(13, 4, options, stream), std::invalid_argument);
  }
  EXPECT_FALSE(CheckComputeLevel(static_cast<ComputeLevel>(17)).ok());
}

TEST(ComputeLevel, EveryRunnableLevelComputesWhatTheBaselineComputes) {
  const StepResult base = OneStep(ComputeLevel::kBaseline, 25, 0);
  for (ComputeLevel level : {ComputeLevel::kX86_64_v3, ComputeLevel::kX86_64_v4}) {
    if (!CheckComputeLevel(level).ok()) continue;
    const StepResult other = OneStep(level, 25, 0);
    const auto near = [](const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
      return (a - b).norm() <= 1e-12 * (1.0 + b.norm());
    };
    EXPECT_TRUE(near(other.output, base.output)) << ComputeLevelName(level);
    EXPECT_TRUE(near(other.input_gradient, base.input_gradient)) << ComputeLevelName(level);
    EXPECT_TRUE(near(other.gradient, base.gradient)) << ComputeLevelName(level);
    EXPECT_TRUE(near(other.theta, base.theta)) << ComputeLevelName(level);
    // A level really is other code: FMA rounds the sums of the products differently. If these
    // were equal bit for bit, the level's compile flags would have been lost.
    EXPECT_FALSE(SameBits(other.gradient, base.gradient)) << ComputeLevelName(level);
  }
}

// The baseline keeps the code before levels existed, whose bias gradient (rowwise().sum()) rounds
// differently when the gradient vector is not 16-byte aligned; every Eigen and std heap block is,
// so the baseline is held to that. The other levels are independent of the alignment altogether
// (src/mlp_kernels_impl.h).
TEST(ComputeLevel, EachLevelGivesTheSameBitsWhereverTheCallersBuffersLie) {
  for (ComputeLevel level : kLevels) {
    if (!CheckComputeLevel(level).ok()) continue;
    const int step = level == ComputeLevel::kBaseline ? 2 : 1;
    for (int batch : {25, 7, 1}) {
      const StepResult reference = OneStep(level, batch, 0);
      for (int shift = step; shift < 8; shift += step) {
        const StepResult other = OneStep(level, batch, shift);
        EXPECT_TRUE(SameBits(other.output, reference.output)) << ComputeLevelName(level) << shift;
        EXPECT_TRUE(SameBits(other.input_gradient, reference.input_gradient))
            << ComputeLevelName(level) << " batch " << batch << " shift " << shift;
        EXPECT_TRUE(SameBits(other.gradient, reference.gradient))
            << ComputeLevelName(level) << " batch " << batch << " shift " << shift;
        EXPECT_TRUE(SameBits(other.theta, reference.theta)) << ComputeLevelName(level);
        EXPECT_TRUE(SameBits(other.m, reference.m) && SameBits(other.v, reference.v));
      }
    }
  }
}

TEST(ComputeLevel, AnSStepIsDeterministicAtEachLevel) {
  for (ComputeLevel level : kLevels) {
    if (!CheckComputeLevel(level).ok()) continue;
    PolicyTrainingSet data(13, 4, 200);
    RandomStream fill(3, "compute-level/set");
    fill.FillNormal(data.states);
    fill.FillNormal(data.target_means);
    for (int i = 0; i < data.rows(); ++i) data.precision(i) = Eigen::MatrixXd::Identity(4, 4);
    GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
    options.iterations = 40;
    options.compute_level = level;
    std::vector<Eigen::VectorXd> results;
    for (int run = 0; run < 2; ++run) {
      // A differently sized allocation in between moves the policy's buffers to other addresses.
      std::vector<double> spacer(static_cast<std::size_t>(run) * 3 + 1, 0.0);
      RandomStream init(5, "compute-level/init"), shuffle(5, "compute-level/shuffle");
      GlobalPolicy policy(13, 4, options, init);
      EXPECT_EQ(policy.network().compute_level(), level);
      policy.Fit(data, shuffle);
      results.push_back(policy.network().parameters());
    }
    EXPECT_TRUE(SameBits(results[0], results[1])) << ComputeLevelName(level);
  }
}

}  // namespace
}  // namespace gps::policy
