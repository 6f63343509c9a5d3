#include "engine/acquisition/history_encoder.h"

#include <cassert>
#include <cmath>

namespace safetune::acquisition {

bool HistoryEncoder::Architecture::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (action_size < 1) return fail("action_size must be >= 1");
  if (outcome_size < 1) return fail("outcome_size must be >= 1");
  if (hidden_size < 1) return fail("hidden_size must be >= 1");
  if (embedding_size < 1) return fail("embedding_size must be >= 1");
  return true;
}

HistoryEncoder::HistoryEncoder(const Architecture& architecture)
    : architecture_(architecture),
      lstm_({.input_size = architecture.step_size(), .hidden_size = architecture.hidden_size}),
      projection_(architecture.feature_size(), architecture.embedding_size) {
  assert(architecture.IsValid(nullptr));
  normalization_.shift.setZero(architecture.step_size());
  normalization_.scale.setOnes(architecture.step_size());
}

Eigen::VectorXd HistoryEncoder::MakeStep(const Eigen::VectorXd& action,
                                         const Eigen::VectorXd& outcome,
                                         const Eigen::VectorXd& model_mean,
                                         const Eigen::VectorXd& model_std) {
  Eigen::VectorXd s(action.size() + outcome.size() + model_mean.size() + model_std.size());
  s << action, outcome, model_mean, model_std;
  return s;
}

void HistoryEncoder::Initialize(std::mt19937_64* rng) {
  lstm_.Initialize(rng);
  projection_.Initialize(nn::InitScheme::kGlorot, rng);
}

bool HistoryEncoder::CheckNormalization(const Normalization& n, std::string* why) const {
  auto fail = [&](std::string msg) {
    if (why) *why = std::move(msg);
    return false;
  };
  const Eigen::Index s = architecture_.step_size();
  if (n.shift.size() != s || n.scale.size() != s)
    return fail("normalization: shift and scale must have step_size = " + std::to_string(s) +
                " entries");
  if (!n.shift.allFinite()) return fail("normalization: shift must be finite");
  if (!n.scale.allFinite() || (n.scale.array() <= 0.0).any())
    return fail("normalization: scale must be finite and > 0");
  return true;
}

void HistoryEncoder::set_normalization(const Normalization& normalization) {
  assert(CheckNormalization(normalization, nullptr));
  normalization_ = normalization;
}

bool HistoryEncoder::CheckSteps(const Eigen::Ref<const Eigen::MatrixXd>& steps,
                                std::string* why) const {
  if (steps.rows() != architecture_.step_size()) {
    if (why)
      *why = "history: each step must have " + std::to_string(architecture_.step_size()) +
             " entries (action, outcome, model mean, model std), got " +
             std::to_string(steps.rows());
    return false;
  }
  if (!steps.allFinite()) {
    if (why) *why = "history: entries must be finite";
    return false;
  }
  return true;
}

const Eigen::VectorXd& HistoryEncoder::Encode(const Eigen::Ref<const Eigen::MatrixXd>& steps,
                                              Workspace* ws) const {
  assert(steps.rows() == architecture_.step_size());
  const int h = architecture_.hidden_size;
  const int k = architecture_.action_size + architecture_.outcome_size;
  const Eigen::Index t = steps.cols();
  ws->normalized.resize(steps.rows(), t);
  ws->normalized.array() =
      (steps.colwise() - normalization_.shift).array().colwise() / normalization_.scale.array();
  lstm_.Forward(ws->normalized, &ws->lstm);
  ws->feature.resize(architecture_.feature_size());
  ws->feature.head(h) = ws->lstm.hidden.col(t);
  if (t == 0) {
    ws->feature.tail(2 * k).setZero();
  } else {
    const double inv_t = 1.0 / static_cast<double>(t);
    Eigen::Ref<Eigen::VectorXd> mean = ws->feature.segment(h, k);
    Eigen::Ref<Eigen::VectorXd> sd = ws->feature.segment(h + k, k);
    mean = ws->normalized.topRows(k).rowwise().sum() * inv_t;
    sd = ((ws->normalized.topRows(k).colwise() - mean).array().square().rowwise().sum() * inv_t)
             .sqrt()
             .matrix();
  }
  projection_.Forward(ws->feature, &ws->embedding);
  return ws->embedding;
}

void HistoryEncoder::EncodeEveryPrefix(const Eigen::Ref<const Eigen::MatrixXd>& steps,
                                       Workspace* ws, Eigen::MatrixXd* embeddings) const {
  assert(steps.rows() == architecture_.step_size());
  const int h = architecture_.hidden_size;
  const int k = architecture_.action_size + architecture_.outcome_size;
  const Eigen::Index t_max = steps.cols();
  ws->normalized.resize(steps.rows(), t_max);
  ws->normalized.array() =
      (steps.colwise() - normalization_.shift).array().colwise() / normalization_.scale.array();
  lstm_.Forward(ws->normalized, &ws->lstm);
  embeddings->resize(architecture_.embedding_size, t_max + 1);
  ws->feature.resize(architecture_.feature_size());
  // Running mean and (population) variance by Welford's update, prefix by prefix.
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(k);
  Eigen::VectorXd m2 = Eigen::VectorXd::Zero(k);
  for (Eigen::Index t = 0; t <= t_max; ++t) {
    if (t > 0) {
      const Eigen::VectorXd x = ws->normalized.col(t - 1).head(k);
      const Eigen::VectorXd d = x - mean;
      mean += d / static_cast<double>(t);
      m2.array() += d.array() * (x - mean).array();
    }
    ws->feature.head(h) = ws->lstm.hidden.col(t);
    ws->feature.segment(h, k) = mean;
    if (t == 0) {
      ws->feature.tail(k).setZero();
    } else {
      ws->feature.tail(k) = (m2.array().max(0.0) / static_cast<double>(t)).sqrt().matrix();
    }
    embeddings->col(t).noalias() = projection_.weight * ws->feature;
    embeddings->col(t) += projection_.bias;
  }
}

void HistoryEncoder::Backward(const Workspace& ws, const Eigen::Ref<const Eigen::VectorXd>& dz,
                              Eigen::Ref<Eigen::VectorXd> grad) const {
  assert(grad.size() == num_parameters() && dz.size() == architecture_.embedding_size);
  const int n_lstm = lstm_.num_parameters();
  // Z = W_z feature + b_z; only h_T (the head of feature) depends on trainable weights.
  Eigen::MatrixXd dfeature;
  projection_.BackwardFlat(ws.feature, dz, grad.segment(n_lstm, projection_.num_parameters()),
                           &dfeature);
  lstm_.BackwardFinal(ws.normalized, ws.lstm, dfeature.col(0).head(architecture_.hidden_size),
                      grad.head(n_lstm), nullptr);
}

int HistoryEncoder::num_parameters() const {
  return lstm_.num_parameters() + projection_.num_parameters();
}

Eigen::VectorXd HistoryEncoder::GetParameters() const {
  Eigen::VectorXd out(num_parameters());
  GetParameters(out);
  return out;
}

void HistoryEncoder::GetParameters(Eigen::Ref<Eigen::VectorXd> out) const {
  assert(out.size() == num_parameters());
  lstm_.GetParameters(out.head(lstm_.num_parameters()));
  projection_.GetParameters(out.tail(projection_.num_parameters()));
}

void HistoryEncoder::SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params) {
  assert(params.size() == num_parameters());
  lstm_.SetParameters(params.head(lstm_.num_parameters()));
  projection_.SetParameters(params.tail(projection_.num_parameters()));
}

}  // namespace safetune::acquisition
