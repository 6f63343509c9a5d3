// Every ADMETS policy by name, built from the trained artifacts shipped with the model type.
//
// The replay command, `safetune bench admets`, `POST /v1/replays` and the suggestion route all
// obtain their policy here, so a name means the same rule with the same artifact everywhere.
// Artifacts live in one directory (the repository's models/admets/, or the image's copy):
//   acquisition.json   the meta-learned acquisition network and its training metadata (meta):
//                      {"format_version": 1, "kind": "admets_acquisition", "metadata": {...},
//                       "network": <AcquisitionNetworkToJson>} (models/admets/admets_training.h)
//   lal_forest.dat     the LAL baseline's random forest (`safetune train lal`, engine/policy/lal.h)
// The Meta BO prior is not a file: LoadAdmetsArtifacts estimates it from synthetic rats
// (models/admets/metabo_prior.h), deterministically, in a few milliseconds.
// A policy whose artifact is absent is refused with a reason, never replaced by another rule.
//
//   std::string why;
//   std::optional<AdmetsArtifacts> art = LoadAdmetsArtifacts("models/admets", &why);
//   std::unique_ptr<policy::Policy> p = MakeAdmetsPolicy("bao", *art, AdmetsPolicyOptions{}, &why);
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/acquisition/acquisition_network.h"
#include "engine/policy/lal.h"
#include "engine/policy/metabo.h"
#include "engine/policy/policy.h"

namespace safetune::admets {

// The trained artifacts, shared read-only by every policy built from them (thread-safe).
struct AdmetsArtifacts {
  std::filesystem::path directory;  // where they were read from (empty: none loaded)
  // acquisition.json (meta): the network, the SHA-256 (lower-case hex) of the file's bytes, and
  // the document's "metadata" object (seed, episodes, training time, validation scores, ...).
  // Null / empty when the file is absent.
  std::shared_ptr<const acquisition::AcquisitionNetwork> acquisition;
  std::string acquisition_sha256;
  nlohmann::json acquisition_metadata;
  // metabo: the prior estimated at load from synthetic rats (always present after a load).
  std::shared_ptr<const policy::MetaBoPrior> metabo_prior;
  // lal_forest.dat (lal): the forest (its metadata() has the training record); null when absent.
  std::shared_ptr<const policy::LalRegressor> lal;
};

// Reads every artifact present in `directory`. Returns nullopt (and *why) when a present artifact
// is malformed; an absent one leaves its field empty.
std::optional<AdmetsArtifacts> LoadAdmetsArtifacts(const std::filesystem::path& directory,
                                                   std::string* why);

// Per-policy knobs that a caller (bench sweep, session) may set.
struct AdmetsPolicyOptions {
  double lambda1 = 1.0;        // meta: weight of the information term against the probability term
  bool unconstrained = false;  // meta: drop the chance constraint (hard limits and max step only)
  bool IsValid(std::string* why) const;
};

// nullptr (and *why) for an unknown name, invalid options, or a policy whose artifact is absent.
std::unique_ptr<policy::Policy> MakeAdmetsPolicy(std::string_view name,
                                                 const AdmetsArtifacts& artifacts,
                                                 const AdmetsPolicyOptions& options,
                                                 std::string* why);

// Every name MakeAdmetsPolicy knows, in a fixed order (meta first, random last).
const std::vector<std::string_view>& AdmetsPolicyNames();
// The policy of a session that names none.
inline constexpr std::string_view kDefaultAdmetsPolicy = "meta";

}  // namespace safetune::admets
