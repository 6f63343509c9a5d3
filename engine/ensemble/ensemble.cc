#include "engine/ensemble/ensemble.h"

#include <algorithm>
#include <cassert>
#include <chrono>
#include <cmath>
#include <optional>
#include <random>
#include <sstream>
#include <utility>

#include "engine/common/fail.h"
#include "engine/common/json_double.h"
#include "engine/common/mean_and_std.h"

namespace safetune::ensemble {

namespace {

constexpr const char* kFormat = "safetune.ensemble";
constexpr int kVersion = 1;

// SplitMix64 finalizer: decorrelates the per-member streams of nearby seeds.
std::uint64_t MixSeed(std::uint64_t seed, std::uint64_t member) {
  std::uint64_t x = seed + 0x9E3779B97F4A7C15ULL * (member + 1);
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// Per-column mean and scale (population std; 1 where the column is constant).
void ColumnScaling(const Eigen::MatrixXd& data, Eigen::VectorXd* mean, Eigen::VectorXd* scale,
                   std::vector<int>* constant) {
  *mean = data.colwise().mean().transpose();
  *scale = Eigen::VectorXd::Ones(data.cols());
  for (Eigen::Index c = 0; c < data.cols(); ++c) {
    const double m = (*mean)(c);
    const double sd = std::sqrt((data.col(c).array() - m).square().mean());
    if (sd > 1e-12 * std::max(1.0, std::abs(m))) {
      (*scale)(c) = sd;
    } else if (constant != nullptr) {
      constant->push_back(static_cast<int>(c));
    }
  }
}

}  // namespace

const char* ToString(MemberKind kind) {
  switch (kind) {
    case MemberKind::kLinear: return "linear";
    case MemberKind::kMlp: return "mlp";
  }
  return "unknown";
}

bool FromString(const std::string& text, MemberKind* kind) {
  if (text == "linear") {
    *kind = MemberKind::kLinear;
    return true;
  }
  if (text == "mlp") {
    *kind = MemberKind::kMlp;
    return true;
  }
  return false;
}

const char* ToString(MlpTrainer trainer) {
  switch (trainer) {
    case MlpTrainer::kLevenbergMarquardt: return "levenberg_marquardt";
    case MlpTrainer::kAdam: return "adam";
  }
  return "unknown";
}

bool FromString(const std::string& text, MlpTrainer* trainer) {
  if (text == "levenberg_marquardt") {
    *trainer = MlpTrainer::kLevenbergMarquardt;
    return true;
  }
  if (text == "adam") {
    *trainer = MlpTrainer::kAdam;
    return true;
  }
  return false;
}

const char* ToString(FitStatus status) {
  switch (status) {
    case FitStatus::kConverged: return "CONVERGED";
    case FitStatus::kIterationLimit: return "ITERATION_LIMIT";
    case FitStatus::kInvalidOptions: return "INVALID_OPTIONS";
    case FitStatus::kInvalidData: return "INVALID_DATA";
    case FitStatus::kTooFewSamples: return "TOO_FEW_SAMPLES";
    case FitStatus::kMemberFailed: return "MEMBER_FAILED";
  }
  return "UNKNOWN";
}

bool FromString(const std::string& text, FitStatus* status) {
  for (FitStatus s :
       {FitStatus::kConverged, FitStatus::kIterationLimit, FitStatus::kInvalidOptions,
        FitStatus::kInvalidData, FitStatus::kTooFewSamples, FitStatus::kMemberFailed}) {
    if (text == ToString(s)) {
      *status = s;
      return true;
    }
  }
  return false;
}

std::string FitSummary::BriefReport() const {
  std::ostringstream out;
  out << "Ensemble fit: " << ToString(status) << ", " << members.size()
      << " members, n=" << num_samples << ", " << input_size << "->" << output_size;
  if (!members.empty()) {
    double worst = 0.0;
    for (const MemberTrainingReport& m : members) worst = std::max(worst, m.final_loss);
    out << ", worst member loss " << worst;
  }
  if (underdetermined) out << ", underdetermined";
  if (!constant_inputs.empty()) out << ", " << constant_inputs.size() << " constant inputs";
  out << ", " << fit_seconds << " s";
  if (!message.empty()) out << " (" << message << ")";
  return out.str();
}

JacobianBlocks SplitJacobian(const Eigen::MatrixXd& jacobian, int state_size) {
  assert(state_size >= 0 && state_size <= jacobian.cols());
  JacobianBlocks blocks;
  blocks.state = jacobian.leftCols(state_size);
  blocks.action = jacobian.rightCols(jacobian.cols() - state_size);
  return blocks;
}

bool Ensemble::Options::IsValid(std::string* why) const {
  if (num_members < 2 || num_members > 256) return Fail(why, "num_members must be in [2, 256]");
  if (member_kind != MemberKind::kLinear && member_kind != MemberKind::kMlp) {
    return Fail(why, "member_kind is not a known MemberKind");
  }
  if (member_kind == MemberKind::kMlp) {
    if (hidden_sizes.empty() || hidden_sizes.size() > 4) {
      return Fail(why, "hidden_sizes must have 1 to 4 layers for MLP members");
    }
    for (int h : hidden_sizes) {
      if (h < 1 || h > 1024) return Fail(why, "hidden_sizes entries must be in [1, 1024]");
    }
    if (trainer != MlpTrainer::kLevenbergMarquardt && trainer != MlpTrainer::kAdam) {
      return Fail(why, "trainer is not a known MlpTrainer");
    }
  }
  if (!(weight_decay >= 0.0) || !std::isfinite(weight_decay)) {
    return Fail(why, "weight_decay must be finite and >= 0");
  }
  if (min_samples < 1) return Fail(why, "min_samples must be >= 1");
  std::string inner;
  if (!levenberg_marquardt.IsValid(&inner)) return Fail(why, "levenberg_marquardt." + inner);
  if (!adam.IsValid(&inner)) return Fail(why, "adam." + inner);
  return true;
}

FitSummary Ensemble::Fit(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& outputs,
                         const Options& options, Ensemble* ensemble) {
  const auto start = std::chrono::steady_clock::now();
  FitSummary summary;
  summary.num_samples = static_cast<int>(inputs.rows());
  summary.input_size = static_cast<int>(inputs.cols());
  summary.output_size = static_cast<int>(outputs.cols());
  std::string why;
  if (!options.IsValid(&why)) {
    summary.status = FitStatus::kInvalidOptions;
    summary.message = why;
    return summary;
  }
  summary.status = FitStatus::kInvalidData;
  if (inputs.cols() < 1 || outputs.cols() < 1) {
    summary.message = "inputs and outputs need at least one column";
    return summary;
  }
  if (inputs.rows() != outputs.rows()) {
    summary.message = "inputs have " + std::to_string(inputs.rows()) + " rows but outputs have " +
                      std::to_string(outputs.rows());
    return summary;
  }
  if (inputs.rows() < 1) {
    summary.message = "no samples";
    return summary;
  }
  if (!inputs.allFinite() || !outputs.allFinite()) {
    summary.message = "inputs or outputs contain a non-finite value";
    return summary;
  }
  const int n = summary.num_samples;
  if (n < options.min_samples) {
    summary.status = FitStatus::kTooFewSamples;
    summary.message = std::to_string(n) +
                      " samples, fewer than min_samples = " + std::to_string(options.min_samples);
    return summary;
  }
  summary.underdetermined = n < summary.input_size + 1;

  Ensemble fitted;
  fitted.member_kind_ = options.member_kind;
  ColumnScaling(inputs, &fitted.input_mean_, &fitted.input_scale_, &summary.constant_inputs);
  ColumnScaling(outputs, &fitted.output_mean_, &fitted.output_scale_, nullptr);
  // Standardized, one sample per column.
  const Eigen::MatrixXd z_all =
      ((inputs.rowwise() - fitted.input_mean_.transpose()).array().rowwise() /
       fitted.input_scale_.transpose().array())
          .matrix()
          .transpose();
  const Eigen::MatrixXd y_all =
      ((outputs.rowwise() - fitted.output_mean_.transpose()).array().rowwise() /
       fitted.output_scale_.transpose().array())
          .matrix()
          .transpose();

  bool all_converged = true;
  for (int k = 0; k < options.num_members; ++k) {
    std::mt19937_64 rng(MixSeed(options.seed, static_cast<std::uint64_t>(k)));
    Eigen::MatrixXd z(z_all.rows(), n);
    Eigen::MatrixXd y(y_all.rows(), n);
    if (options.bootstrap) {
      std::uniform_int_distribution<int> pick(0, n - 1);
      for (int i = 0; i < n; ++i) {
        const int row = pick(rng);
        z.col(i) = z_all.col(row);
        y.col(i) = y_all.col(row);
      }
    } else {
      z = z_all;
      y = y_all;
    }
    MemberTrainingReport report;
    if (options.member_kind == MemberKind::kLinear) {
      MemberNetwork net(summary.input_size, {}, summary.output_size);
      report = FitRidge(z, y, options.weight_decay, &net);
      fitted.members_.push_back(std::move(net));
    } else {
      MemberNetwork net(summary.input_size, options.hidden_sizes, summary.output_size,
                        options.linear_skip);
      net.InitializeGlorot(&rng);
      if (options.linear_skip) {
        // Warm start: the member's own ridge fit as S and b_L; the tanh part starts as a small
        // random correction on top of it.
        MemberNetwork affine(summary.input_size, {}, summary.output_size);
        const MemberTrainingReport ridge = FitRidge(z, y, options.weight_decay, &affine);
        if (ridge.usable) {
          const std::vector<DenseLayerWeights> layers = affine.ToLayers();
          net.SetSkipWeight(layers[0].weight);
          net.SetOutputBias(layers[0].bias);
        }
      }
      if (options.trainer == MlpTrainer::kLevenbergMarquardt) {
        report =
            TrainLevenbergMarquardt(z, y, options.weight_decay, options.levenberg_marquardt, &net);
      } else {
        report = TrainAdam(z, y, options.weight_decay, options.adam, &rng, &net);
      }
      fitted.members_.push_back(std::move(net));
    }
    summary.members.push_back(report);
    if (!report.usable) {
      summary.status = FitStatus::kMemberFailed;
      summary.message = "member " + std::to_string(k) + ": " + report.message;
      summary.fit_seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      return summary;
    }
    all_converged = all_converged && report.converged;
  }
  summary.status = all_converged ? FitStatus::kConverged : FitStatus::kIterationLimit;
  summary.message = all_converged ? "" : "some member stopped on its iteration/epoch/time limit";
  *ensemble = std::move(fitted);
  summary.fit_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

Eigen::VectorXd Ensemble::Standardize(const Eigen::VectorXd& z) const {
  assert(z.size() == input_size());
  return ((z - input_mean_).array() / input_scale_.array()).matrix();
}

Eigen::VectorXd Ensemble::MemberPredict(int k, const Eigen::VectorXd& z) const {
  assert(k >= 0 && k < num_members());
  const Eigen::MatrixXd y = members_[k].Forward(Standardize(z));
  return output_mean_ + (output_scale_.array() * y.col(0).array()).matrix();
}

Ensemble::Prediction Ensemble::Predict(const Eigen::VectorXd& z) const {
  assert(num_members() > 0);
  std::vector<Eigen::MatrixXd> outputs;
  for (int k = 0; k < num_members(); ++k) outputs.push_back(MemberPredict(k, z));
  Eigen::MatrixXd mean;
  Eigen::MatrixXd std_dev;
  MeanAndStd(outputs, &mean, &std_dev);
  Prediction p;
  p.mean = mean.col(0);
  p.std = std_dev.col(0);
  return p;
}

Ensemble::BatchPrediction Ensemble::PredictBatch(const Eigen::MatrixXd& inputs) const {
  assert(num_members() > 0 && inputs.cols() == input_size());
  const Eigen::MatrixXd z = ((inputs.rowwise() - input_mean_.transpose()).array().rowwise() /
                             input_scale_.transpose().array())
                                .matrix()
                                .transpose();
  std::vector<Eigen::MatrixXd> outputs;
  for (int k = 0; k < num_members(); ++k) {
    const Eigen::MatrixXd y = members_[k].Forward(z);  // output x n
    Eigen::MatrixXd raw = (y.array().colwise() * output_scale_.array()).matrix();
    raw.colwise() += output_mean_;
    outputs.push_back(raw.transpose());
  }
  BatchPrediction p;
  MeanAndStd(outputs, &p.mean, &p.std);
  return p;
}

Eigen::MatrixXd Ensemble::MemberJacobian(int k, const Eigen::VectorXd& z) const {
  assert(k >= 0 && k < num_members());
  const Eigen::MatrixXd jac = members_[k].InputJacobian(Standardize(z));
  return output_scale_.asDiagonal() * jac * input_scale_.cwiseInverse().asDiagonal();
}

JacobianStatistics Ensemble::Jacobian(const Eigen::VectorXd& z) const {
  assert(num_members() > 0);
  JacobianStatistics stats;
  for (int k = 0; k < num_members(); ++k) stats.members.push_back(MemberJacobian(k, z));
  MeanAndStd(stats.members, &stats.mean, &stats.std);
  return stats;
}

nlohmann::json Ensemble::ToJson() const {
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["member_kind"] = ToString(member_kind_);
  j["hidden_activation"] = "tanh";
  j["input_size"] = input_size();
  j["output_size"] = output_size();
  j["input_mean"] = VectorToJson(input_mean_);
  j["input_scale"] = VectorToJson(input_scale_);
  j["output_mean"] = VectorToJson(output_mean_);
  j["output_scale"] = VectorToJson(output_scale_);
  nlohmann::json members = nlohmann::json::array();
  for (const MemberNetwork& net : members_) {
    nlohmann::json layers = nlohmann::json::array();
    for (const DenseLayerWeights& layer : net.ToLayers()) {
      layers.push_back(
          {{"weight", MatrixToJson(layer.weight)}, {"bias", VectorToJson(layer.bias)}});
    }
    nlohmann::json member = {{"layers", std::move(layers)}};
    if (net.has_skip()) member["skip"] = MatrixToJson(net.SkipWeight());
    members.push_back(std::move(member));
  }
  j["members"] = std::move(members);
  return j;
}

bool Ensemble::FromJson(const nlohmann::json& j, Ensemble* out, std::string* why) {
  if (!j.is_object()) return Fail(why, "ensemble JSON must be an object");
  for (const char* key :
       {"format", "version", "member_kind", "hidden_activation", "input_size", "output_size",
        "input_mean", "input_scale", "output_mean", "output_scale", "members"}) {
    if (!j.contains(key)) return Fail(why, std::string("missing field '") + key + "'");
  }
  if (!j.at("format").is_string() || j.at("format").get<std::string>() != kFormat) {
    return Fail(why, std::string("format must be '") + kFormat + "'");
  }
  if (!j.at("version").is_number_integer() || j.at("version").get<int>() != kVersion) {
    return Fail(why, "unsupported version (this build reads version 1)");
  }
  Ensemble result;
  if (!j.at("member_kind").is_string() ||
      !FromString(j.at("member_kind").get<std::string>(), &result.member_kind_)) {
    return Fail(why, "member_kind must be 'linear' or 'mlp'");
  }
  if (!j.at("hidden_activation").is_string() ||
      j.at("hidden_activation").get<std::string>() != "tanh") {
    return Fail(why, "hidden_activation must be 'tanh'");
  }
  if (!j.at("input_size").is_number_integer() || !j.at("output_size").is_number_integer()) {
    return Fail(why, "input_size and output_size must be integers");
  }
  const long long input_size = j.at("input_size").get<long long>();
  const long long output_size = j.at("output_size").get<long long>();
  if (input_size < 1 || output_size < 1)
    return Fail(why, "input_size and output_size must be >= 1");

  std::string inner;
  struct Field {
    const char* name;
    Eigen::VectorXd* target;
    long long size;
    bool positive;
  };
  for (const Field& f : {Field{"input_mean", &result.input_mean_, input_size, false},
                         Field{"input_scale", &result.input_scale_, input_size, true},
                         Field{"output_mean", &result.output_mean_, output_size, false},
                         Field{"output_scale", &result.output_scale_, output_size, true}}) {
    std::optional<Eigen::VectorXd> v = VectorFromJson(j.at(f.name), &inner);
    if (!v) return Fail(why, std::string(f.name) + ": " + inner);
    if (v->size() != f.size) return Fail(why, std::string(f.name) + ": wrong size");
    if (f.positive && !(v->array() > 0.0).all()) {
      return Fail(why, std::string(f.name) + ": entries must be > 0");
    }
    *f.target = std::move(*v);
  }
  const nlohmann::json& members = j.at("members");
  if (!members.is_array() || members.size() < 2) {
    return Fail(why, "members must be an array of at least 2 members");
  }
  for (size_t k = 0; k < members.size(); ++k) {
    const std::string name = "members[" + std::to_string(k) + "]";
    const nlohmann::json& m = members[k];
    if (!m.is_object() || !m.contains("layers") || !m.at("layers").is_array()) {
      return Fail(why, name + ": needs a 'layers' array");
    }
    std::vector<DenseLayerWeights> layers;
    for (const nlohmann::json& layer_json : m.at("layers")) {
      if (!layer_json.is_object() || !layer_json.contains("weight") ||
          !layer_json.contains("bias")) {
        return Fail(why, name + ": each layer needs 'weight' and 'bias'");
      }
      DenseLayerWeights layer;
      std::optional<Eigen::MatrixXd> w = MatrixFromJson(layer_json.at("weight"), &inner);
      if (!w) return Fail(why, name + ".weight: " + inner);
      std::optional<Eigen::VectorXd> b = VectorFromJson(layer_json.at("bias"), &inner);
      if (!b) return Fail(why, name + ".bias: " + inner);
      layer.weight = std::move(*w);
      layer.bias = std::move(*b);
      layers.push_back(std::move(layer));
    }
    std::optional<Eigen::MatrixXd> skip;
    if (m.contains("skip")) {
      skip = MatrixFromJson(m.at("skip"), &inner);
      if (!skip) return Fail(why, name + ".skip: " + inner);
    }
    MemberNetwork net;
    if (!MemberNetwork::FromLayers(layers, skip ? &*skip : nullptr, &net, &inner)) {
      return Fail(why, name + ": " + inner);
    }
    if (net.input_size() != input_size || net.output_size() != output_size) {
      return Fail(why, name + ": layer sizes do not match input_size/output_size");
    }
    if ((result.member_kind_ == MemberKind::kLinear) != (net.num_layers() == 1)) {
      return Fail(why, name + ": layer count does not match member_kind");
    }
    result.members_.push_back(std::move(net));
  }
  *out = std::move(result);
  return true;
}

}  // namespace safetune::ensemble
