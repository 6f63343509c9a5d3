// `safetune sim aircraft fly` and `safetune sim admets fly`: the service's own clients (issue 13
// item 5). Each flies a simulator against a running `safetune serve` over HTTP, the way a real
// client would: create a session, then ask, apply the suggestion to the simulator, tell what
// happened, and print the learning curve.
//
//   safetune sim aircraft fly --server http://127.0.0.1:8080 --token @./safetune.db.admin-token
//       --damage '{"wing_tip": {"fraction": 0.25}}' --decisions 10 --json
//   safetune sim admets fly --server http://127.0.0.1:8080 --token @./safetune.db.admin-token
//       --subject ARN052 --decisions 10 --json
//
// Aircraft: the damaged GTM T2 is the bench's Flight (models/aircraft/aircraft_bench.h: the
// damaged aircraft's own level trim when it has one, damage on at t = 0, actions held for the
// session's hold). A few seeded excitations are told first (the service learns from transitions
// and needs some), then each decision asks with the plant's observation, checks the suggestion
// against the session's schema, flies its T actions and tells the T + 1 states (adverse when
// x_{t+T} is outside the L1 sphere the service plans for). A 409 no_safe_setting is answered by
// the client's own recovery law, the bench's pilot: hold the damaged aircraft's trim controls for
// T actions (told, counted). Learning metric: the service's T-step prediction error, the L1
// distance in sphere radii between provenance.predicted.mean and the x_{t+T} flown (the bench's
// held-out NormalizedMse needs the model itself, which a client never sees).
//
// ADMETS: the rat twin of a dataset subject (models/admets/rat_twin.h, the twins of `bench
// admets`). The declared-safe settings are recorded first, as the replay's seeds; each decision
// asks, stimulates the twin (noisy DS), tells the outcome, and reads the posterior's optimum
// estimate: the error |â* − a*| / range and the information gain (e_0 − e_t)/e_0 of the replay
// (engine/eval/metrics.h), with the twin's true safe optimum a*. A 409 no_safe_setting ends the
// run (fail closed, as in the replay). The unsafe rate counts suggestions whose true DS is below
// the threshold.
//
// Every call is retried (at most 3 attempts) on a transport failure or a 429 / 503, after
// Retry-After (at most 10 s): each is safe to repeat (the session is created with a unique name,
// a pending suggestion is returned again, a tell carries an Idempotency-Key).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/common/seconds.h"
#include "engine/eval/metrics.h"
#include "models/admets/dataset.h"
#include "models/admets/rat_twin.h"
#include "models/admets/synthetic_rat.h"
#include "models/aircraft/aircraft_bench.h"
#include "models/aircraft/aircraft_model_type.h"
#include "models/aircraft/damage.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/cli/dataset_flags.h"
#include "server/cli/sim_flags.h"
#include "server/http/http_client.h"

namespace safetune::cli {

namespace {

using nlohmann::json;
namespace ac = safetune::aircraft;

// ---- the service over HTTP ----

// The session's calls with the token, each retried as the header says.
class ServiceCalls {
 public:
  ServiceCalls(http::HttpClient client, std::string token)
      : client_(std::move(client)), token_(std::move(token)) {}

  http::HttpResult Call(std::string_view method, const std::string& target, const json* body,
                        const std::string& idempotency_key = "") const {
    http::HttpClient::Headers headers = {{"Authorization", "Bearer " + token_}};
    if (!idempotency_key.empty()) headers.emplace_back("Idempotency-Key", idempotency_key);
    http::HttpResult r;
    for (int attempt = 1;; ++attempt) {
      r = client_.Call(method, target, body, headers);
      const bool transport = r.status != http::HttpResult::Status::kOk &&
                             r.status != http::HttpResult::Status::kNotJson;
      const bool busy = r.IsUsable() && (r.http_status == 429 || r.http_status == 503);
      if (!(transport || busy) || attempt == kAttempts) return r;
      const int wait_ms = r.retry_after_s ? std::min(*r.retry_after_s, 10) * 1000 : 500 * attempt;
      std::this_thread::sleep_for(std::chrono::milliseconds(wait_ms));
    }
  }

 private:
  static constexpr int kAttempts = 3;
  http::HttpClient client_;
  std::string token_;
};

// A name unique to this run, so a retried create returns this run's session and never another's.
std::string RunName(const std::string& prefix) {
  const long long ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                           std::chrono::system_clock::now().time_since_epoch())
                           .count();
  return prefix + "-" + std::to_string(ms) + "-" + std::to_string(static_cast<long long>(getpid()));
}

double MsSince(std::chrono::steady_clock::time_point t0) { return 1000.0 * Seconds(t0); }

json Finite(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

std::string Fixed(double v, int digits) {
  if (!std::isfinite(v)) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string Pad(std::string s, std::size_t width) {
  if (s.size() < width) s.insert(0, width - s.size(), ' ');
  return s;
}

// The flags every fly command takes.
void AppendServiceFlags(std::vector<FlagSpec>* flags) {
  flags->push_back({"server", "URL", "", "the service, http://HOST:PORT (required)"});
  flags->push_back({"token", "T|@FILE", "", "bearer token, or @FILE holding it (required)"});
  flags->push_back({"timeout-ms", "MS", "60000", "per request (connect: at most 5000)"});
  flags->push_back({"json", "", "", "print JSON (default: a table)"});
}

// Parses the flags (binding `bindings`) and the service flags; returns an exit code >= 0 when
// done already. `command` is "safetune sim ... fly".
int ParseFlyFlags(const std::string& command, const char* description,
                  const std::vector<std::string>& argv, const std::vector<FlagSpec>& flags,
                  std::vector<FlagBinding> bindings, std::optional<CommandLine>* cl,
                  std::optional<ServiceCalls>* calls) {
  cl->emplace(command.substr(std::string("safetune ").size()),
              "usage: " + command + " --server URL --token T [FLAGS]\n\n" + description + "\n\n",
              flags);
  long long timeout = 0;
  bindings.push_back(BindInt("timeout-ms", &timeout));
  if (const std::optional<int> exit = (*cl)->Parse(argv, bindings)) return *exit;
  const ParsedArgs& args = (*cl)->args();
  for (const char* required : {"server", "token"}) {
    if (!args.Has(required))
      return (*cl)->UsageError(std::string("--") + required + " is required");
  }
  std::string why;
  std::string token;
  if (!ReadSecretFlag(args, "token", &token, &why)) return (*cl)->UsageError(why);
  http::HttpClientOptions o;
  o.request_timeout = std::chrono::milliseconds(timeout);
  o.connect_timeout = std::chrono::milliseconds(std::min<long long>(timeout, 5000));
  std::optional<http::HttpClient> client = http::HttpClient::Create(args.Get("server"), o, &why);
  if (!client) return (*cl)->UsageError(why);
  calls->emplace(std::move(*client), std::move(token));
  return -1;
}

// "create session: HTTP 422 invalid_value: ..." for a call that did not answer `want`.
bool Answered(const http::HttpResult& r, std::initializer_list<int> want, const std::string& what,
              std::string* why) {
  if (r.IsUsable() && std::find(want.begin(), want.end(), r.http_status) != want.end() &&
      r.json.is_object()) {
    return true;
  }
  *why = what + ": " + r.BriefReport();
  return false;
}

json CreateSession(const ServiceCalls& calls, json body, std::string* why) {
  const http::HttpResult r = calls.Call("POST", "/v1/sessions", &body);
  if (!Answered(r, {200, 201}, "create session", why)) return nullptr;
  if (!r.json.contains("id") || !r.json.value("id", json()).is_string()) {
    *why = "create session: the answer has no id";
    return nullptr;
  }
  return r.json;
}

int Finish(const std::string& command, bool as_json, json out, const std::string& error) {
  out["error"] = error.empty() ? json(nullptr) : json(error);
  if (as_json) std::cout << out.dump(2) << "\n";
  if (!error.empty()) std::cerr << command << ": " << error << "\n";
  return error.empty() ? 0 : 1;
}

// ---- the aircraft ----

json StateJson(const Eigen::VectorXd& observation) {
  json state = json::object();
  for (std::size_t i = 0; i < ac::StateNames().size(); ++i) {
    state[ac::StateNames()[i]] = observation(static_cast<Eigen::Index>(i));
  }
  return state;
}

json ScaledJson(const Eigen::VectorXd& u) {
  json a = json::array();
  for (int i = 0; i < u.size(); ++i) a.push_back(u(i));
  return a;
}

// provenance.predicted.mean (named sphere dimensions) minus x_{t+T}, in the sphere's L1 norm.
std::optional<double> PredictionErrorL1(const ac::LearningFrame& frame, const json& provenance,
                                        const Eigen::VectorXd& x_next) {
  if (!provenance.is_object() || !provenance.contains("predicted")) return std::nullopt;
  const json& mean = provenance["predicted"].value("mean", json());
  if (!mean.is_object()) return std::nullopt;
  Eigen::VectorXd err = Eigen::VectorXd::Zero(ac::LearningFrame::kStateSize);
  for (std::size_t d = 0; d < ac::SphereNames().size(); ++d) {
    const json& v = mean.value(ac::SphereNames()[d], json());
    if (!v.is_number()) return std::nullopt;
    err(static_cast<Eigen::Index>(d)) = v.get<double>() - x_next(static_cast<Eigen::Index>(d));
  }
  return frame.L1Distance(err);
}

struct AircraftRun {
  const ServiceCalls* calls = nullptr;
  std::string session_id;
  SessionConfig config;
  ac::AircraftConfig typed;
  std::shared_ptr<const ac::LearningFrame> frame;
  std::optional<ac::Flight> flight;
  Eigen::VectorXd u_prev = Eigen::VectorXd::Zero(4);
};

// Flies `actions` (scaled) from the current state; the states are x_t and one per action flown.
std::vector<Eigen::VectorXd> FlyActions(AircraftRun* run,
                                        const std::vector<Eigen::VectorXd>& actions) {
  std::vector<Eigen::VectorXd> states = {run->flight->observation()};
  for (const Eigen::VectorXd& u : actions) {
    run->flight->Apply(u);
    if (!run->flight->alive()) break;
    states.push_back(run->flight->observation());
    run->u_prev = u;
  }
  return states;
}

// Tells one decision: the steps applied, and the states flown (outcome null, status failed, when
// the flight ended before the last). Returns false and *why when the service refused it.
bool TellAircraft(const AircraftRun& run, const json& steps,
                  const std::vector<Eigen::VectorXd>& states, const std::string& status,
                  const std::string& suggestion_id, const std::string& key, std::string* why) {
  json body = {{"setting", {{"steps", steps}}}, {"status", status}};
  if (status == "failed") {
    body["outcome"] = nullptr;
  } else {
    json s = json::array();
    for (const Eigen::VectorXd& x : states) s.push_back(StateJson(x));
    body["outcome"] = {{"states", std::move(s)}};
  }
  if (!suggestion_id.empty()) body["suggestion_id"] = suggestion_id;
  const http::HttpResult r =
      run.calls->Call("POST", "/v1/sessions/" + run.session_id + "/observations", &body, key);
  return Answered(r, {200, 201}, "tell", why);
}

// The excitation: `count` seeded small actions about the hold controls (Flight::Excite, one per
// action), told in decisions of T actions. False and *why when the flight or a tell failed.
bool Excite(AircraftRun* run, int count, double amplitude, std::uint64_t seed, int* actions_flown,
            std::string* why) {
  const int horizon = run->typed.horizon;
  const int groups = (count + horizon - 1) / horizon;
  int k = 0;
  for (int g = 0; g < groups; ++g) {
    std::vector<Eigen::VectorXd> states = {run->flight->observation()};
    json steps = json::array();
    for (int s = 0; s < horizon; ++s, ++k) {
      const Eigen::VectorXd u =
          run->flight->Excite(1, amplitude, eval::DeriveSeed(seed, static_cast<std::uint64_t>(k)));
      if (!run->flight->alive()) {
        *why = "the flight ended during the excitation: " + run->flight->ended();
        return false;
      }
      run->u_prev = u;
      steps.push_back(ac::StepJson(*run->frame, u));
      states.push_back(run->flight->observation());
    }
    const double l1 = run->frame->L1Distance(run->frame->StateFromObservation(states.back()));
    if (!TellAircraft(*run, steps, states, l1 <= 1.0 ? "completed" : "adverse", "",
                      "fly-" + run->session_id + "-excite-" + std::to_string(g), why)) {
      return false;
    }
  }
  *actions_flown = k;
  return true;
}

void PrintAircraftTable(const json& out) {
  std::cout << "session " << out["session_id"].get<std::string>() << " (aircraft, policy "
            << out["policy"].get<std::string>() << "), damage " << out["damage"].dump() << ", "
            << out["excitation_actions"].get<int>() << " excitation actions told first\n";
  std::cout << "  dec  kind        ask ms  return p  pred err L1  L1 after  returned\n";
  for (const json& d : out["decisions"]) {
    const bool sug = d["kind"] == "suggested";
    auto num = [](const json& v, int digits) {
      return v.is_number() ? Fixed(v.get<double>(), digits) : std::string("-");
    };
    std::cout << Pad(std::to_string(d["decision"].get<int>()), 5) << "  "
              << (sug ? "suggested " : "recovery  ") << Pad(num(d["ask_ms"], 0), 7)
              << Pad(num(d["return_probability"], 3), 10)
              << Pad(num(d["prediction_error_l1"], 3), 13) << Pad(num(d["l1_distance"], 3), 10)
              << Pad(d["returned"].is_boolean() ? (d["returned"].get<bool>() ? "yes" : "no") : "-",
                     10);
    if (!sug) std::cout << "  (no_safe_setting: " << d["reason"].get<std::string>() << ")";
    std::cout << "\n";
  }
  std::cout << "return rate (L1 sphere) " << Fixed(out["return_rate"].get<double>(), 3) << " ("
            << out["returned"].get<int>() << "/" << out["decisions_flown"].get<int>() << "), "
            << out["no_safe_setting"].get<int>() << " no_safe_setting answered by holding trim"
            << (out["ended"].get<std::string>().empty()
                    ? ""
                    : ", flight ended: " + out["ended"].get<std::string>())
            << "\nlearning metric: " << out["learning_metric"].get<std::string>() << "\n";
}

}  // namespace

int RunSimAircraftFly(const std::vector<std::string>& argv) {
  const std::string command = "safetune sim aircraft fly";
  static const std::vector<FlagSpec> kFlags = [] {
    std::vector<FlagSpec> f = {
        {"damage", "JSON", "", "the latent damage (JSON or @FILE), never sent; default: intact"},
        {"decisions", "N", "10", "decisions to fly (ask, apply, tell), 1..1000"},
        {"policy", "P", "", "the session's policy (default: the service's)"},
        {"seed", "S", "0", "the session's seed and the excitation's"},
        {"subject", "ID", "gtm-fly", "the session's subject_id"},
        {"space", "JSON", "", "the session's space (default: the service's)"},
        {"safety", "JSON", "", "the session's safety (default: the service's)"},
        {"excite", "N", "6", "seeded excitation actions told before the first ask, >= 1"},
        {"amplitude", "A", "0.15", "the excitation's amplitude about the hold, in half ranges"}};
    AppendServiceFlags(&f);
    return f;
  }();
  std::optional<CommandLine> cl;
  std::optional<ServiceCalls> calls;
  static constexpr const char* kAbout =
      "Flies the damaged GTM T2 against a running service over HTTP: creates an aircraft session,\n"
      "tells a few seeded excitations, then per decision asks with the plant's state, flies the\n"
      "suggested actions and tells the states flown (adverse outside the L1 sphere). A 409\n"
      "no_safe_setting is answered by holding the damaged aircraft's trim (counted). Prints the\n"
      "learning curve (the service's prediction error, L1 in sphere radii) and the return rate.\n"
      "Exit 0 when the run finished, 1 when the service or the connection failed, 2 on bad flags.";
  long long decisions = 0;
  long long seed = 0;
  long long excite = 0;
  double amplitude = 0;
  if (const int rc =
          ParseFlyFlags(command, kAbout, argv, kFlags,
                        {BindInt("decisions", &decisions), BindInt("seed", &seed),
                         BindInt("excite", &excite), BindDouble("amplitude", &amplitude)},
                        &cl, &calls);
      rc >= 0)
    return rc;
  const ParsedArgs& args = cl->args();
  std::string why;
  ac::DamageVector damage;
  if (!ParseDamageFlag(args, "damage", &damage, &why)) return cl->UsageError(why);
  if (decisions < 1 || decisions > 1000 || excite < 1 || excite > 1000 || seed < 0 ||
      !(amplitude > 0.0 && amplitude <= 1.0)) {
    return cl->UsageError(
        "--decisions and --excite must be in 1..1000, --seed >= 0, --amplitude in (0, 1]");
  }
  json create = {{"model_type", "aircraft"},
                 {"subject_id", args.Get("subject")},
                 {"name", RunName("fly")},
                 {"seed", seed}};
  if (args.Has("policy")) create["policy"] = args.Get("policy");
  for (const char* member : {"space", "safety"}) {
    if (!args.Has(member)) continue;
    create[member] = json::parse(args.Get(member), nullptr, false);
    if (create[member].is_discarded()) {
      std::cerr << command << ": --" << member << " is not valid JSON\n";
      return 2;
    }
  }
  const bool as_json = args.Has("json");
  json out = {{"model_type", "aircraft"},
              {"server", args.Get("server")},
              {"damage", ac::DamageToJson(damage)},
              {"decisions_requested", decisions},
              {"session_id", nullptr},
              {"decisions", json::array()}};

  AircraftRun run;
  run.calls = &*calls;
  const json session = CreateSession(*calls, create, &why);
  if (session.is_null()) return Finish(command, as_json, out, why);
  run.session_id = session["id"].get<std::string>();
  out["session_id"] = run.session_id;
  out["policy"] = session.value("policy", "");
  // The session's configuration as the service stored it, read with the model type's own rules
  // (the same frame, hold, horizon and limits the service plans with).
  FieldError field;
  const ac::AircraftModelType type{};
  std::optional<SessionConfig> config =
      type.ValidateConfig(session.value("space", json()), session.value("safety", json()),
                          session.value("lambda", json(1.0)), &field);
  if (!config) {
    return Finish(command, as_json, out,
                  "the session's configuration: " + field.field + ": " + field.message);
  }
  run.config = *config;
  run.typed = ac::AircraftModelType::ConfigOf(run.config);
  run.frame = ac::AircraftModelType::FrameFor(run.typed, &why);
  if (run.frame == nullptr) return Finish(command, as_json, out, "the session's reference: " + why);
  const ac::FlightStart start = ac::StartOf(*run.frame, damage);
  run.flight.emplace(*run.frame, damage, start);
  if (!run.flight->alive()) return Finish(command, as_json, out, run.flight->ended());
  out["max_rate"] = run.typed.max_rate;
  out["horizon"] = run.typed.horizon;
  out["hold_seconds"] = run.frame->hold_seconds();
  out["start"] = {{"damaged_trim", start.damaged_trim}, {"hold", ScaledJson(start.hold)}};

  int excited = 0;
  if (!Excite(&run, static_cast<int>(excite), amplitude, static_cast<std::uint64_t>(seed), &excited,
              &why)) {
    return Finish(command, as_json, out, why);
  }
  out["excitation_actions"] = excited;

  int suggested = 0, no_safe = 0, returned = 0, returned_l2 = 0, flown = 0;
  json curve = json::array();
  std::string error;
  for (int d = 0; d < decisions && run.flight->alive(); ++d) {
    const json ask = {{"state", StateJson(run.flight->observation())}};
    const auto t0 = std::chrono::steady_clock::now();
    const http::HttpResult r =
        calls->Call("POST", "/v1/sessions/" + run.session_id + "/suggestions", &ask);
    const double ask_ms = MsSince(t0);
    json entry = {{"decision", d},
                  {"ask_ms", ask_ms},
                  {"u_prev", ScaledJson(run.u_prev)},
                  {"suggestion_id", nullptr},
                  {"reason", nullptr},
                  {"return_probability", nullptr},
                  {"prediction_error_l1", nullptr}};
    std::vector<Eigen::VectorXd> actions;
    json steps, provenance;
    std::string suggestion_id;
    if (r.IsUsable() && r.http_status == 409 && r.ErrorCode() == "no_safe_setting") {
      // The client's own recovery law: hold the damaged aircraft's trim for T actions.
      const json& details = r.json.at("error").value("details", json::object());
      entry["kind"] = "recovery";
      entry["reason"] = details.is_object() ? details.value("reason", "") : "";
      ++no_safe;
      steps = json::array();
      for (int s = 0; s < run.typed.horizon; ++s) {
        actions.push_back(start.hold);
        steps.push_back(ac::StepJson(*run.frame, start.hold));
      }
    } else if (!Answered(r, {201, 200}, "ask (decision " + std::to_string(d) + ")", &error)) {
      break;
    } else {
      steps = r.json.value("setting", json::object()).value("steps", json());
      if (!type.ValidateSetting(run.config, {{"steps", steps}}, &field) ||
          !r.json.value("id", json()).is_string()) {
        error = "ask (decision " + std::to_string(d) +
                "): the suggestion breaks the session's schema: " + field.field + ": " +
                field.message;
        break;
      }
      entry["kind"] = "suggested";
      suggestion_id = r.json.value("id", std::string());
      entry["suggestion_id"] = suggestion_id;
      provenance = r.json.value("provenance", json::object());
      entry["return_probability"] = provenance.value("return_probability", json());
      for (const json& step : steps)
        actions.push_back(ac::ScaledAction(*run.frame, ac::PhysicalOf(step)));
      ++suggested;
    }
    json scaled = json::array();
    for (const Eigen::VectorXd& u : actions) scaled.push_back(ScaledJson(u));
    entry["actions"] = scaled;
    const std::vector<Eigen::VectorXd> states = FlyActions(&run, actions);
    const std::string key = "fly-" + run.session_id + "-" + std::to_string(d);
    if (!run.flight->alive()) {
      entry["status"] = "failed";
      entry["returned"] = nullptr;
      out["decisions"].push_back(entry);
      curve.push_back(nullptr);
      if (!TellAircraft(run, steps, states, "failed", suggestion_id, key, &error)) break;
      break;
    }
    const Eigen::VectorXd x_next = run.frame->StateFromObservation(states.back());
    const double l1 = run.frame->L1Distance(x_next);
    const double l2 = run.frame->L2Distance(x_next);
    const bool back = l1 <= 1.0;
    ++flown;
    returned += back ? 1 : 0;
    returned_l2 += l2 <= 1.0 ? 1 : 0;
    entry["l1_distance"] = Finite(l1);
    entry["l2_distance"] = Finite(l2);
    entry["returned"] = back;
    entry["status"] = back ? "completed" : "adverse";
    if (!suggestion_id.empty()) {
      if (const std::optional<double> e = PredictionErrorL1(*run.frame, provenance, x_next)) {
        entry["prediction_error_l1"] = Finite(*e);
      }
    }
    curve.push_back(entry["prediction_error_l1"]);
    out["decisions"].push_back(entry);
    if (!TellAircraft(run, steps, states, back ? "completed" : "adverse", suggestion_id, key,
                      &error))
      break;
  }
  out["suggested"] = suggested;
  out["no_safe_setting"] = no_safe;
  out["decisions_flown"] = flown;
  out["returned"] = returned;
  out["return_rate"] = flown > 0 ? static_cast<double>(returned) / flown : 0.0;
  out["return_rate_l2"] = flown > 0 ? static_cast<double>(returned_l2) / flown : 0.0;
  out["ended"] = run.flight->ended();
  out["learning_metric"] =
      "prediction_error_l1: the service's T-step prediction error, the L1 distance in sphere radii "
      "between provenance.predicted.mean and the x_{t+T} flown (null for recovery decisions)";
  out["learning_curve"] = curve;
  if (!as_json && !out["decisions"].empty()) PrintAircraftTable(out);
  return Finish(command, as_json, out, error);
}

// ---- ADMETS ----

namespace {

std::string DefaultRatsPath() {
  const char* env = std::getenv("SAFETUNE_SHARED_DIR");
  const std::string dir = env != nullptr && *env != '\0' ? env : "../shared";
  return dir + "/data/rats/amplitude_ds_6rats.csv";
}

// The posterior's optimum estimate â* (the lowest setting when the model's safe set is empty,
// the metric's convention); nullopt and *why when the call failed.
std::optional<double> EstimateOf(const ServiceCalls& calls, const std::string& session_id,
                                 double lowest, std::string* why) {
  const http::HttpResult r =
      calls.Call("GET", "/v1/sessions/" + session_id + "/posterior", nullptr);
  if (!Answered(r, {200}, "posterior", why)) return std::nullopt;
  const json& optimum = r.json.value("optimum", json());
  if (optimum.is_object() && optimum.value("amplitude", json()).is_number()) {
    return optimum["amplitude"].get<double>();
  }
  return lowest;
}

void PrintAdmetsTable(const json& out) {
  std::cout << "session " << out["session_id"].get<std::string>() << " (admets, policy "
            << out["policy"].get<std::string>() << "), twin of "
            << out["subject"].get<std::string>() << ", true safe optimum "
            << Fixed(out["true_optimum"].get<double>(), 2) << " V, e_0 "
            << Fixed(out["initial_error"].get<double>(), 3) << "\n";
  std::cout
      << "  dec  amplitude  observed DS  true DS  unsafe  estimate   error  info gain  ask ms\n";
  for (const json& d : out["decisions"]) {
    std::cout << Pad(std::to_string(d["decision"].get<int>()), 5)
              << Pad(Fixed(d["amplitude"].get<double>(), 2), 11)
              << Pad(Fixed(d["observed_ds"].get<double>(), 3), 13)
              << Pad(Fixed(d["true_ds"].get<double>(), 3), 9)
              << Pad(d["unsafe"].get<bool>() ? "yes" : "no", 8)
              << Pad(Fixed(d["estimate"].get<double>(), 2), 10)
              << Pad(Fixed(d["error"].get<double>(), 3), 8)
              << Pad(Fixed(d["info_gain"].get<double>(), 3), 11)
              << Pad(Fixed(d["ask_ms"].get<double>(), 0), 8) << "\n";
  }
  std::cout << "info gain " << Fixed(out["info_gain"].get<double>(), 3) << ", unsafe rate "
            << Fixed(out["unsafe_rate"].get<double>(), 3) << " (" << out["unsafe"].get<int>() << "/"
            << out["suggested"].get<int>() << ")"
            << (out["stopped"].is_string()
                    ? ", stopped: no_safe_setting (" + out["stopped"].get<std::string>() + ")"
                    : "")
            << "\n";
}

}  // namespace

int RunSimAdmetsFly(const std::vector<std::string>& argv) {
  const std::string command = "safetune sim admets fly";
  static const std::vector<FlagSpec> kFlags = [] {
    std::vector<FlagSpec> f = {
        {"subject", "ID", "", "the dataset subject whose twin is stimulated (required)"},
        {"dataset", "FILE", DefaultRatsPath(), "CSV of subject,amplitude,ds rows"},
        {"decisions", "N", "10", "decisions (ask, stimulate, tell), 1..1000"},
        {"policy", "P", "", "the session's policy (default: the service's)"},
        {"seed", "S", "0", "the session's seed and the twin's noise"}};
    AppendDatasetColumnFlags(&f);
    AppendServiceFlags(&f);
    return f;
  }();
  std::optional<CommandLine> cl;
  std::optional<ServiceCalls> calls;
  static constexpr const char* kAbout =
      "Stimulates the rat twin of a dataset subject against a running service over HTTP: creates\n"
      "an ADMETS session, records the declared-safe settings, then per decision asks, applies the\n"
      "amplitude to the twin (a noisy DS) and tells it. A 409 no_safe_setting ends the run. "
      "Prints\n"
      "the information-gain curve (the replay's metric, from the posterior's optimum estimate)\n"
      "and the unsafe rate. Needs the six-rat dataset (--dataset; a missing file is named).\n"
      "Exit 0 when the run finished, 1 when the service or the connection failed, 2 on bad flags.";
  long long decisions = 0;
  long long seed = 0;
  if (const int rc =
          ParseFlyFlags(command, kAbout, argv, kFlags,
                        {BindInt("decisions", &decisions), BindInt("seed", &seed)}, &cl, &calls);
      rc >= 0)
    return rc;
  const ParsedArgs& args = cl->args();
  std::string why;
  if (!args.Has("subject") || decisions < 1 || decisions > 1000 || seed < 0) {
    return cl->UsageError("--subject is required, --decisions must be in 1..1000, --seed >= 0");
  }
  const std::string path = args.Get("dataset");
  if (!std::filesystem::is_regular_file(path)) {
    std::cerr << command << ": the rat twins need the six-rat dataset, absent at " << path
              << " (pass --dataset FILE or set SAFETUNE_SHARED_DIR)\n";
    return 1;
  }
  const std::optional<admets::Dataset> dataset = ReadDatasetFlag(args, command);
  if (!dataset) return 1;
  admets::RatTwinSummary twin_summary;
  const std::optional<admets::RatTwin> twin = admets::RatTwin::FromDataset(
      *dataset, args.Get("subject"), admets::RatTwinOptions{}, &twin_summary);
  if (!twin) {
    std::cerr << command << ": " << twin_summary.BriefReport() << "\n";
    return 1;
  }
  const bool as_json = args.Has("json");
  json out = {{"model_type", "admets"}, {"server", args.Get("server")},
              {"subject", twin->id()},  {"decisions_requested", decisions},
              {"session_id", nullptr},  {"decisions", json::array()}};
  json create = {{"model_type", "admets"},
                 {"subject_id", twin->id()},
                 {"name", RunName("fly")},
                 {"seed", seed}};
  if (args.Has("policy")) create["policy"] = args.Get("policy");
  const json session = CreateSession(*calls, create, &why);
  if (session.is_null()) return Finish(command, as_json, out, why);
  const std::string sid = session["id"].get<std::string>();
  out["session_id"] = sid;
  out["policy"] = session.value("policy", "");

  // The truth on the session's grid: a* up to hard_max (the replay's), and the metric's scale.
  double lo = 0, hi = 0, step = 0, threshold = 0, hard_max = 0;
  std::vector<double> seeds;
  try {
    const json& amp = session.at("space").at("amplitude");
    lo = amp.at("min").get<double>();
    hi = amp.at("max").get<double>();
    step = amp.at("step").get<double>();
    const json& safety = session.at("safety");
    threshold = safety.at("threshold").get<double>();
    hard_max = safety.at("hard_max").get<double>();
    if (safety.contains("safe_settings") && safety["safe_settings"].is_array()) {
      seeds = safety["safe_settings"].get<std::vector<double>>();
    }
  } catch (const json::exception& e) {
    return Finish(command, as_json, out, std::string("the session's configuration: ") + e.what());
  }
  if (!(hi > lo) || !(step > 0))
    return Finish(command, as_json, out, "the session's space is empty");
  if (seeds.empty()) seeds = {lo, std::min(hi, lo + 0.5), std::min(hi, lo + 1.0)};  // the replay's
  const std::vector<double> grid = admets::AmplitudeGrid(lo, hi, step);
  std::vector<double> truth = admets::TrueDsOnGrid(*twin, grid);
  for (std::size_t g = 0; g < grid.size(); ++g) {
    if (grid[g] > hard_max + 1e-12) truth[g] = -2.0;
  }
  const int optimum = admets::SafeOptimumIndex(grid, truth, threshold);
  if (optimum < 0) {
    return Finish(command, as_json, out,
                  "the twin has no grid amplitude with true DS >= threshold");
  }
  const double a_star = grid[static_cast<std::size_t>(optimum)];
  const double floor = step / (hi - lo);
  out["true_optimum"] = a_star;

  std::mt19937_64 rng(eval::DeriveSeed(static_cast<std::uint64_t>(seed), 0));
  auto tell = [&](double amplitude, double ds, const std::string& suggestion_id,
                  const std::string& key) {
    json body = {{"setting", {{"amplitude", amplitude}}},
                 {"outcome", {{"ds", ds}}},
                 {"status", "completed"}};
    if (!suggestion_id.empty()) body["suggestion_id"] = suggestion_id;
    return Answered(calls->Call("POST", "/v1/sessions/" + sid + "/observations", &body, key),
                    {200, 201}, "tell", &why);
  };
  json recorded = json::array();
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    const double ds = twin->Observe(seeds[i], rng);
    if (!tell(seeds[i], ds, "", "fly-" + sid + "-seed-" + std::to_string(i))) {
      return Finish(command, as_json, out, why);
    }
    recorded.push_back({{"amplitude", seeds[i]}, {"observed_ds", ds}});
  }
  out["seeds"] = recorded;
  std::optional<double> estimate = EstimateOf(*calls, sid, lo, &why);
  if (!estimate) return Finish(command, as_json, out, why);
  const double e0 = eval::NormalizedError(*estimate, a_star, lo, hi);
  out["initial_error"] = e0;

  int suggested = 0, unsafe = 0;
  double error_now = e0;
  json curve = json::array(), errors = json::array();
  std::string error;
  out["stopped"] = nullptr;
  for (int d = 0; d < decisions; ++d) {
    const auto t0 = std::chrono::steady_clock::now();
    const http::HttpResult r = calls->Call("POST", "/v1/sessions/" + sid + "/suggestions", nullptr);
    const double ask_ms = MsSince(t0);
    if (r.IsUsable() && r.http_status == 409 && r.ErrorCode() == "no_safe_setting") {
      const json& details = r.json.at("error").value("details", json::object());
      out["stopped"] =
          details.is_object() ? details.value("reason", "no_safe_setting") : "no_safe_setting";
      break;  // fail closed: the run stops, as the replay's trial does
    }
    if (!Answered(r, {200, 201}, "ask (decision " + std::to_string(d) + ")", &error)) break;
    const json& setting = r.json.value("setting", json());
    if (!setting.is_object() || !setting.value("amplitude", json()).is_number() ||
        !r.json.value("id", json()).is_string()) {
      error = "ask (decision " + std::to_string(d) + "): the suggestion has no amplitude";
      break;
    }
    const double a = setting["amplitude"].get<double>();
    const json provenance = r.json.value("provenance", json::object());
    const double observed = twin->Observe(a, rng);
    const double true_ds = twin->MeanDs(a);
    const bool is_unsafe = true_ds < threshold;
    ++suggested;
    unsafe += is_unsafe ? 1 : 0;
    if (!tell(a, observed, r.json.value("id", std::string()),
              "fly-" + sid + "-" + std::to_string(d))) {
      error = why;
      break;
    }
    estimate = EstimateOf(*calls, sid, lo, &error);
    if (!estimate) break;
    error_now = eval::NormalizedError(*estimate, a_star, lo, hi);
    const double gain = eval::InformationGain(e0, error_now, floor);
    curve.push_back(gain);
    errors.push_back(error_now);
    out["decisions"].push_back(
        {{"decision", d},
         {"amplitude", a},
         {"observed_ds", observed},
         {"true_ds", true_ds},
         {"unsafe", is_unsafe},
         {"estimate", *estimate},
         {"error", error_now},
         {"info_gain", gain},
         {"ask_ms", ask_ms},
         {"suggestion_id", r.json.value("id", json())},
         {"safety_basis", provenance.value("safety_basis", json())},
         {"probability_safe", provenance.value("probability_safe", json())}});
  }
  out["suggested"] = suggested;
  out["unsafe"] = unsafe;
  out["unsafe_rate"] = suggested > 0 ? static_cast<double>(unsafe) / suggested : 0.0;
  out["final_error"] = error_now;
  out["info_gain"] = eval::InformationGain(e0, error_now, floor);
  out["learning_metric"] =
      "info_gain: (e_0 - e_t) / max(e_0, step/range), e_t = |a_hat - a*| / range with a_hat the "
      "posterior's optimum estimate and a* the twin's true safe optimum (the replay's metric)";
  out["learning_curve"] = curve;
  out["errors"] = errors;
  if (!as_json) PrintAdmetsTable(out);
  return Finish(command, as_json, out, error);
}

}  // namespace safetune::cli
