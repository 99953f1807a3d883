#pragma once

// Parameter subsets for finite-difference checks of the default-size network: checking all 23k
// parameters by central differences costs as much as two S-steps, so the default-size tests take
// every bias, every weight of the output layer and every `stride`-th weight of the other layers
// (stride 1 = all parameters, used for the small networks).

#include <vector>

#include <Eigen/Core>

#include "gps/policy/mlp.h"

namespace gps::policy {

inline std::vector<int> CheckedCoordinates(const Mlp& mlp, int stride) {
  std::vector<int> indices;
  const std::vector<int>& sizes = mlp.layer_sizes();
  for (int l = 0; l < mlp.num_layers(); ++l) {
    const int weights = sizes[l] * sizes[l + 1];
    const int step = (l + 1 == mlp.num_layers()) ? 1 : stride;
    for (int i = 0; i < weights; i += step) indices.push_back(mlp.weight_offset(l) + i);
    for (int i = 0; i < sizes[l + 1]; ++i) indices.push_back(mlp.bias_offset(l) + i);
  }
  return indices;
}

inline Eigen::VectorXd Gather(const Eigen::VectorXd& values, const std::vector<int>& indices) {
  Eigen::VectorXd out(static_cast<Eigen::Index>(indices.size()));
  for (std::size_t i = 0; i < indices.size(); ++i)
    out(static_cast<Eigen::Index>(i)) = values(indices[i]);
  return out;
}

inline void Scatter(const Eigen::VectorXd& values, const std::vector<int>& indices,
                    Eigen::VectorXd& out) {
  for (std::size_t i = 0; i < indices.size(); ++i)
    out(indices[i]) = values(static_cast<Eigen::Index>(i));
}

}  // namespace gps::policy
