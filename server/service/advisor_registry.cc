#include "server/service/advisor_registry.h"

namespace safetune::service {

AdvisorRegistry AdvisorRegistry::Load(const ModelTypeRegistry& types,
                                      const std::filesystem::path& models_dir,
                                      std::vector<LoadNote>* notes) {
  AdvisorRegistry r;
  for (const ModelType* t : types.All()) {
    ModelType::AdvisorLoad load = t->LoadAdvisor(models_dir / std::string(t->name()));
    if (notes != nullptr) {
      notes->push_back({std::string(t->name()), load.advisor != nullptr, load.warning,
                        load.log_message, load.log_fields});
    }
    if (load.advisor) r.Add(std::move(load.advisor));
  }
  return r;
}

void AdvisorRegistry::Add(std::unique_ptr<const Advisor> advisor) {
  if (advisor) advisors_.push_back(std::shared_ptr<const Advisor>(std::move(advisor)));
}

void AdvisorRegistry::AddUnowned(const Advisor& advisor) {
  advisors_.push_back(std::shared_ptr<const Advisor>(&advisor, [](const Advisor*) {}));
}

AdvisorRegistry AdvisorRegistry::Unowned(std::initializer_list<const Advisor*> advisors) {
  AdvisorRegistry r;
  for (const Advisor* a : advisors) r.AddUnowned(*a);
  return r;
}

const Advisor* AdvisorRegistry::Find(std::string_view model_type) const {
  for (const auto& a : advisors_) {
    if (a->model_type() == model_type) return a.get();
  }
  return nullptr;
}

Expected<const Advisor*> AdvisorRegistry::Require(std::string_view model_type) const {
  if (const Advisor* a = Find(model_type)) return a;
  return Unexpected(DomainError::Unavailable(
      "models_unavailable", "this server was started without the trained models of model type '" +
                                std::string(model_type) + "' (see safetune serve --models)"));
}

}  // namespace safetune::service
