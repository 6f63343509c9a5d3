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
  std::optional<CommandLine> cl;
  ac::DamageVector damage;
  ac::TrimOptions trim;
  bool json = false;
};

// Parses the flags shared by trim and modes; returns an exit code (>= 0) when done already.
int ParseCommon(const std::string& name, const std::vector<std::string>& argv,
                const std::vector<FlagSpec>& flags, Common* c) {
  c->cl.emplace("sim aircraft " + name, "usage: safetune sim aircraft " + name + " [FLAGS]\n\n",
                flags);
  if (const std::optional<int> exit =
          c->cl->Parse(argv, {BindDouble("keas", &c->trim.keas),
                              BindDouble("alt", &c->trim.altitude_ft), BindBool("json", &c->json)}))
    return *exit;
  std::string why;
  if (!ParseDamageFlag(c->cl->args(), "damage", &c->damage, &why) || !c->trim.IsValid(&why)) {
    return c->cl->UsageError(why);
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
  if (c.json) {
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
  if (c.json) {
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
  ac::RunOptions o;
  std::string controls;
  bool json = false;
  CommandLine cl("sim aircraft run", "usage: safetune sim aircraft run [FLAGS]\n\n", kFlags);
  if (const std::optional<int> exit =
          cl.Parse(argv, {BindDouble("keas", &o.keas), BindDouble("alt", &o.altitude_ft),
                          BindDouble("onset", &o.damage_onset_s), BindDouble("seconds", &o.seconds),
                          BindString("controls", &controls), BindBool("json", &json)}))
    return *exit;
  ac::DamageVector damage;
  std::string why;
  if (!ParseDamageFlag(cl.args(), "damage", &damage, &why) || !o.IsValid(&why)) {
    return cl.UsageError(why);
  }
  std::optional<ac::ControlSchedule> schedule;
  if (controls != "hold") {
    std::string text;
    if (!ReadTextFile(controls, &text, &why) ||
        !(schedule = ac::ParseControlSchedule(text, &why))) {
      return cl.UsageError(why);
    }
  }
  const ac::RunHistory h = ac::RunOpenLoop(o, damage, schedule ? &*schedule : nullptr);
  if (json) {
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
