#include "models/aircraft/sim_json.h"

#include <cmath>
#include <limits>
#include <sstream>

#include "models/aircraft/plant.h"

namespace safetune::aircraft {

namespace {

using nlohmann::json;

json Num(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

json Oscillatory(const OscillatoryMode& m) {
  if (!m.present) return nullptr;
  return {{"freq_hz", Num(m.freq_hz)},
          {"damping", Num(m.damping)},
          {"eig", {Num(m.eigenvalue.real()), Num(m.eigenvalue.imag())}}};
}

json Real(const RealMode& m) {
  if (!m.present) return nullptr;
  return {{"eig", Num(m.eigenvalue)}};
}

constexpr const char* kControlKeys[4] = {"elevator_deg", "aileron_deg", "rudder_deg",
                                         "throttle_pct"};

bool ParseNumber(const std::string& cell, double* out) {
  std::size_t used = 0;
  try {
    *out = std::stod(cell, &used);
  } catch (const std::exception&) {
    return false;
  }
  while (used < cell.size() && std::isspace(static_cast<unsigned char>(cell[used]))) ++used;
  return used == cell.size() && std::isfinite(*out);
}

std::string Trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

bool AddRow(ControlSchedule* s, double t, const GtmControls& u, const std::string& where,
            std::string* why) {
  if (t < 0.0 || (!s->times_s.empty() && t <= s->times_s.back())) {
    *why = where + ": t_s must be >= 0 and strictly increasing";
    return false;
  }
  s->times_s.push_back(t);
  s->controls.push_back(u);
  return true;
}

}  // namespace

json TrimToJson(const TrimResult& t, const TrimOptions& o) {
  return {{"status", ToString(t.summary.status)},
          {"message", t.summary.message},
          {"keas", Num(o.keas)},
          {"altitude_ft", Num(o.altitude_ft)},
          {"tas_fps", Num(t.tas_fps)},
          {"alpha_deg", Num(t.alpha_deg)},
          {"beta_deg", Num(t.beta_deg)},
          {"phi_deg", Num(t.phi_deg)},
          {"theta_deg", Num(t.theta_deg)},
          {"elevator_deg", Num(t.elevator_deg)},
          {"aileron_deg", Num(t.aileron_deg)},
          {"rudder_deg", Num(t.rudder_deg)},
          {"throttle_pct", Num(t.throttle_pct)},
          {"thrust_lbf", Num(t.thrust_lbf)},
          {"thrust_command_lbf", Num(t.thrust_command_lbf)},
          {"bank_free", t.bank_free},
          {"residual_max", Num(t.summary.residual_max)},
          {"state",
           {{"u_fps", Num(t.state[GtmIndex::kU])},
            {"v_fps", Num(t.state[GtmIndex::kV])},
            {"w_fps", Num(t.state[GtmIndex::kW])}}}};
}

json ModesToJson(const ModeSet& m) {
  json eig = json::array();
  for (const std::complex<double>& l : m.eigenvalues) eig.push_back({Num(l.real()), Num(l.imag())});
  json other = json::array();
  for (double r : m.other_real) other.push_back(Num(r));
  for (const std::complex<double>& l : m.other_complex)
    other.push_back({Num(l.real()), Num(l.imag())});
  return {{"short_period", Oscillatory(m.short_period)},
          {"phugoid", Oscillatory(m.phugoid)},
          {"dutch_roll", Oscillatory(m.dutch_roll)},
          {"roll", Real(m.roll)},
          {"spiral", Real(m.spiral)},
          {"other_roots", other},
          {"eigenvalues", eig}};
}

std::optional<ControlSchedule> ParseControlSchedule(const std::string& text, std::string* why) {
  ControlSchedule s;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::string trimmed = Trim(text);
  if (!trimmed.empty() && trimmed[0] == '[') {
    json j = json::parse(trimmed, nullptr, false);
    if (j.is_discarded() || !j.is_array()) {
      *why = "controls: not a JSON array";
      return std::nullopt;
    }
    for (std::size_t i = 0; i < j.size(); ++i) {
      const std::string where = "controls[" + std::to_string(i) + "]";
      const json& row = j[i];
      if (!row.is_object() || !row.contains("t_s") || !row.at("t_s").is_number()) {
        *why = where + ": must be an object with a numeric t_s";
        return std::nullopt;
      }
      GtmControls u = GtmControls::Constant(nan);
      for (auto it = row.begin(); it != row.end(); ++it) {
        if (it.key() == "t_s") continue;
        int k = -1;
        for (int c = 0; c < 4; ++c)
          if (it.key() == kControlKeys[c]) k = c;
        if (k < 0 || !it.value().is_number() || !std::isfinite(it.value().get<double>())) {
          *why = where + "." + it.key() + ": unknown member or not a finite number";
          return std::nullopt;
        }
        u[k] = it.value().get<double>();
      }
      if (!AddRow(&s, row.at("t_s").get<double>(), u, where, why)) return std::nullopt;
    }
    return s;
  }
  std::istringstream in(text);
  std::string line;
  std::vector<int> column;  // -1 = t_s, 0..3 = control
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) cells.push_back(Trim(cell));
    const std::string where = "controls line " + std::to_string(line_no);
    if (column.empty()) {
      bool has_t = false;
      for (const std::string& c : cells) {
        int k = -2;
        if (c == "t_s") k = -1, has_t = true;
        for (int i = 0; i < 4; ++i)
          if (c == kControlKeys[i]) k = i;
        if (k == -2) {
          *why = where + ": unknown column '" + c + "'";
          return std::nullopt;
        }
        column.push_back(k);
      }
      if (!has_t) {
        *why = where + ": the header needs a t_s column";
        return std::nullopt;
      }
      continue;
    }
    if (cells.size() != column.size()) {
      *why = where + ": expected " + std::to_string(column.size()) + " values";
      return std::nullopt;
    }
    GtmControls u = GtmControls::Constant(nan);
    double t = 0.0;
    for (std::size_t i = 0; i < cells.size(); ++i) {
      double v = 0.0;
      if (!ParseNumber(cells[i], &v)) {
        *why = where + ": '" + cells[i] + "' is not a finite number";
        return std::nullopt;
      }
      if (column[i] < 0)
        t = v;
      else
        u[column[i]] = v;
    }
    if (!AddRow(&s, t, u, where, why)) return std::nullopt;
  }
  if (column.empty()) {
    *why = "controls: empty (expected a header line such as t_s,elevator_deg)";
    return std::nullopt;
  }
  return s;
}

bool RunOptions::IsValid(std::string* why) const {
  TrimOptions t;
  t.keas = keas;
  t.altitude_ft = altitude_ft;
  if (!t.IsValid(why)) return false;
  std::ostringstream os;
  if (!(seconds > 0.0 && seconds <= 600.0)) {
    os << "seconds must be in (0, 600], got " << seconds;
  } else if (!(std::isfinite(damage_onset_s) && damage_onset_s >= 0.0)) {
    os << "damage_onset_s must be >= 0, got " << damage_onset_s;
  } else {
    return true;
  }
  *why = os.str();
  return false;
}

RunHistory RunOpenLoop(const RunOptions& options, const DamageVector& damage,
                       const ControlSchedule* schedule) {
  RunHistory h;
  std::string why;
  if (!options.IsValid(&why) || !damage.IsValid(&why)) {
    h.message = why;
    return h;
  }
  GtmPlant::Options po;
  po.keas = options.keas;
  po.altitude_ft = options.altitude_ft;
  po.damage_onset_s = options.damage_onset_s;
  std::unique_ptr<GtmPlant> plant = GtmPlant::Create(po, &why);
  if (plant == nullptr) {
    h.message = why;
    return h;
  }
  PlantStatus s = plant->Reset(PlantDamage{damage});
  if (!s.ok()) {
    h.message = s.message;
    return h;
  }
  h.step_s = plant->step_seconds();
  h.names = plant->observation_names();
  const GtmControls hold = plant->nominal_trim().controls;
  auto record = [&h, &plant](const GtmControls& u) {
    h.time_s.push_back(plant->time_s());
    const Eigen::VectorXd y = plant->Observe();
    h.observations.emplace_back(y.data(), y.data() + y.size());
    h.commands.push_back(u);
    h.safety_distance.push_back(
        plant->safety_sphere().Evaluate(plant->simulation().state()).distance);
  };
  record(hold);
  const int steps = static_cast<int>(std::ceil(options.seconds / h.step_s - 1e-9));
  std::size_t row = 0;
  for (int k = 0; k < steps; ++k) {
    GtmControls u = hold;
    if (schedule != nullptr) {
      const double t = plant->time_s() + 1e-9;
      while (row + 1 < schedule->times_s.size() && schedule->times_s[row + 1] <= t) ++row;
      if (!schedule->times_s.empty() && schedule->times_s[row] <= t) {
        for (int c = 0; c < 4; ++c) {
          if (!std::isnan(schedule->controls[row][c])) u[c] = schedule->controls[row][c];
        }
      }
    }
    s = plant->Step(u);
    if (!s.ok()) {
      h.message = s.message;
      h.ok = false;
      return h;
    }
    record(u);
  }
  h.ok = true;
  return h;
}

json RunHistoryToJson(const RunHistory& h) {
  json series = json::object();
  for (std::size_t c = 0; c < h.names.size(); ++c) {
    json col = json::array();
    for (const std::vector<double>& row : h.observations) col.push_back(Num(row[c]));
    series[h.names[c]] = col;
  }
  json commands = json::object();
  for (int c = 0; c < 4; ++c) {
    json col = json::array();
    for (const GtmControls& u : h.commands) col.push_back(Num(u[c]));
    commands[std::string("cmd_") + kControlKeys[c]] = col;
  }
  json dist = json::array();
  for (double d : h.safety_distance) dist.push_back(Num(d));
  json t = json::array();
  for (double x : h.time_s) t.push_back(Num(x));
  return {{"ok", h.ok},
          {"message", h.message},
          {"step_s", Num(h.step_s)},
          {"time_s", t},
          {"observations", series},
          {"commands", commands},
          {"safety_distance", dist}};
}

}  // namespace safetune::aircraft
