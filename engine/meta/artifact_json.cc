#include "engine/meta/artifact_json.h"

#include <utility>

#include "engine/common/fail.h"

namespace safetune::meta {

nlohmann::json ArtifactToJson(std::string_view kind, int version,
                              const acquisition::AcquisitionNetwork& network,
                              const nlohmann::json& metadata) {
  return nlohmann::json{{"format_version", version},
                        {"kind", std::string(kind)},
                        {"metadata", metadata},
                        {"network", acquisition::AcquisitionNetworkToJson(network)}};
}

std::optional<ArtifactDocument> ArtifactFromJson(const nlohmann::json& doc, std::string_view kind,
                                                 int version, std::string* why) {
  auto fail = [&](std::string msg) -> std::optional<ArtifactDocument> {
    Fail(why, std::move(msg));
    return std::nullopt;
  };
  if (!doc.is_object()) return fail("not a JSON object");
  if (!doc.contains("kind") || !doc.at("kind").is_string() ||
      doc.at("kind").get<std::string>() != kind)
    return fail("kind must be \"" + std::string(kind) + "\"");
  if (!doc.contains("format_version") || !doc.at("format_version").is_number_integer() ||
      doc.at("format_version").get<long long>() != version)
    return fail("format_version must be " + std::to_string(version));
  nlohmann::json metadata = nlohmann::json::object();
  if (doc.contains("metadata")) {
    if (!doc.at("metadata").is_object()) return fail("metadata must be an object");
    metadata = doc.at("metadata");
  }
  if (!doc.contains("network")) return fail("network: missing");
  std::string inner;
  std::optional<acquisition::AcquisitionNetwork> net =
      acquisition::AcquisitionNetworkFromJson(doc.at("network"), nullptr, &inner);
  if (!net) return fail("network: " + inner);
  return ArtifactDocument{std::move(*net), std::move(metadata)};
}

void ScaleQ(double lambda1, acquisition::AcquisitionNetwork* network) {
  if (lambda1 == 1.0) return;
  nn::Dense& last = network->mutable_q_function().mutable_mlp().mutable_layers().back();
  last.weight *= lambda1;
  last.bias *= lambda1;
}

}  // namespace safetune::meta
