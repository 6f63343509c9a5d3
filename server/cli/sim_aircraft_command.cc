// `safetune sim aircraft trim|modes|run`: the GTM T2 simulator from the command line. Thin: parse
// flags, call models/aircraft, print (JSON with --json).
//
//   safetune sim aircraft trim --keas 80 --alt 800 --damage '{"wing_tip": {"fraction": 0.25}}'
//   --json safetune sim aircraft modes --keas 90 --alt 800 --json safetune sim aircraft run
//   --damage '{"vertical_tail": {"fraction": 1}}' --controls hold
//       --seconds 3 --json
// --damage takes the JSON itself or @FILE; --controls takes hold or a CSV/JSON schedule file.
#include <iostream>

#include <nlohmann/json.hpp>

#include "models/aircraft/damage.h"
#include "models/aircraft/modes.h"
#include "models/aircraft/sim_json.h"
#include "models/aircraft/trim.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/cli/sim_flags.h"

namespace safetune::cli {

namespace {

namespace ac = safetune::aircraft;

struct Common {
  std::optional<ParsedArgs> args;
  ac::DamageVector damage;
  ac::TrimOptions trim;
};

// Parses the flags shared by trim and modes; returns an exit code (>= 0) when done already.
int ParseCommon(const std::string& name, const std::vector<std::string>& argv,
                const std::vector<FlagSpec>& flags, Common* c) {
  std::string why;
  c->args = ParsedArgs::Parse(argv, flags, &why);
  if (!c->args) {
    std::cerr << "safetune sim aircraft " << name << ": " << why << "\n";
    return 2;
  }
  if (c->args->help_requested()) {
    std::cout << "usage: safetune sim aircraft " << name << " [FLAGS]\n\n" << FlagHelp(flags);
    return 0;
  }
  const std::optional<double> keas = c->args->GetDouble("keas", &why);
  const std::optional<double> alt = keas ? c->args->GetDouble("alt", &why) : std::nullopt;
  if (!keas || !alt || !ParseDamageFlag(*c->args, "damage", &c->damage, &why)) {
    std::cerr << "safetune sim aircraft " << name << ": " << why << "\n";
    return 2;
  }
  c->trim.keas = *keas;
  c->trim.altitude_ft = *alt;
  if (!c->trim.IsValid(&why)) {
    std::cerr << "safetune sim aircraft " << name << ": " << why << "\n";
    return 2;
  }
  return -1;
}

const std::vector<FlagSpec>& TrimFlags() {
  static const std::vector<FlagSpec> kFlags = {
      {"keas", "K", "80", "equivalent airspeed, kt"},
      {"alt", "FT", "800", "altitude, ft"},
      {"damage", "JSON", "", "damage vector (JSON or @FILE); default: intact"},
      {"json", "", "", "print JSON"}};
  return kFlags;
}

}  // namespace

int RunSimAircraftTrim(const std::vector<std::string>& argv) {
  Common c;
  if (const int rc = ParseCommon("trim", argv, TrimFlags(), &c); rc >= 0) return rc;
  const ac::TrimResult t = ac::TrimLevelFlight(ac::GtmAircraft(c.damage), c.trim);
  const bool ok = t.summary.IsUsable();
  if (c.args->Has("json")) {
    std::cout << ac::TrimToJson(t, c.trim).dump(2) << "\n";
  } else {
    std::cout << t.summary.BriefReport() << "\nalpha " << t.alpha_deg << " deg, beta " << t.beta_deg
              << " deg, elevator " << t.elevator_deg << " deg, aileron " << t.aileron_deg
              << " deg, rudder " << t.rudder_deg << " deg, throttle " << t.throttle_pct
              << " %, thrust " << t.thrust_lbf << " lbf\n";
  }
  return ok ? 0 : 1;
}

int RunSimAircraftModes(const std::vector<std::string>& argv) {
  Common c;
  if (const int rc = ParseCommon("modes", argv, TrimFlags(), &c); rc >= 0) return rc;
  const ac::GtmAircraft aircraft(c.damage);
  const ac::TrimResult t = ac::TrimLevelFlight(aircraft, c.trim);
  if (t.summary.status != ac::TrimSummary::Status::kConverged &&
      t.summary.status != ac::TrimSummary::Status::kControlLimitExceeded) {
    std::cerr << "safetune sim aircraft modes: " << t.summary.BriefReport() << "\n";
    return 1;
  }
  const ac::ModeSet m = ac::ExtractModes(ac::Linearize(aircraft, t));
  const nlohmann::json j = ac::ModesToJson(m);
  if (c.args->Has("json")) {
    nlohmann::json out = j;
    out["trim_status"] = ac::ToString(t.summary.status);
    std::cout << out.dump(2) << "\n";
  } else {
    std::cout << t.summary.BriefReport() << "\n" << j.dump() << "\n";
  }
  return 0;
}

int RunSimAircraftRun(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"keas", "K", "80", "equivalent airspeed of the initial trim, kt"},
      {"alt", "FT", "800", "altitude of the initial trim, ft"},
      {"damage", "JSON", "", "damage vector (JSON or @FILE); default: intact"},
      {"onset", "S", "0", "damage onset time, s"},
      {"controls", "FILE|hold", "hold", "command schedule (CSV or JSON) or hold the trim"},
      {"seconds", "S", "10", "simulated time, s"},
      {"json", "", "", "print JSON"}};
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune sim aircraft run: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune sim aircraft run [FLAGS]\n\n" << FlagHelp(kFlags);
    return 0;
  }
  ac::RunOptions o;
  ac::DamageVector damage;
  std::optional<double> v;
  for (auto [flag, field] : {std::pair<const char*, double*>{"keas", &o.keas},
                             {"alt", &o.altitude_ft},
                             {"onset", &o.damage_onset_s},
                             {"seconds", &o.seconds}}) {
    if (!(v = args->GetDouble(flag, &why))) {
      std::cerr << "safetune sim aircraft run: " << why << "\n";
      return 2;
    }
    *field = *v;
  }
  if (!ParseDamageFlag(*args, "damage", &damage, &why) || !o.IsValid(&why)) {
    std::cerr << "safetune sim aircraft run: " << why << "\n";
    return 2;
  }
  std::optional<ac::ControlSchedule> schedule;
  if (args->Get("controls") != "hold") {
    std::string text;
    if (!ReadTextFile(args->Get("controls"), &text, &why) ||
        !(schedule = ac::ParseControlSchedule(text, &why))) {
      std::cerr << "safetune sim aircraft run: " << why << "\n";
      return 2;
    }
  }
  const ac::RunHistory h = ac::RunOpenLoop(o, damage, schedule ? &*schedule : nullptr);
  if (args->Has("json")) {
    std::cout << ac::RunHistoryToJson(h).dump() << "\n";
  } else {
    std::cout << (h.ok ? "ok" : "stopped: " + h.message) << ", " << h.time_s.size()
              << " samples every " << h.step_s << " s\n";
    if (!h.observations.empty()) {
      for (std::size_t i = 0; i < h.names.size(); ++i) {
        std::cout << "  " << h.names[i] << " = " << h.observations.back()[i] << "\n";
      }
    }
  }
  return h.ok ? 0 : 1;
}

}  // namespace safetune::cli
