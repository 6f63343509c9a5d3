#include "models/admets/admets_policies.h"

#include <cmath>
#include <fstream>
#include <iterator>

#include "engine/policy/meta_policy.h"
#include "models/admets/admets_training.h"
#include "models/admets/metabo_prior.h"
#include "models/sha256.h"

namespace safetune::admets {

namespace {

// Reads acquisition.json when present into *artifacts; false (and *why) when malformed.
bool LoadAcquisition(const std::filesystem::path& directory, AdmetsArtifacts* artifacts,
                     std::string* why) {
  const std::filesystem::path file = directory / "acquisition.json";
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) return true;
  std::ifstream in(file, std::ios::binary);
  if (!in) {
    if (why) *why = file.string() + ": cannot be read";
    return false;
  }
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const nlohmann::json doc = nlohmann::json::parse(bytes, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) {
    if (why) *why = file.string() + ": not valid JSON";
    return false;
  }
  std::string inner;
  std::optional<AcquisitionArtifact> artifact = AcquisitionArtifactFromJson(doc, &inner);
  if (!artifact) {
    if (why) *why = file.string() + ": " + inner;
    return false;
  }
  artifacts->acquisition =
      std::make_shared<const acquisition::AcquisitionNetwork>(std::move(artifact->network));
  artifacts->acquisition_metadata = std::move(artifact->metadata);
  artifacts->acquisition_sha256 = Sha256Hex(bytes);
  if (artifacts->acquisition_sha256.empty()) {
    if (why) *why = file.string() + ": SHA-256 failed";
    return false;
  }
  return true;
}

}  // namespace

std::optional<AdmetsArtifacts> LoadAdmetsArtifacts(const std::filesystem::path& directory,
                                                   std::string* why) {
  std::error_code ec;
  if (!std::filesystem::is_directory(directory, ec)) {
    if (why) *why = "artifact directory '" + directory.string() + "' does not exist";
    return std::nullopt;
  }
  AdmetsArtifacts artifacts;
  artifacts.directory = directory;
  if (!LoadAcquisition(directory, &artifacts, why)) return std::nullopt;
  artifacts.metabo_prior = std::make_shared<const policy::MetaBoPrior>(
      EstimateAdmetsMetaBoPrior(AdmetsMetaBoPriorOptions{}));
  if (const std::filesystem::path lal = directory / "lal_forest.dat";
      std::filesystem::exists(lal, ec)) {
    std::ifstream in(lal, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::string inner;
    std::optional<policy::LalRegressor> forest = policy::LalRegressor::Deserialize(bytes, &inner);
    if (!in.good() && !in.eof()) inner = "cannot be read";
    if (!forest) {
      if (why) *why = lal.string() + ": " + inner;
      return std::nullopt;
    }
    artifacts.lal = std::make_shared<const policy::LalRegressor>(std::move(*forest));
  }
  return artifacts;
}

bool AdmetsPolicyOptions::IsValid(std::string* why) const {
  if (!std::isfinite(lambda1) || lambda1 < 0.0) {
    if (why) *why = "lambda1 must be finite and >= 0";
    return false;
  }
  return true;
}

const std::vector<std::string_view>& AdmetsPolicyNames() {
  static const std::vector<std::string_view> kNames = {
      "meta", "bao", "safeopt", "metabo", "lal", "uncertainty", "diversity", "random"};
  return kNames;
}

std::unique_ptr<policy::Policy> MakeAdmetsPolicy(std::string_view name,
                                                 const AdmetsArtifacts& artifacts,
                                                 const AdmetsPolicyOptions& options,
                                                 std::string* why) {
  if (!options.IsValid(why)) return nullptr;
  if (name == "meta") {
    if (artifacts.acquisition == nullptr) {
      if (why) {
        *why = "policy 'meta' needs the trained acquisition network (acquisition.json) in '" +
               artifacts.directory.string() +
               "'; train it with `safetune train --model-type admets`";
      }
      return nullptr;
    }
    policy::MetaPolicy::Options meta;
    meta.lambda1 = options.lambda1;
    meta.unconstrained = options.unconstrained;
    std::string inner;
    if (!meta.IsValid(&inner)) {
      if (why) *why = "meta: " + inner;
      return nullptr;
    }
    return std::make_unique<policy::MetaPolicy>(artifacts.acquisition, meta);
  }
  if (name == "metabo") {
    if (artifacts.metabo_prior == nullptr) {
      if (why) *why = "policy 'metabo' needs the Meta BO prior (made by LoadAdmetsArtifacts)";
      return nullptr;
    }
    return std::make_unique<policy::MetaBoPolicy>(artifacts.metabo_prior,
                                                  policy::MetaBoPolicy::Options{});
  }
  if (name == "lal") {
    if (artifacts.lal == nullptr) {
      if (why) {
        *why = "policy 'lal' needs the trained forest (lal_forest.dat) in '" +
               artifacts.directory.string() + "'; train it with `safetune train lal`";
      }
      return nullptr;
    }
    return std::make_unique<policy::LalPolicy>(artifacts.lal);
  }
  if (std::unique_ptr<policy::Policy> p = policy::MakeBaselinePolicy(name)) return p;
  if (why) {
    *why = "unknown policy '" + std::string(name) + "' (one of:";
    for (std::string_view n : AdmetsPolicyNames()) *why += " " + std::string(n);
    *why += ")";
  }
  return nullptr;
}

}  // namespace safetune::admets
