// JSON renderings and open-loop runs behind `safetune sim aircraft trim|modes|run`, kept here so
// the CLI (and later the HTTP layer) only parses flags and prints.
//
//   TrimResult t = TrimLevelFlight(GtmAircraft(damage), opt);
//   std::cout << TrimToJson(t, opt).dump(2);          // {"alpha_deg": 4.75, ...}
//   std::cout << ModesToJson(ExtractModes(Linearize(aircraft, t))).dump(2);
//
//   std::optional<ControlSchedule> s = ParseControlSchedule(file_text, &why);
//   RunHistory h = RunOpenLoop(run_options, damage, s ? &*s : nullptr);   // nullptr = hold trim
//   std::cout << RunHistoryToJson(h).dump();
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "models/aircraft/damage.h"
#include "models/aircraft/modes.h"
#include "models/aircraft/trim.h"

namespace safetune::aircraft {

// Non-finite numbers are written as null (never as NaN).
nlohmann::json TrimToJson(const TrimResult& trim, const TrimOptions& options);
nlohmann::json ModesToJson(const ModeSet& modes);

// Piecewise-constant commands: row k holds from times_s[k] until the next row. Before the first
// row, and for any command a row leaves out (NaN), the trim value holds.
struct ControlSchedule {
  std::vector<double> times_s;        // strictly increasing, >= 0
  std::vector<GtmControls> controls;  // elevator, aileron, rudder (deg), throttle (%); NaN = trim
};
// Accepts CSV with a header naming some of t_s, elevator_deg, aileron_deg, rudder_deg,
// throttle_pct (t_s required), or a JSON array of objects with the same keys. Errors say which
// line or element is wrong.
std::optional<ControlSchedule> ParseControlSchedule(const std::string& text, std::string* why);

struct RunOptions {
  double keas = 80.0;
  double altitude_ft = 800.0;
  double seconds = 10.0;        // (0, 600]
  double damage_onset_s = 0.0;  // >= 0
  bool IsValid(std::string* why) const;
};

struct RunHistory {
  bool ok = false;
  std::string message;  // why the run stopped or failed
  double step_s = 0.0;
  std::vector<double> time_s;
  std::vector<std::string> names;                 // observation names (GtmPlant)
  std::vector<std::vector<double>> observations;  // one row per time
  std::vector<GtmControls> commands;              // command held over the step that ends at time_s
  std::vector<double> safety_distance;            // safety-sphere distance at each time
};

// Starts at the nominal level trim, switches the damage on at damage_onset_s, and integrates
// with the schedule (or the trim commands when schedule is nullptr). Stops early if the state
// stops being finite.
RunHistory RunOpenLoop(const RunOptions& options, const DamageVector& damage,
                       const ControlSchedule* schedule);
nlohmann::json RunHistoryToJson(const RunHistory& history);

}  // namespace safetune::aircraft
