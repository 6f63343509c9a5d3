// AdvisorRegistry: a session's model type -> the Advisor (models/advisor.h) that serves it.
//
// Built once at startup from the ModelTypeRegistry: each type loads its advisor from
// <models_dir>/<type name> (ModelType::LoadAdvisor). A type without an advisor has sessions and
// observations as usual, and its suggestion, posterior and replay requests answer 503
// models_unavailable naming the type (Require). Immutable after construction; copies share the
// advisors, and it is safe to share between threads.
//
//   std::vector<ModelType::AdvisorLoad> notes;
//   AdvisorRegistry advisors = AdvisorRegistry::Load(types, "/opt/safetune/models", &notes);
//   Expected<const Advisor*> a = advisors.Require(session.model_type);
#pragma once

#include <filesystem>
#include <initializer_list>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "models/advisor.h"
#include "models/model_type.h"
#include "server/service/expected.h"

namespace safetune::service {

class AdvisorRegistry {
 public:
  // What Load logged about one model type.
  struct LoadNote {
    std::string model_type;
    bool loaded = false;
    bool warning = false;
    std::string message;
    nlohmann::json fields = nlohmann::json::object();
  };

  AdvisorRegistry() = default;
  // Every type's advisor, from <models_dir>/<name>; `notes` (may be null) receives one entry per
  // type, for the log.
  static AdvisorRegistry Load(const ModelTypeRegistry& types,
                              const std::filesystem::path& models_dir,
                              std::vector<LoadNote>* notes);

  // Takes ownership.
  void Add(std::unique_ptr<const Advisor> advisor);
  // Does NOT take ownership: `advisor` must outlive the registry and its copies.
  void AddUnowned(const Advisor& advisor);
  // A registry of `advisors`, not owned (tests and tools that hold their advisors themselves).
  static AdvisorRegistry Unowned(std::initializer_list<const Advisor*> advisors);

  const Advisor* Find(std::string_view model_type) const;  // nullptr: none loaded
  // The advisor, or 503 models_unavailable naming the type.
  Expected<const Advisor*> Require(std::string_view model_type) const;
  bool empty() const { return advisors_.empty(); }

 private:
  std::vector<std::shared_ptr<const Advisor>> advisors_;
};

}  // namespace safetune::service
