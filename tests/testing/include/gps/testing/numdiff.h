#pragma once

// One finite-difference helper for every derivative test (dynamics Jacobians, cost expansions,
// network layers): central differences with step cbrt(eps)·max(1, |x_i|), as Drake and Crocoddyl do.

#include <cmath>
#include <functional>
#include <limits>

#include <gtest/gtest.h>
#include <Eigen/Core>

namespace gps::testing {

/// Jacobian d f / d x by central differences. f maps R^n -> R^m.
inline Eigen::MatrixXd NumericalJacobian(
    const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& x) {
  const double base_step = std::cbrt(std::numeric_limits<double>::epsilon());
  const Eigen::VectorXd f0 = f(x);
  Eigen::MatrixXd J(f0.size(), x.size());
  Eigen::VectorXd xp = x, xm = x;
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const double h = base_step * std::max(1.0, std::abs(x(i)));
    xp(i) = x(i) + h;
    xm(i) = x(i) - h;
    J.col(i) = (f(xp) - f(xm)) / (2.0 * h);
    xp(i) = x(i);
    xm(i) = x(i);
  }
  return J;
}

/// Gradient of a scalar function by central differences.
inline Eigen::VectorXd NumericalGradient(const std::function<double(const Eigen::VectorXd&)>& f,
                                         const Eigen::VectorXd& x) {
  return NumericalJacobian(
             [&](const Eigen::VectorXd& y) { return Eigen::VectorXd::Constant(1, f(y)); }, x)
      .transpose();
}

/// Matrix comparison with an absolute tolerance that reports the worst entry (Drake CompareMatrices).
inline ::testing::AssertionResult MatricesNear(const Eigen::MatrixXd& actual,
                                               const Eigen::MatrixXd& expected, double tolerance) {
  if (actual.rows() != expected.rows() || actual.cols() != expected.cols()) {
    return ::testing::AssertionFailure() << "shape " << actual.rows() << "x" << actual.cols()
                                         << " != " << expected.rows() << "x" << expected.cols();
  }
  Eigen::Index r = 0, c = 0;
  const double worst = (actual - expected).cwiseAbs().maxCoeff(&r, &c);
  if (!(worst <= tolerance)) {
    return ::testing::AssertionFailure()
           << "max |difference| " << worst << " > " << tolerance << " at (" << r << "," << c
           << "): actual " << actual(r, c) << ", expected " << expected(r, c);
  }
  return ::testing::AssertionSuccess();
}

}  // namespace gps::testing
