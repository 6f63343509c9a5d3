// The request and response bodies of the v1 resources: each request DTO is decoded once, by its
// FromJson, into a typed value or the ApiError naming the field at fault (style.md anti-pattern
// 5: contains()/at() only, unknown members are errors). Decoding checks the body's shape; the
// rules that need the database or the model type (does the session exist, is the setting in the
// space) are the services' (server/service/).
//
// The response renderers (SessionJson, ...) are the one place a stored row becomes JSON.
//
//   service::Expected<CreateSessionDto, ApiError> dto = CreateSessionDto::FromJson(body);
//   if (!dto) throw dto.error();
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "models/advisor.h"
#include "server/api/api_types.h"
#include "server/api/router.h"
#include "server/service/expected.h"
#include "server/store/repository.h"

namespace safetune::api {

template <typename T>
using DtoResult = service::Expected<T, ApiError>;

// POST /v1/sessions.
struct CreateSessionDto {
  std::string model_type;
  std::string subject_id;
  std::optional<std::string> name;
  std::optional<long long> seed;
  std::optional<std::string> policy;
  // Validated by the model type (null when absent).
  nlohmann::json space;
  nlohmann::json safety;
  nlohmann::json lambda;
  std::vector<unsigned char> body_sha256;  // a named create is idempotent on the same body
  static DtoResult<CreateSessionDto> FromJson(const nlohmann::json& body);
};

// PATCH /v1/sessions/{id}: the limits to change.
struct PatchSessionDto {
  nlohmann::json safety;
  static DtoResult<PatchSessionDto> FromJson(const nlohmann::json& body);
};

// POST /v1/sessions/{id}/observations.
struct CreateObservationDto {
  std::string status;  // completed | failed | aborted | adverse
  std::optional<std::string> suggestion_id;
  nlohmann::json setting;
  nlohmann::json outcome;                  // null unless has_data
  bool has_data = false;                   // completed and adverse carry an outcome
  std::vector<unsigned char> body_sha256;  // an Idempotency-Key replay must repeat the body
  static DtoResult<CreateObservationDto> FromJson(const nlohmann::json& body);
};

// POST /v1/sessions/{id}/suggestions (the body is optional).
struct CreateSuggestionDto {
  std::optional<int> lease_seconds;
  // The system's current state, in the session's model type's schema (null when absent; the
  // service decides whether the type takes one: ModelType::TakesAskState).
  nlohmann::json state;
  static DtoResult<CreateSuggestionDto> FromJson(const nlohmann::json& body, int max_lease_seconds);
};

// POST /v1/replays: parameters from the query (CSV body) or the JSON members, and the dataset
// as the request carried it (the model type reads it: Advisor::ReadReplayDataset).
struct ReplayDto {
  std::string model_type;  // "model_type", or the server's default
  ReplayRequest request;
  struct Limits {
    int max_rows = 20000;
    int max_proposals = 1000;
  };
  // What the decoder needs to know about the model types: the one a request without
  // "model_type" means, and the dataset options (beside the generic parameters) a type accepts.
  struct Vocabulary {
    std::string default_model_type;
    std::function<std::vector<std::string>(const std::string& model_type)> dataset_options;
  };
  // `csv`: the body is text/csv (parameters in the query); otherwise a JSON object with the
  // parameters and 'rows' or 'csv'.
  static DtoResult<ReplayDto> FromRequest(const ApiRequest& request, const RouteParams& params,
                                          bool csv, const Limits& limits,
                                          const Vocabulary& vocabulary);
};

// Response bodies.
// The space and safety as the session's model type reads them (as stored for a type this
// server does not know).
nlohmann::json SessionJson(const store::SessionRow& row, const ModelTypeRegistry& types);
nlohmann::json ObservationJson(const store::ObservationRow& row);
// One row of a session's audit trail: who (principal id and name), what (action, resource,
// detail as stored), when, under which request id. Audit rows hold no token material.
nlohmann::json AuditJson(const store::AuditRow& row);
// `now`: a pending suggestion whose lease ran out before it is shown as expired.
nlohmann::json SuggestionJson(const store::SuggestionRow& row, const std::string& now);

}  // namespace safetune::api
