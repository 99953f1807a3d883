#include "gps/policy/global_policy.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <utility>

#include "gps/base/check.h"

namespace gps::policy {
namespace {

std::vector<int> LayerSizes(int dX, int dU, const std::vector<int>& hidden) {
  std::vector<int> sizes{dX};
  sizes.insert(sizes.end(), hidden.begin(), hidden.end());
  sizes.push_back(dU);
  return sizes;
}

bool Fail(std::string* why, const std::string& reason) {
  if (why != nullptr) *why = reason;
  return false;
}

// Thesis eq. 5.25 without allocating when `mean_precision`, `llt` and `covariance` already have
// the right size: Σ_π = [(1/R) Σ_i P_i]⁻¹, or its diagonal-only variant (reference
// `PolicyOptTf.update`).
void ClosedFormCovarianceInto(const Eigen::Ref<const Eigen::MatrixXd>& precisions,
                              CovarianceMode mode, Eigen::MatrixXd& mean_precision,
                              Eigen::LLT<Eigen::MatrixXd>& llt, Eigen::MatrixXd& covariance) {
  const Eigen::Index dU = precisions.rows();
  GPS_DEMAND(dU >= 1 && precisions.cols() % dU == 0 && precisions.cols() >= dU);
  const Eigen::Index rows = precisions.cols() / dU;
  mean_precision.setZero(dU, dU);
  for (Eigen::Index i = 0; i < rows; ++i) mean_precision += precisions.middleCols(i * dU, dU);
  mean_precision /= static_cast<double>(rows);
  covariance.setZero(dU, dU);
  if (mode != CovarianceMode::kFull) {
    for (Eigen::Index j = 0; j < dU; ++j) {
      GPS_DEMAND(mean_precision(j, j) > 0.0);
      covariance(j, j) = 1.0 / mean_precision(j, j);
    }
    return;
  }
  // Symmetrise the mean first (through the identity-filled output as scratch), then invert by
  // two triangular solves on its Cholesky factor: the mean of SPD matrices is SPD.
  covariance = mean_precision.transpose();
  mean_precision += covariance;
  mean_precision *= 0.5;
  llt.compute(mean_precision);
  GPS_DEMAND(llt.info() == Eigen::Success);
  covariance.setIdentity();
  llt.solveInPlace(covariance);
  // Re-symmetrise through mean_precision as the temporary (the solve leaves ~1 ulp asymmetry).
  mean_precision = covariance.transpose();
  covariance += mean_precision;
  covariance *= 0.5;
}

void AppendDoubles(std::string& out, const char* name, const double* values, Eigen::Index n) {
  out += name;
  out += ' ';
  out += std::to_string(n);
  char buffer[40];
  for (Eigen::Index i = 0; i < n; ++i) {
    std::snprintf(buffer, sizeof(buffer), " %a", values[i]);
    out += buffer;
  }
  out += '\n';
}

// Whitespace-separated token reader over a string_view.
class TokenReader {
 public:
  explicit TokenReader(std::string_view text) : text_(text) {}

  bool Next(std::string& token) {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
    if (pos_ >= text_.size()) return false;
    const std::size_t start = pos_;
    while (pos_ < text_.size() && !std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
    token.assign(text_.substr(start, pos_ - start));
    return true;
  }
  bool Expect(const char* keyword) {
    std::string token;
    return Next(token) && token == keyword;
  }
  bool Integer(long long& value) {
    std::string token;
    if (!Next(token)) return false;
    char* end = nullptr;
    value = std::strtoll(token.c_str(), &end, 10);
    return end != token.c_str() && *end == '\0';
  }
  bool Double(double& value) {
    std::string token;
    if (!Next(token)) return false;
    char* end = nullptr;
    value = std::strtod(token.c_str(), &end);
    return end != token.c_str() && *end == '\0';
  }
  // "name n v_1 ... v_n" with n == expected.
  bool Doubles(const char* name, Eigen::Index expected, double* out) {
    long long n = 0;
    if (!Expect(name) || !Integer(n) || n != expected) return false;
    for (Eigen::Index i = 0; i < expected; ++i) {
      if (!Double(out[i])) return false;
    }
    return true;
  }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
};

constexpr const char* kSerializationHeader = "gps-global-policy";
constexpr int kSerializationVersion = 1;

}  // namespace

bool GlobalPolicyOptions::IsValid(std::string* why) const {
  for (int width : hidden_sizes) {
    if (width < 1) return Fail(why, "hidden_sizes entries must be >= 1");
  }
  if (!(learning_rate > 0.0)) return Fail(why, "learning_rate must be > 0");
  if (!(beta1 >= 0.0 && beta1 < 1.0)) return Fail(why, "beta1 must be in [0, 1)");
  if (!(beta2 >= 0.0 && beta2 < 1.0)) return Fail(why, "beta2 must be in [0, 1)");
  if (!(epsilon > 0.0)) return Fail(why, "epsilon must be > 0");
  if (!(weight_decay >= 0.0)) return Fail(why, "weight_decay must be >= 0");
  if (batch_size < 1) return Fail(why, "batch_size must be >= 1");
  if (iterations < 0) return Fail(why, "iterations must be >= 0");
  if (!(observation_std_floor > 0.0)) return Fail(why, "observation_std_floor must be > 0");
  if (!(initial_variance > 0.0)) return Fail(why, "initial_variance must be > 0");
  if (!(constant_variance > 0.0)) return Fail(why, "constant_variance must be > 0");
  if (freeze_covariance_at < 1) return Fail(why, "freeze_covariance_at must be >= 1");
  if (Status level = CheckComputeLevel(compute_level); !level.ok()) {
    return Fail(why, level.message());
  }
  return true;
}

LossWorkspace MakeLossWorkspace(const Mlp& mlp, int max_batch) {
  LossWorkspace ws;
  ws.mlp = mlp.MakeWorkspace(max_batch);
  ws.residual = Eigen::MatrixXd::Zero(mlp.output_size(), max_batch);
  ws.output_gradient = Eigen::MatrixXd::Zero(mlp.output_size(), max_batch);
  return ws;
}

double PrecisionWeightedLoss(const Mlp& mlp, const Eigen::Ref<const Eigen::MatrixXd>& inputs,
                             const Eigen::Ref<const Eigen::MatrixXd>& targets,
                             const Eigen::Ref<const Eigen::MatrixXd>& precisions, double normalizer,
                             double weight_decay, LossWorkspace& ws,
                             Eigen::Ref<Eigen::VectorXd> gradient) {
  const Eigen::Index batch = inputs.cols(), dU = mlp.output_size();
  GPS_DEMAND(targets.rows() == dU && targets.cols() == batch);
  GPS_DEMAND(precisions.rows() == dU && precisions.cols() == dU * batch);
  GPS_DEMAND(ws.residual.rows() == dU && ws.residual.cols() >= batch);
  GPS_DEMAND(normalizer > 0.0);
  mlp.Forward(inputs, ws.mlp);
  auto residual = ws.residual.leftCols(batch);
  auto output_gradient = ws.output_gradient.leftCols(batch);
  residual = targets - ws.mlp.output();
  // Thesis eq. 15 mean term (μ* − μ_θ)ᵀ C⁻¹ (μ* − μ_θ); P symmetric, so dL/dμ_θ = −P r / n.
  double weighted_sum = 0.0;
  for (Eigen::Index j = 0; j < batch; ++j) {
    output_gradient.col(j).noalias() = precisions.middleCols(j * dU, dU) * residual.col(j);
    weighted_sum += residual.col(j).dot(output_gradient.col(j));
  }
  output_gradient *= -1.0 / normalizer;
  mlp.Backward(output_gradient, ws.mlp, gradient);
  // Weight decay over all parameters, biases included (reference `TfSolver`).
  const Eigen::VectorXd& theta = mlp.parameters();
  gradient += weight_decay * theta;
  return weighted_sum / (2.0 * normalizer) + 0.5 * weight_decay * theta.squaredNorm();
}

Eigen::MatrixXd ClosedFormCovariance(const Eigen::Ref<const Eigen::MatrixXd>& precisions,
                                     CovarianceMode mode) {
  Eigen::MatrixXd mean_precision, covariance;
  Eigen::LLT<Eigen::MatrixXd> llt;
  ClosedFormCovarianceInto(precisions, mode, mean_precision, llt, covariance);
  return covariance;
}

GlobalPolicy::GlobalPolicy(int dX, int dU, const GlobalPolicyOptions& options,
                           RandomStream& init_stream)
    : dX_(dX), dU_(dU), options_(options), network_({1, 1}) {
  std::string why;
  if (dX < 1 || dU < 1) throw std::invalid_argument("GlobalPolicy: dX and dU must be >= 1");
  if (!options_.IsValid(&why)) throw std::invalid_argument("GlobalPolicyOptions: " + why);
  network_ = Mlp(LayerSizes(dX, dU, options_.hidden_sizes));
  network_.Initialize(options_.init, init_stream);
  if (Status level = network_.SetComputeLevel(options_.compute_level); !level.ok()) {
    throw std::invalid_argument("GlobalPolicyOptions: " + level.message());
  }
  scale_ = Eigen::VectorXd::Ones(dX);
  bias_ = Eigen::VectorXd::Zero(dX);
  covariance_ = Eigen::MatrixXd::Zero(dU, dU);
  covariance_cholesky_ = Eigen::MatrixXd::Zero(dU, dU);
  covariance_llt_ = Eigen::LLT<Eigen::MatrixXd>(dU);
  mean_precision_ = Eigen::MatrixXd::Zero(dU, dU);
  new_covariance_ = Eigen::MatrixXd::Zero(dU, dU);
  const double initial_variance = options_.covariance == CovarianceMode::kConstant
                                      ? options_.constant_variance
                                      : options_.initial_variance;
  SetCovariance(initial_variance * Eigen::MatrixXd::Identity(dU, dU));

  const int B = options_.batch_size, n = network_.num_parameters();
  adam_m_ = Eigen::VectorXd::Zero(n);
  adam_v_ = Eigen::VectorXd::Zero(n);
  gradient_ = Eigen::VectorXd::Zero(n);
  train_ws_ = MakeLossWorkspace(network_, B);
  eval_ws_ = MakeWorkspace(kEvaluationChunk);
  batch_inputs_ = Eigen::MatrixXd::Zero(dX, B);
  batch_targets_ = Eigen::MatrixXd::Zero(dU, B);
  batch_precisions_ = Eigen::MatrixXd::Zero(dU, dU * B);
}

PolicyWorkspace GlobalPolicy::MakeWorkspace(int max_batch) const {
  PolicyWorkspace ws;
  ws.mlp = network_.MakeWorkspace(max_batch);
  ws.normalized = Eigen::MatrixXd::Zero(dX_, max_batch);
  ws.means = Eigen::MatrixXd::Zero(dU_, max_batch);
  ws.weighted = Eigen::VectorXd::Zero(dU_);
  return ws;
}

void GlobalPolicy::Means(const Eigen::Ref<const Eigen::MatrixXd>& states,
                         Eigen::Ref<Eigen::MatrixXd> means, PolicyWorkspace& ws) const {
  GPS_DEMAND(states.rows() == dX_ && means.rows() == dU_ && means.cols() == states.cols());
  const Eigen::Index total = states.cols(), chunk = ws.mlp.max_batch();
  for (Eigen::Index start = 0; start < total; start += chunk) {
    const Eigen::Index n = std::min(chunk, total - start);
    auto normalized = ws.normalized.leftCols(n);
    normalized =
        (states.middleCols(start, n).array().colwise() * scale_.array()).colwise() + bias_.array();
    network_.Forward(normalized, ws.mlp);
    means.middleCols(start, n) = ws.mlp.output();
  }
}

void GlobalPolicy::Act(const Eigen::Ref<const Eigen::VectorXd>& x,
                       const Eigen::Ref<const Eigen::VectorXd>& noise,
                       Eigen::Ref<Eigen::VectorXd> u, PolicyWorkspace& ws) const {
  GPS_DEMAND(x.size() == dX_ && noise.size() == dU_ && u.size() == dU_);
  auto mean = ws.means.col(0);
  Means(x, mean, ws);
  u.noalias() = covariance_cholesky_ * noise;
  u += mean;
}

double GlobalPolicy::DataLoss(const PolicyTrainingSet& data, PolicyWorkspace& ws) const {
  GPS_DEMAND(data.dX() == dX_ && data.dU() == dU_ && data.rows() >= 1);
  const int rows = data.rows();
  const Eigen::Index chunk = ws.means.cols();
  double weighted_sum = 0.0;
  for (Eigen::Index start = 0; start < rows; start += chunk) {
    const Eigen::Index n = std::min<Eigen::Index>(chunk, rows - start);
    auto means = ws.means.leftCols(n);
    Means(data.states.middleCols(start, n), means, ws);
    means = data.target_means.middleCols(start, n) - means;  // residuals, in place
    for (Eigen::Index j = 0; j < n; ++j) {
      ws.weighted.noalias() = data.precision(static_cast<int>(start + j)) * means.col(j);
      weighted_sum += means.col(j).dot(ws.weighted);
    }
  }
  return weighted_sum / (2.0 * rows);
}

double GlobalPolicy::WeightDecayLoss() const {
  return 0.5 * options_.weight_decay * network_.parameters().squaredNorm();
}

void GlobalPolicy::ComputeNormalization(const Eigen::MatrixXd& states) {
  // Population statistics over all pooled rows (reference `PolicyOptTf.update`): scale = 1 /
  // max(std, floor), bias = −mean · scale, so x̃ = scale ⊙ x + bias has zero mean and (≤) unit
  // variance.
  const double rows = static_cast<double>(states.cols());
  const Eigen::VectorXd mean = states.rowwise().sum() / rows;
  const Eigen::VectorXd variance =
      (states.colwise() - mean).array().square().rowwise().sum() / rows;
  scale_ = variance.array().sqrt().max(options_.observation_std_floor).inverse();
  bias_ = -(mean.array() * scale_.array());
  normalization_frozen_ = true;
}

void GlobalPolicy::SetCovariance(const Eigen::MatrixXd& covariance) {
  covariance_ = covariance;
  covariance_llt_.compute(covariance_);
  GPS_DEMAND(covariance_llt_.info() == Eigen::Success);
  covariance_cholesky_ = covariance_llt_.matrixL();
}

void GlobalPolicy::Shuffle(RandomStream& shuffle_stream) {
  // Fisher–Yates on the current order with the seeded stream.
  for (int i = static_cast<int>(order_.size()) - 1; i > 0; --i) {
    const int j = static_cast<int>(shuffle_stream.UniformInt(static_cast<std::uint64_t>(i) + 1));
    std::swap(order_[i], order_[j]);
  }
}

void GlobalPolicy::GatherMinibatch(const PolicyTrainingSet& data, RandomStream& shuffle_stream) {
  for (int j = 0; j < options_.batch_size; ++j) {
    if (cursor_ == usable_rows_) {
      cursor_ = 0;
      if (options_.shuffle == ShuffleMode::kEveryEpoch) Shuffle(shuffle_stream);
    }
    const int row = order_[cursor_++];
    batch_inputs_.col(j) = normalized_states_.col(row);
    batch_targets_.col(j) = data.target_means.col(row);
    batch_precisions_.middleCols(j * dU_, dU_) = data.precision(row);
  }
}

void GlobalPolicy::AdamStep() {
  // Adam (Kingma & Ba 2015) in TF's form: α_t = α √(1 − β₂ᵗ) / (1 − β₁ᵗ),
  // θ ← θ − α_t m / (√v + ε).
  ++adam_steps_;
  const double b1 = options_.beta1, b2 = options_.beta2;
  const double t = static_cast<double>(adam_steps_);
  const double step =
      options_.learning_rate * std::sqrt(1.0 - std::pow(b2, t)) / (1.0 - std::pow(b1, t));
  network_.AdamUpdate(gradient_, b1, b2, step, options_.epsilon, adam_m_, adam_v_);
}

SStepSummary GlobalPolicy::Fit(const PolicyTrainingSet& data, RandomStream& shuffle_stream,
                               bool refit_covariance) {
  GPS_DEMAND(data.dX() == dX_ && data.dU() == dU_ && data.rows() >= 1);
  GPS_DEMAND(data.precisions.cols() == static_cast<Eigen::Index>(dU_) * data.rows());
  SStepSummary summary;
  summary.rows = data.rows();
  summary.iterations = options_.iterations;
  if (!normalization_frozen_) {
    ComputeNormalization(data.states);
    summary.normalization_computed = true;
  }
  summary.data_loss_before = DataLoss(data, eval_ws_);
  summary.loss_before = summary.data_loss_before + WeightDecayLoss();

  const int rows = data.rows(), B = options_.batch_size;
  normalized_states_.resize(dX_, rows);  // no-op when the row count is unchanged
  normalized_states_ = (data.states.array().colwise() * scale_.array()).colwise() + bias_.array();
  order_.resize(rows);
  for (int i = 0; i < rows; ++i) order_[i] = i;
  Shuffle(shuffle_stream);
  // kOncePerFit follows the reference: cycle over the first ⌊R/B⌋·B permuted rows (all if R < B).
  // kEveryEpoch uses all rows and reshuffles when they are used up (GatherMinibatch).
  usable_rows_ = (options_.shuffle == ShuffleMode::kOncePerFit && rows >= B) ? rows / B * B : rows;
  cursor_ = 0;

  for (int iteration = 0; iteration < options_.iterations; ++iteration) {
    GatherMinibatch(data, shuffle_stream);
    PrecisionWeightedLoss(network_, batch_inputs_, batch_targets_, batch_precisions_,
                          static_cast<double>(B), options_.weight_decay, train_ws_, gradient_);
    AdamStep();
  }

  // Thesis eq. 5.25 from the sub-policies' precisions at the training rows.
  if (refit_covariance && options_.covariance != CovarianceMode::kConstant) {
    ClosedFormCovarianceInto(data.precisions, options_.covariance, mean_precision_, covariance_llt_,
                             new_covariance_);
    SetCovariance(new_covariance_);
  }

  summary.data_loss_after = DataLoss(data, eval_ws_);
  summary.loss_after = summary.data_loss_after + WeightDecayLoss();
  return summary;
}

std::string GlobalPolicy::Serialize() const {
  // Built with += only: GCC 12 gives a spurious -Wrestrict on chained std::string operator+.
  std::string out;
  out += kSerializationHeader;
  out += ' ';
  out += std::to_string(kSerializationVersion);
  out += "\nlayers ";
  out += std::to_string(network_.layer_sizes().size());
  for (int size : network_.layer_sizes()) {
    out += ' ';
    out += std::to_string(size);
  }
  out += "\nnormalization_frozen ";
  out += normalization_frozen_ ? '1' : '0';
  out += '\n';
  AppendDoubles(out, "scale", scale_.data(), scale_.size());
  AppendDoubles(out, "bias", bias_.data(), bias_.size());
  AppendDoubles(out, "covariance", covariance_.data(), covariance_.size());
  AppendDoubles(out, "parameters", network_.parameters().data(), network_.num_parameters());
  out += "adam_steps ";
  out += std::to_string(adam_steps_);
  out += '\n';
  AppendDoubles(out, "adam_m", adam_m_.data(), adam_m_.size());
  AppendDoubles(out, "adam_v", adam_v_.data(), adam_v_.size());
  out += "end\n";
  return out;
}

bool GlobalPolicy::Restore(std::string_view text, std::string* why) {
  TokenReader reader(text);
  long long value = 0;
  if (!reader.Expect(kSerializationHeader) || !reader.Integer(value) ||
      value != kSerializationVersion) {
    return Fail(why, "not a gps-global-policy version 1 text");
  }
  const std::vector<int>& sizes = network_.layer_sizes();
  if (!reader.Expect("layers") || !reader.Integer(value) ||
      value != static_cast<long long>(sizes.size())) {
    return Fail(why, "layer count differs from this network");
  }
  for (int size : sizes) {
    if (!reader.Integer(value) || value != size) {
      return Fail(why, "layer sizes differ from this network");
    }
  }
  long long frozen = 0;
  if (!reader.Expect("normalization_frozen") || !reader.Integer(frozen) ||
      (frozen != 0 && frozen != 1)) {
    return Fail(why, "bad normalization_frozen");
  }
  Eigen::VectorXd scale(dX_), bias(dX_), parameters(network_.num_parameters());
  Eigen::VectorXd adam_m(parameters.size()), adam_v(parameters.size());
  Eigen::MatrixXd covariance(dU_, dU_);
  long long adam_steps = 0;
  if (!reader.Doubles("scale", dX_, scale.data()) || !reader.Doubles("bias", dX_, bias.data()) ||
      !reader.Doubles("covariance", covariance.size(), covariance.data()) ||
      !reader.Doubles("parameters", parameters.size(), parameters.data()) ||
      !reader.Expect("adam_steps") || !reader.Integer(adam_steps) || adam_steps < 0 ||
      !reader.Doubles("adam_m", adam_m.size(), adam_m.data()) ||
      !reader.Doubles("adam_v", adam_v.size(), adam_v.data()) || !reader.Expect("end")) {
    return Fail(why, "malformed or truncated field");
  }
  Eigen::LLT<Eigen::MatrixXd> check(covariance);
  if (check.info() != Eigen::Success || !covariance.isApprox(covariance.transpose(), 0.0)) {
    return Fail(why, "covariance is not symmetric positive definite");
  }
  scale_ = scale;
  bias_ = bias;
  normalization_frozen_ = frozen == 1;
  SetCovariance(covariance);
  network_.mutable_parameters() = parameters;
  adam_m_ = adam_m;
  adam_v_ = adam_v;
  adam_steps_ = adam_steps;
  return true;
}

}  // namespace gps::policy
