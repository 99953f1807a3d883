// No heap allocation in the S-step's minibatch loop, in batched evaluation or in Act() after
// warm-up. This binary interposes the C allocator (glibc): Eigen allocates with std::malloc and
// the default operator new calls malloc too, so counting malloc/calloc/realloc/memalign catches
// every heap allocation of the process. Kept in its own binary so no other test is affected.

#include <cstddef>
#include <cstdint>

#include <gtest/gtest.h>
#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/policy/global_policy.h"
#include "gps/testing/allocation_counter.h"
#include "gps/testing/schema_defaults.h"

namespace {
std::int64_t* volatile g_sink = nullptr;  // keeps the compiler from eliding new/delete
}  // namespace

namespace gps::policy {
namespace {

using gps::testing::AllocationsDuring;

PolicyTrainingSet MakeData(int rows, RandomStream& stream) {
  PolicyTrainingSet data(13, 4, rows);
  stream.FillNormal(data.states);
  stream.FillNormal(data.target_means);
  for (int i = 0; i < rows; ++i) {
    data.precision(i) = Eigen::MatrixXd::Identity(4, 4) * (1.0 + (i % 7));
  }
  return data;
}

TEST(Allocation, CounterSeesEigenAndNewAllocations) {
  // The counter itself must work, or the zero counts below would mean nothing.
  EXPECT_GE(AllocationsDuring([] {
              Eigen::MatrixXd m(50, 50);
              m.setZero();
              EXPECT_EQ(m(0, 0), 0.0);
            }),
            1);
  EXPECT_GE(
      AllocationsDuring([] {
        g_sink =
            new std::int64_t[static_cast<std::size_t>(gps::testing::internal::g_allocations) + 4];
        delete[] g_sink;
      }),
      1);
}

TEST(Allocation, MinibatchStepAllocatesNothing) {
  RandomStream stream(1, "alloc");
  Mlp mlp(Mlp::DefaultLayerSizes());
  mlp.Initialize(MlpInit::kHeElu, stream);
  LossWorkspace ws = MakeLossWorkspace(mlp, 25);
  Eigen::MatrixXd inputs(13, 25), targets(4, 25), precisions(4, 100);
  stream.FillNormal(inputs);
  stream.FillNormal(targets);
  for (int j = 0; j < 25; ++j) precisions.middleCols(4 * j, 4).setIdentity();
  Eigen::VectorXd gradient(mlp.num_parameters());
  Eigen::MatrixXd input_gradient(13, 25);
  EXPECT_EQ(AllocationsDuring([&] {
              for (int i = 0; i < 3; ++i) {
                PrecisionWeightedLoss(mlp, inputs, targets, precisions, 25.0, 5e-3, ws, gradient);
                mlp.Backward(ws.output_gradient, ws.mlp, gradient, input_gradient);
              }
            }),
            0);
}

TEST(Allocation, FitAfterWarmUpAllocatesNothing) {
  RandomStream stream(2, "alloc");
  const PolicyTrainingSet data = MakeData(4 * 5 * 80, stream);
  for (CovarianceMode mode : {CovarianceMode::kFull, CovarianceMode::kDiagonal}) {
    GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
    options.iterations = 100;
    options.covariance = mode;
    RandomStream init(3, "init"), shuffle(4, "shuffle");
    GlobalPolicy policy(13, 4, options, init);
    policy.Fit(data, shuffle);  // warm-up: sizes the per-data-set buffers
    // The whole second S-step (normalisation, 100 minibatch steps with reshuffles, closed-form
    // covariance, loss reports) runs without touching the heap.
    EXPECT_EQ(AllocationsDuring([&] { policy.Fit(data, shuffle); }), 0);
  }
}

TEST(Allocation, MeansAndActAllocateNothing) {
  RandomStream stream(5, "alloc");
  const PolicyTrainingSet data = MakeData(4 * 5 * 80, stream);
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.iterations = 10;
  RandomStream init(6, "init"), shuffle(7, "shuffle");
  GlobalPolicy policy(13, 4, options, init);
  policy.Fit(data, shuffle);
  PolicyWorkspace batch_ws = policy.MakeWorkspace(400), single_ws = policy.MakeWorkspace(1);
  Eigen::MatrixXd means(4, data.rows());
  Eigen::VectorXd u(4), xi(4);
  xi << 0.1, -0.2, 0.3, 0.4;
  EXPECT_EQ(AllocationsDuring([&] {
              policy.Means(data.states, means, batch_ws);
              for (int i = 0; i < 10; ++i) policy.Act(data.states.col(i), xi, u, single_ws);
              policy.DataLoss(data, batch_ws);
            }),
            0);
}

}  // namespace
}  // namespace gps::policy
