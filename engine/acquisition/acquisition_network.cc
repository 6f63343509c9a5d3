#include "engine/acquisition/acquisition_network.h"

#include <cassert>
#include <utility>

#include "engine/common/json_double.h"
#include "engine/nn/serialization.h"

namespace safetune::acquisition {

bool AcquisitionNetwork::Architecture::IsValid(std::string* why) const {
  std::string inner;
  if (!encoder.IsValid(&inner)) {
    if (why) *why = "encoder: " + inner;
    return false;
  }
  if (!q().IsValid(&inner)) {
    if (why) *why = "q: " + inner;
    return false;
  }
  return true;
}

AcquisitionNetwork::AcquisitionNetwork(const Architecture& architecture)
    : architecture_(architecture), encoder_(architecture.encoder), q_(architecture.q()) {
  assert(architecture.IsValid(nullptr));
}

AcquisitionNetwork::AcquisitionNetwork(const Architecture& architecture, HistoryEncoder encoder,
                                       QFunction q)
    : architecture_(architecture), encoder_(std::move(encoder)), q_(std::move(q)) {
  assert(architecture.IsValid(nullptr));
  assert(encoder_.architecture() == architecture.encoder);
  assert(q_.architecture() == architecture.q());
}

void AcquisitionNetwork::Initialize(std::mt19937_64* rng) {
  encoder_.Initialize(rng);
  q_.Initialize(rng);
}

double AcquisitionNetwork::Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& steps,
                                    const Eigen::Ref<const Eigen::VectorXd>& u,
                                    Workspace* ws) const {
  const Eigen::VectorXd& z = encoder_.Encode(steps, &ws->encoder);
  return q_.Evaluate(u, z, &ws->q);
}

void AcquisitionNetwork::Backward(const Workspace& ws, double dq,
                                  Eigen::Ref<Eigen::VectorXd> grad) const {
  assert(grad.size() == num_parameters());
  const int n_enc = encoder_.num_parameters();
  Eigen::VectorXd dz;
  q_.Backward(ws.q, dq, grad.tail(q_.num_parameters()), &dz, nullptr);
  encoder_.Backward(ws.encoder, dz, grad.head(n_enc));
}

Eigen::VectorXd AcquisitionNetwork::GetParameters() const {
  Eigen::VectorXd out(num_parameters());
  GetParameters(out);
  return out;
}

void AcquisitionNetwork::GetParameters(Eigen::Ref<Eigen::VectorXd> out) const {
  assert(out.size() == num_parameters());
  encoder_.GetParameters(out.head(encoder_.num_parameters()));
  q_.GetParameters(out.tail(q_.num_parameters()));
}

void AcquisitionNetwork::SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params) {
  assert(params.size() == num_parameters());
  encoder_.SetParameters(params.head(encoder_.num_parameters()));
  q_.SetParameters(params.tail(q_.num_parameters()));
}

void AcquisitionNetwork::SoftUpdateFrom(const AcquisitionNetwork& online, double tau) {
  assert(online.architecture() == architecture_);
  assert(tau >= 0.0 && tau <= 1.0);
  const Eigen::VectorXd mixed = tau * online.GetParameters() + (1.0 - tau) * GetParameters();
  SetParameters(mixed);
  encoder_.set_normalization(online.encoder().normalization());
}

// ---------------------------------------------------------------------------------------------
namespace {

constexpr const char* kKind = "acquisition_network";

nlohmann::json ArchitectureJson(const AcquisitionNetwork::Architecture& a) {
  return nlohmann::json{
      {"action_size", a.encoder.action_size}, {"outcome_size", a.encoder.outcome_size},
      {"hidden_size", a.encoder.hidden_size}, {"embedding_size", a.encoder.embedding_size},
      {"query_size", a.query_size},           {"q_hidden_sizes", a.q_hidden_sizes}};
}

std::optional<AcquisitionNetwork::Architecture> ArchitectureFromJson(const nlohmann::json& j,
                                                                     std::string* why) {
  AcquisitionNetwork::Architecture a;
  std::string inner;
  if (!nn::ReadInt(j, "action_size", &a.encoder.action_size, &inner) ||
      !nn::ReadInt(j, "outcome_size", &a.encoder.outcome_size, &inner) ||
      !nn::ReadInt(j, "hidden_size", &a.encoder.hidden_size, &inner) ||
      !nn::ReadInt(j, "embedding_size", &a.encoder.embedding_size, &inner) ||
      !nn::ReadInt(j, "query_size", &a.query_size, &inner)) {
    if (why) *why = "architecture: " + inner;
    return std::nullopt;
  }
  if (!j.contains("q_hidden_sizes") || !j.at("q_hidden_sizes").is_array()) {
    if (why) *why = "architecture: q_hidden_sizes: missing or not an array";
    return std::nullopt;
  }
  a.q_hidden_sizes.clear();
  for (const nlohmann::json& w : j.at("q_hidden_sizes")) {
    if (!w.is_number_integer() || w.get<long long>() < 1 || w.get<long long>() > 1000000) {
      if (why) *why = "architecture: q_hidden_sizes: entries must be positive integers";
      return std::nullopt;
    }
    a.q_hidden_sizes.push_back(w.get<int>());
  }
  if (!a.IsValid(&inner)) {
    if (why) *why = "architecture: " + inner;
    return std::nullopt;
  }
  return a;
}

}  // namespace

std::string Describe(const AcquisitionNetwork::Architecture& a) {
  std::string s = "encoder(action " + std::to_string(a.encoder.action_size) + ", outcome " +
                  std::to_string(a.encoder.outcome_size) + ", lstm " +
                  std::to_string(a.encoder.hidden_size) + ", z " +
                  std::to_string(a.encoder.embedding_size) + ") q(u " +
                  std::to_string(a.query_size) + ", hidden [";
  for (std::size_t k = 0; k < a.q_hidden_sizes.size(); ++k) {
    if (k > 0) s += ",";
    s += std::to_string(a.q_hidden_sizes[k]);
  }
  return s + "])";
}

nlohmann::json AcquisitionNetworkToJson(const AcquisitionNetwork& net) {
  const HistoryEncoder& enc = net.encoder();
  return nlohmann::json{{"format_version", nn::kFormatVersion},
                        {"kind", kKind},
                        {"architecture", ArchitectureJson(net.architecture())},
                        {"normalization",
                         {{"shift", VectorToJson(enc.normalization().shift)},
                          {"scale", VectorToJson(enc.normalization().scale)}}},
                        {"lstm", nn::LstmToJson(enc.lstm())},
                        {"projection", nn::DenseToJson(enc.projection())},
                        {"q", nn::MlpToJson(net.q_function().mlp())}};
}

std::optional<AcquisitionNetwork> AcquisitionNetworkFromJson(
    const nlohmann::json& j, const AcquisitionNetwork::Architecture* expected, std::string* why) {
  auto fail = [&](std::string msg) -> std::optional<AcquisitionNetwork> {
    if (why) *why = std::string(kKind) + ": " + msg;
    return std::nullopt;
  };
  if (!nn::CheckHeader(j, kKind, why)) return std::nullopt;
  std::string inner;
  if (!j.contains("architecture")) return fail("architecture: missing");
  std::optional<AcquisitionNetwork::Architecture> arch =
      ArchitectureFromJson(j.at("architecture"), &inner);
  if (!arch) return fail(inner);
  if (expected != nullptr && !(*arch == *expected))
    return fail("architecture mismatch: stored " + Describe(*arch) + ", expected " +
                Describe(*expected));

  HistoryEncoder encoder(arch->encoder);
  // Normalization.
  if (!j.contains("normalization") || !j.at("normalization").is_object())
    return fail("normalization: missing or not an object");
  const nlohmann::json& nj = j.at("normalization");
  HistoryEncoder::Normalization norm;
  for (const char* key : {"shift", "scale"}) {
    if (!nj.contains(key)) return fail(std::string("normalization.") + key + ": missing");
    std::optional<Eigen::VectorXd> v = VectorFromJson(nj.at(key), &inner);
    if (!v) return fail(std::string("normalization.") + key + ": " + inner);
    (std::string(key) == "shift" ? norm.shift : norm.scale) = std::move(*v);
  }
  if (!encoder.CheckNormalization(norm, &inner)) return fail(inner);
  encoder.set_normalization(norm);
  // LSTM.
  if (!j.contains("lstm")) return fail("lstm: missing");
  const nn::Lstm::Architecture lstm_arch = encoder.lstm().architecture();
  std::optional<nn::Lstm> lstm = nn::LstmFromJson(j.at("lstm"), &lstm_arch, &inner);
  if (!lstm) return fail(inner);
  encoder.mutable_lstm() = std::move(*lstm);
  // Projection.
  if (!j.contains("projection")) return fail("projection: missing");
  std::optional<nn::Dense> projection = nn::DenseFromJson(
      j.at("projection"), arch->encoder.feature_size(), arch->encoder.embedding_size, &inner);
  if (!projection) return fail("projection." + inner);
  encoder.mutable_projection() = std::move(*projection);
  // Q.
  if (!j.contains("q")) return fail("q: missing");
  const nn::Mlp::Architecture q_arch = arch->q().mlp();
  std::optional<nn::Mlp> mlp = nn::MlpFromJson(j.at("q"), &q_arch, &inner);
  if (!mlp) return fail(inner);
  return AcquisitionNetwork(*arch, std::move(encoder), QFunction(arch->q(), std::move(*mlp)));
}

}  // namespace safetune::acquisition
