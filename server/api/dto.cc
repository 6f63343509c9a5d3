#include "server/api/dto.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iterator>

#include "server/api/json_input.h"
#include "server/api/request_params.h"
#include "server/api/text.h"
#include "server/service/crypto.h"

namespace safetune::api {

namespace {

using nlohmann::json;
using service::Unexpected;

constexpr std::size_t kMaxIdLength = 64;
constexpr std::size_t kMaxSubjectLength = 128;
constexpr std::size_t kMaxNameLength = 128;
constexpr const char* kObservationStatuses[] = {"completed", "failed", "aborted", "adverse"};

// A non-negative integer parameter given as a query string value or a JSON member.
std::optional<ApiError> IntegerParam(const json& value, const std::string& name, long long lo,
                                     long long hi, long long* out) {
  long long v = 0;
  bool ok = false;
  if (value.is_number_integer()) {
    v = value.get<long long>();
    ok = true;
  } else if (value.is_string()) {
    const std::string s = value.get<std::string>();
    ok = !s.empty() && s.size() <= 16;
    for (char c : s) ok = ok && c >= '0' && c <= '9';
    if (ok) v = std::stoll(s);
  }
  if (!ok) return ApiError::BadRequest("invalid_argument", name + " must be an integer", name);
  if (v < lo || v > hi) {
    return ApiError::Unprocessable(
        name + " must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", name);
  }
  *out = v;
  return std::nullopt;
}

std::optional<ApiError> NumberParam(const json& value, const std::string& name, double* out) {
  double v = 0.0;
  bool ok = false;
  if (value.is_number()) {
    v = value.get<double>();
    ok = true;
  } else if (value.is_string()) {
    const std::string s = value.get<std::string>();
    char* end = nullptr;
    v = std::strtod(s.c_str(), &end);
    ok = !s.empty() && end != nullptr && *end == '\0';
  }
  if (!ok || !std::isfinite(v)) {
    return ApiError::BadRequest("invalid_argument", name + " must be a finite number", name);
  }
  *out = v;
  return std::nullopt;
}

// A replay parameter that names something: a string of 1 to 128 characters.
std::optional<ApiError> StringParam(const json& params, const std::string& k,
                                    const std::string& fallback, std::string* out) {
  if (!params.contains(k)) {
    *out = fallback;
    return std::nullopt;
  }
  const json& v = params.at(k);
  if (!v.is_string()) {
    return ApiError::BadRequest("invalid_argument", k + " must be a string of 1 to 128 characters",
                                k);
  }
  if (std::optional<std::string> why = CheckIdentifierText(v.get_ref<const std::string&>(), 128)) {
    return ApiError::BadRequest("invalid_argument", k + " " + *why, k);
  }
  *out = v.get<std::string>();
  return std::nullopt;
}

ApiError TooManyRows(long long n, int max_rows) {
  return ApiError{413,
                  "too_many_rows",
                  "the dataset has " + std::to_string(n) + " rows; at most " +
                      std::to_string(max_rows) + " are accepted",
                  "rows",
                  {}};
}

// The generic shape of JSON dataset rows: an array of at most max_rows objects, each naming its
// subject; the rest of each row is the model type's (Advisor::ReadReplayDataset).
std::optional<ApiError> CheckRows(const json& rows, int max_rows) {
  if (!rows.is_array()) {
    return ApiError::BadRequest("invalid_type", "rows must be an array of {subject, amplitude, ds}",
                                "rows");
  }
  if (static_cast<long long>(rows.size()) > max_rows) {
    return TooManyRows(static_cast<long long>(rows.size()), max_rows);
  }
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const std::string path = "rows[" + std::to_string(i) + "]";
    const json& r = rows[i];
    if (!r.is_object()) {
      return ApiError::BadRequest("invalid_type", path + " must be an object", path);
    }
    if (!r.contains("subject") || !r.at("subject").is_string() ||
        CheckIdentifierText(r.at("subject").get_ref<const std::string&>(), 128)) {
      return ApiError::BadRequest("invalid_argument",
                                  path + ".subject must be a string of 1 to 128 characters",
                                  path + ".subject");
    }
  }
  return std::nullopt;
}

}  // namespace

DtoResult<CreateSessionDto> CreateSessionDto::FromJson(const json& body) {
  if (auto e = RejectUnknown(body, {"model_type", "subject_id", "name", "space", "safety", "lambda",
                                    "seed", "policy"})) {
    return Unexpected(*e);
  }
  CreateSessionDto d;
  if (auto e = OptionalString(body, "policy", kMaxIdLength, &d.policy)) return Unexpected(*e);
  if (auto e = RequireString(body, "model_type", kMaxIdLength, &d.model_type)) {
    return Unexpected(*e);
  }
  if (auto e = RequireString(body, "subject_id", kMaxSubjectLength, &d.subject_id)) {
    return Unexpected(*e);
  }
  if (auto e = OptionalString(body, "name", kMaxNameLength, &d.name)) return Unexpected(*e);
  if (auto e = OptionalInteger(body, "seed", 0, (1LL << 53), &d.seed)) return Unexpected(*e);
  d.space = MemberOrNull(body, "space");
  d.safety = MemberOrNull(body, "safety");
  d.lambda = MemberOrNull(body, "lambda");
  d.body_sha256 = service::Sha256(body.dump());
  return d;
}

DtoResult<PatchSessionDto> PatchSessionDto::FromJson(const json& body) {
  if (auto e = RejectUnknown(body, {"safety"})) return Unexpected(*e);
  if (!body.contains("safety")) {
    return Unexpected(ApiError::BadRequest(
        "missing_field", "'safety' is required (the limits to change)", "safety"));
  }
  return PatchSessionDto{body.at("safety")};
}

DtoResult<CreateObservationDto> CreateObservationDto::FromJson(const json& body) {
  if (auto e = RejectUnknown(body, {"setting", "outcome", "status", "suggestion_id"})) {
    return Unexpected(*e);
  }
  CreateObservationDto d;
  if (auto e = RequireString(body, "status", 16, &d.status)) return Unexpected(*e);
  if (auto e = OptionalString(body, "suggestion_id", kMaxIdLength, &d.suggestion_id)) {
    return Unexpected(*e);
  }
  if (std::find(std::begin(kObservationStatuses), std::end(kObservationStatuses), d.status) ==
      std::end(kObservationStatuses)) {
    return Unexpected(ApiError::Unprocessable(
        "status must be one of completed, failed, aborted, adverse", "status"));
  }
  if (!body.contains("setting") || body.at("setting").is_null()) {
    return Unexpected(ApiError::BadRequest(
        "missing_field", "'setting' is required (the setting applied)", "setting"));
  }
  d.setting = body.at("setting");
  d.has_data = d.status == "completed" || d.status == "adverse";
  d.outcome = MemberOrNull(body, "outcome");
  if (d.has_data && d.outcome.is_null()) {
    return Unexpected(ApiError::BadRequest(
        "missing_field", "'outcome' is required when status is " + d.status, "outcome"));
  }
  if (!d.has_data && !d.outcome.is_null()) {
    return Unexpected(ApiError::Unprocessable(
        "'outcome' must be null when status is " + d.status + " (no data was collected)",
        "outcome"));
  }
  d.body_sha256 = service::Sha256(body.dump());
  return d;
}

DtoResult<CreateSuggestionDto> CreateSuggestionDto::FromJson(const json& body,
                                                             int max_lease_seconds) {
  if (auto e = RejectUnknown(body, {"lease_seconds", "state"})) return Unexpected(*e);
  std::optional<long long> lease;
  if (auto e = OptionalInteger(body, "lease_seconds", 1, max_lease_seconds, &lease)) {
    return Unexpected(*e);
  }
  CreateSuggestionDto d;
  if (lease) d.lease_seconds = static_cast<int>(*lease);
  d.state = MemberOrNull(body, "state");
  return d;
}

DtoResult<ReplayDto> ReplayDto::FromRequest(const ApiRequest& req, const RouteParams& query,
                                            bool csv, const Limits& limits,
                                            const Vocabulary& vocabulary) {
  if (req.body.empty()) {
    return Unexpected(ApiError::BadRequest(
        "missing_field", "the body is the dataset: text/csv, or JSON with 'rows' or 'csv'",
        "rows"));
  }
  // Parameters: the query string for a CSV body, the JSON members otherwise.
  json params = json::object();
  json body;
  if (csv) {
    for (const auto& [k, v] : query.query) params[k] = v;
  } else {
    if (!query.query.empty()) {
      const std::string& k = query.query.begin()->first;
      return Unexpected(
          ApiError::BadRequest("unknown_parameter", "unknown query parameter '" + k + "'", k));
    }
    Decoded<json> decoded = ParseBody(req.body);
    if (!decoded.ok()) return Unexpected(decoded.error);
    body = *std::move(decoded.value);
    params = body;
    params.erase("rows");
    params.erase("csv");
  }
  ReplayDto d;
  d.model_type = vocabulary.default_model_type;
  if (params.contains("model_type")) {
    if (auto e = StringParam(params, "model_type", "", &d.model_type)) return Unexpected(*e);
  }
  // The generic parameters and the model type's dataset options; nothing else.
  std::vector<std::string> known = {"model_type", "subject", "policy", "steps",
                                    "trials",     "seed",    "lambda1"};
  const std::vector<std::string> options = vocabulary.dataset_options
                                               ? vocabulary.dataset_options(d.model_type)
                                               : std::vector<std::string>{};
  known.insert(known.end(), options.begin(), options.end());
  if (csv) {
    for (const auto& [k, v] : query.query) {
      if (std::find(known.begin(), known.end(), k) == known.end()) {
        return Unexpected(
            ApiError::BadRequest("unknown_parameter", "unknown query parameter '" + k + "'", k));
      }
    }
  } else {
    std::vector<std::string> allowed = known;
    allowed.push_back("rows");
    allowed.push_back("csv");
    if (auto e = RejectUnknown(body, allowed)) return Unexpected(*e);
  }
  ReplayRequest& r = d.request;
  if (auto e = StringParam(params, "subject", "", &r.subject)) return Unexpected(*e);
  if (auto e = StringParam(params, "policy", "", &r.policy)) return Unexpected(*e);
  if (r.subject.empty()) {
    return Unexpected(ApiError::BadRequest("missing_field", "'subject' is required", "subject"));
  }
  if (r.policy.empty()) {
    return Unexpected(ApiError::BadRequest("missing_field", "'policy' is required", "policy"));
  }
  long long steps = 15;
  long long trials = 30;
  long long seed = 0;
  if (params.contains("steps")) {
    if (auto e = IntegerParam(params.at("steps"), "steps", 1, 1000, &steps)) return Unexpected(*e);
  }
  if (params.contains("trials")) {
    if (auto e = IntegerParam(params.at("trials"), "trials", 1, 100000, &trials)) {
      return Unexpected(*e);
    }
  }
  if (params.contains("seed")) {
    if (auto e = IntegerParam(params.at("seed"), "seed", 0, (1LL << 53), &seed)) {
      return Unexpected(*e);
    }
  }
  r.steps = static_cast<int>(steps);
  r.trials = static_cast<int>(trials);
  r.seed = static_cast<std::uint64_t>(seed);
  r.lambda = 1.0;
  if (params.contains("lambda1")) {
    if (auto e = NumberParam(params.at("lambda1"), "lambda1", &r.lambda)) return Unexpected(*e);
  }
  const long long proposals = static_cast<long long>(r.steps) * r.trials;
  if (proposals > limits.max_proposals) {
    ApiError e = ApiError::Unprocessable(
        "trials x steps = " + std::to_string(proposals) + " exceeds this server's bound of " +
            std::to_string(limits.max_proposals) +
            " proposals per replay (use safetune replay for larger runs)",
        "trials");
    e.code = "replay_too_large";
    return Unexpected(e);
  }

  ReplayDataset& dataset = r.dataset;
  dataset.max_rows = limits.max_rows;
  for (const std::string& k : options) {
    if (!params.contains(k)) continue;
    std::string value;
    if (auto e = StringParam(params, k, "", &value)) return Unexpected(*e);
    dataset.options[k] = value;
  }
  if (!csv && body.contains("rows")) {
    if (body.contains("csv")) {
      return Unexpected(
          ApiError::BadRequest("invalid_argument", "give either 'rows' or 'csv', not both", "csv"));
    }
    if (auto e = CheckRows(body.at("rows"), limits.max_rows)) return Unexpected(*e);
    dataset.rows = body.at("rows");
    return d;
  }
  if (csv) {
    if (!IsValidUtf8(req.body)) {
      return Unexpected(
          ApiError::BadRequest("invalid_encoding", "the CSV body is not valid UTF-8", "body"));
    }
    dataset.csv = req.body;
    dataset.csv_field = "body";
  } else {
    if (!body.contains("csv") || !body.at("csv").is_string()) {
      return Unexpected(ApiError::BadRequest(
          "missing_field", "the dataset is required: 'rows' (array) or 'csv' (string)", "rows"));
    }
    dataset.csv = body.at("csv").get<std::string>();
    dataset.csv_field = "csv";
  }
  return d;
}

json SessionJson(const store::SessionRow& r, const ModelTypeRegistry& types) {
  // Normalized by the type (ADMETS: a spec stored before declared-safe settings existed shows
  // them empty).
  const ModelType* type = types.Find(r.model_type);
  SessionConfig config =
      type != nullptr
          ? type->ParseStoredConfig(r.space_json, r.safety_json, r.lambda)
          : SessionConfig{json::parse(r.space_json), json::parse(r.safety_json), r.lambda};
  json derived = type != nullptr ? type->Derived(config) : json(nullptr);
  return {{"id", r.id},
          {"model_type", r.model_type},
          {"subject_id", r.subject_id},
          {"name", r.name ? json(*r.name) : json(nullptr)},
          {"space", std::move(config.space)},
          {"safety", std::move(config.safety)},
          {"lambda", r.lambda},
          {"policy", r.policy},
          {"seed", r.seed},
          {"state", r.state},
          {"observation_count", r.observation_count},
          {"derived", std::move(derived)},
          {"created_at", r.created_at},
          {"updated_at", r.updated_at}};
}

json ObservationJson(const store::ObservationRow& r) {
  return {{"id", r.id},
          {"session_id", r.session_id},
          {"seq", r.seq},
          {"setting", json::parse(r.setting_json)},
          {"outcome", r.outcome_json ? json::parse(*r.outcome_json) : json(nullptr)},
          {"status", r.status},
          {"suggestion_id", r.suggestion_id ? json(*r.suggestion_id) : json(nullptr)},
          {"idempotency_key", r.idempotency_key ? json(*r.idempotency_key) : json(nullptr)},
          {"created_at", r.created_at}};
}

json AuditJson(const store::AuditRow& r) {
  auto text = [](const std::optional<std::string>& s) { return s ? json(*s) : json(nullptr); };
  return {
      {"id", r.id},
      {"at", r.at},
      {"principal", r.principal_id ? json{{"id", *r.principal_id}, {"name", text(r.principal_name)}}
                                   : json(nullptr)},
      {"action", r.action},
      {"resource", text(r.resource)},
      {"request_id", text(r.request_id)},
      {"detail", r.detail_json ? json::parse(*r.detail_json) : json(nullptr)}};
}

json SuggestionJson(const store::SuggestionRow& r, const std::string& now) {
  // A pending suggestion whose lease has run out is expired, whether or not a later ask has
  // recorded that yet (ISO-8601 UTC strings of one format compare as times).
  const std::string state =
      r.state == "pending" && r.lease_expires_at <= now ? std::string("expired") : r.state;
  json provenance = json::parse(r.provenance_json);
  const bool has_milp = provenance.contains("milp") && !provenance.at("milp").is_null();
  return {{"id", r.id},
          {"session_id", r.session_id},
          {"seq", r.seq},
          {"state", state},
          {"setting", json::parse(r.setting_json)},
          {"provenance", std::move(provenance)},
          {"milp_url", has_milp
                           ? json("/v1/sessions/" + r.session_id + "/suggestions/" + r.id + "/milp")
                           : json(nullptr)},
          {"idempotency_key", r.idempotency_key ? json(*r.idempotency_key) : json(nullptr)},
          {"lease_expires_at", r.lease_expires_at},
          {"created_at", r.created_at}};
}

}  // namespace safetune::api
