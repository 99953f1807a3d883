// Throughput of the plants and the demonstrator on one core. Prints a table; run a Release build.
// Rates are per second of this thread's CPU time (CLOCK_THREAD_CPUTIME_ID), so a loaded machine
// does not deflate them; wall-clock rates are printed alongside.

#include <chrono>
#include <cstdio>
#include <ctime>

#include <Eigen/Core>

#include "gps/control/tilt_controller.h"
#include "gps/sim/quadcopter.h"
#include "gps/sim/rotor_quadcopter.h"

namespace {

using Clock = std::chrono::steady_clock;
volatile double g_sink = 0.0;  // keeps every result observable

double ThreadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

struct Rate {
  double cpu = 0;   // per CPU second
  double wall = 0;  // per wall second
};

template <typename F>
Rate PerSecond(long count, F&& body) {
  const auto wall_start = Clock::now();
  const double cpu_start = ThreadCpuSeconds();
  body();
  const double cpu = ThreadCpuSeconds() - cpu_start;
  const double wall = std::chrono::duration<double>(Clock::now() - wall_start).count();
  return {count / cpu, count / wall};
}

}  // namespace

int main() {
  using namespace gps;
  const sim::SimplifiedQuadcopter simplified;
  const sim::RotorQuadcopter rotor_period;                  // dt 0.03, 3000 internal steps
  const sim::RotorQuadcopter rotor_single({}, 1e-5, 1e-5);  // one internal step per Step()
  const control::TiltPrioritizedController controller(control::ControllerGains::Smooth(),
                                                      sim::QuadcopterParams{});
  const sim::Action hover(0.468 * 9.81, 1e-3, -1e-3, 1e-4);

  constexpr long kSimplifiedSteps = 4'000'000;
  const Rate simplified_rate = PerSecond(kSimplifiedSteps, [&] {
    sim::State x = sim::StateAtRest(Eigen::Vector3d(1, -1, 0.5));
    for (long i = 0; i < kSimplifiedSteps; ++i) {
      x = simplified.Step(x, hover);
      if ((i & 1023) == 0) x = sim::StateAtRest(Eigen::Vector3d(1, -1, 0.5));
    }
    g_sink = g_sink + x.sum();
  });

  constexpr long kInternalSteps = 1'000'000;
  const Rate internal_rate = PerSecond(kInternalSteps, [&] {
    sim::RotorState x = rotor_single.HoverAt(Eigen::Vector3d::Zero());
    for (long i = 0; i < kInternalSteps; ++i) x = rotor_single.Step(x, hover);
    g_sink = g_sink + x.sum();
  });

  constexpr long kPeriods = 300;
  const Rate period_rate = PerSecond(kPeriods, [&] {
    sim::RotorState x = rotor_period.HoverAt(Eigen::Vector3d::Zero());
    for (long i = 0; i < kPeriods; ++i) x = rotor_period.Step(x, hover);
    g_sink = g_sink + x.sum();
  });

  constexpr long kControls = 4'000'000;
  const Rate control_rate = PerSecond(kControls, [&] {
    sim::State x = sim::StateAtRest(Eigen::Vector3d(1.5, -1.0, 0.7));
    x(sim::StateIndex::kRate) = 0.3;
    double acc = 0;
    for (long i = 0; i < kControls; ++i) {
      x(0) = 1.5 + 1e-9 * static_cast<double>(i & 1023);  // vary the input so nothing is hoisted
      acc += controller.Compute(x, Eigen::Vector3d::Zero()).sum();
    }
    g_sink = g_sink + acc;
  });

  std::printf("%-52s %12s %12s\n", "quantity (one core)", "per cpu-s", "per wall-s");
  const auto row = [](const char* name, const Rate& r) {
    std::printf("%-52s %12.3e %12.3e\n", name, r.cpu, r.wall);
  };
  row("simplified plant RK4 steps (dt 0.03, 1 substep)", simplified_rate);
  row("rotor plant internal steps (1e-5 s, motor ctl + RK4)", internal_rate);
  row("rotor plant control periods (0.03 s = 3000 steps)", period_rate);
  row("tilt controller evaluations (smooth gains)", control_rate);
  return g_sink == 12345.678 ? 1 : 0;
}
