#pragma once

// Loading of the reference implementation's recorded inputs and outputs (tests/data/reference,
// see the README there) into Eigen types, and the comparison used by every differential test.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "gps/traj/linear_gaussian.h"

namespace gps::reference {

using Json = nlohmann::json;

/// The JSON file `name` of tests/data/reference.
inline Json LoadReference(const std::string& name) {
  const std::string path = std::string(GPS_REFERENCE_DATA_DIR) + "/" + name;
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path);
  return Json::parse(in);
}

inline Eigen::VectorXd Vec(const Json& j) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(j.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) v(i) = j[static_cast<std::size_t>(i)].get<double>();
  return v;
}

/// A JSON list of rows (row-major, as numpy writes it) as a matrix.
inline Eigen::MatrixXd Mat(const Json& j) {
  const auto rows = static_cast<Eigen::Index>(j.size());
  const auto cols = rows == 0 ? 0 : static_cast<Eigen::Index>(j[0].size());
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index r = 0; r < rows; ++r)
    m.row(r) = Vec(j[static_cast<std::size_t>(r)]).transpose();
  return m;
}

inline std::vector<Eigen::MatrixXd> Mats(const Json& j) {
  std::vector<Eigen::MatrixXd> out;
  for (const Json& e : j) out.push_back(Mat(e));
  return out;
}

inline std::vector<Eigen::VectorXd> Vecs(const Json& j) {
  std::vector<Eigen::VectorXd> out;
  for (const Json& e : j) out.push_back(Vec(e));
  return out;
}

/// Reference TVLG controller {K (T,dU,dX), k (T,dU), cov (T,dU,dU)}.
inline traj::LinearGaussianPolicy Policy(const Json& j) {
  traj::LinearGaussianPolicy p;
  p.K = Mats(j["K"]);
  p.k = Vecs(j["k"]);
  p.cov = Mats(j["cov"]);
  return p;
}

/// Reference dynamics {Fm, fv, dyn_covar, x0mu, x0sigma}.
inline traj::LinearGaussianDynamics Dynamics(const Json& j) {
  traj::LinearGaussianDynamics d;
  d.F = Mats(j["Fm"]);
  d.f = Vecs(j["fv"]);
  d.cov = Mats(j["dyn_covar"]);
  d.x0_mean = Vec(j["x0mu"]);
  d.x0_cov = Mat(j["x0sigma"]);
  return d;
}

/// Reference cost expansion {cc (T), cv (T, dX+dU), Cm (T, dX+dU, dX+dU)}.
inline traj::QuadraticCost Cost(const Json& j) {
  traj::QuadraticCost c;
  for (const Json& v : j["cc"]) c.cc.push_back(v.get<double>());
  c.cv = Vecs(j["cv"]);
  c.Cm = Mats(j["Cm"]);
  return c;
}

/// Relative difference max|a − b| / max(max|b|, floor): the error scaled by the size of the
/// expected quantity (entries of a matrix share one scale, so tiny entries do not dominate).
inline double RelativeDifference(const Eigen::Ref<const Eigen::MatrixXd>& actual,
                                 const Eigen::Ref<const Eigen::MatrixXd>& expected,
                                 double floor = 1e-300) {
  if (actual.size() == 0) return 0.0;
  const double scale = std::max(expected.cwiseAbs().maxCoeff(), floor);
  return (actual - expected).cwiseAbs().maxCoeff() / scale;
}

/// Prints "quantity: max abs, max rel" so that the test log shows the measured agreement.
inline void Report(const std::string& quantity, const Eigen::Ref<const Eigen::MatrixXd>& actual,
                   const Eigen::Ref<const Eigen::MatrixXd>& expected) {
  if (actual.rows() != expected.rows() || actual.cols() != expected.cols()) return;
  std::printf("[ measured ] %-40s max abs %.3e  max rel %.3e\n", quantity.c_str(),
              actual.size() ? (actual - expected).cwiseAbs().maxCoeff() : 0.0,
              RelativeDifference(actual, expected));
}

/// Max over a sequence of per-step matrices of Report's numbers, printed once.
inline void ReportSteps(const std::string& quantity, const std::vector<Eigen::MatrixXd>& actual,
                        const std::vector<Eigen::MatrixXd>& expected) {
  double abs_diff = 0.0, rel = 0.0;
  for (std::size_t t = 0; t < std::min(actual.size(), expected.size()); ++t) {
    abs_diff = std::max(abs_diff, (actual[t] - expected[t]).cwiseAbs().maxCoeff());
    rel = std::max(rel, RelativeDifference(actual[t], expected[t]));
  }
  std::printf("[ measured ] %-40s max abs %.3e  max rel %.3e\n", quantity.c_str(), abs_diff, rel);
}

/// gtest predicate: same shape and RelativeDifference ≤ tolerance; prints both numbers if not.
inline ::testing::AssertionResult MatricesNear(const Eigen::Ref<const Eigen::MatrixXd>& actual,
                                               const Eigen::Ref<const Eigen::MatrixXd>& expected,
                                               double tolerance) {
  if (actual.rows() != expected.rows() || actual.cols() != expected.cols()) {
    return ::testing::AssertionFailure() << "shape " << actual.rows() << "x" << actual.cols()
                                         << " vs " << expected.rows() << "x" << expected.cols();
  }
  const double rel = RelativeDifference(actual, expected);
  if (std::isfinite(rel) && rel <= tolerance) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << "relative difference " << rel << " > " << tolerance << " (max abs "
         << (actual - expected).cwiseAbs().maxCoeff() << ")";
}

}  // namespace gps::reference
