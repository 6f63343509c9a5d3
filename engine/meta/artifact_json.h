// The versioned document every model type ships its trained acquisition network in
// (models/admets/acquisition.json, models/aircraft/acquisition.json):
//   {"format_version": V, "kind": K, "metadata": {...}, "network": <AcquisitionNetworkToJson>}
// The model checks the network's shape and owns the metadata's contents; this is the envelope.
//
//   nlohmann::json doc = meta::ArtifactToJson("admets_acquisition", 1, net, metadata);
//   std::optional<meta::ArtifactDocument> a = meta::ArtifactFromJson(doc, "admets_acquisition", 1,
//                                                                    &why);
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "engine/acquisition/acquisition_network.h"

namespace safetune::meta {

struct ArtifactDocument {
  acquisition::AcquisitionNetwork network;
  nlohmann::json metadata = nlohmann::json::object();
};

nlohmann::json ArtifactToJson(std::string_view kind, int version,
                              const acquisition::AcquisitionNetwork& network,
                              const nlohmann::json& metadata);
// nullopt (and *why naming the field) for another kind or version, a metadata member that is
// not an object, or a missing or malformed network.
std::optional<ArtifactDocument> ArtifactFromJson(const nlohmann::json& doc, std::string_view kind,
                                                 int version, std::string* why);

// The shipped Q is the trained one times λ1 (its last layer scaled), so that the product's
// default λ1 = 1 decides as training's λ1 did.
void ScaleQ(double lambda1, acquisition::AcquisitionNetwork* network);

}  // namespace safetune::meta
