#include "models/aircraft/damage.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <sstream>

#include "models/aircraft/gtm_data.h"

namespace safetune::aircraft {

namespace {

constexpr const char* kSurfaceNames[kNumSurfaces] = {"aileron_left", "aileron_right",
                                                     "elevator_left", "elevator_right", "rudder"};

bool InRange(double x, double lo, double hi) { return std::isfinite(x) && x >= lo && x <= hi; }

std::string Num(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

// Adds `scale` times NASA case `c` to *m, mirrored for the right side.
void AddMassDelta(gtm::NasaCase c, double scale_mass_cg, double scale_inertia, Side side,
                  MassProperties* m) {
  const gtm::MassDelta& d = gtm::kMassDeltas[static_cast<int>(c)];
  const double mirror = side == Side::kRight ? -1.0 : 1.0;
  m->weight_lbf += scale_mass_cg * d.weight_lbf;
  m->cg_ft.x() += scale_mass_cg * d.cg_in[0] / 12.0;
  m->cg_ft.y() += scale_mass_cg * mirror * d.cg_in[1] / 12.0;
  m->cg_ft.z() += scale_mass_cg * d.cg_in[2] / 12.0;
  m->ixx += scale_inertia * d.ixx;
  m->iyy += scale_inertia * d.iyy;
  m->izz += scale_inertia * d.izz;
  m->ixz += scale_inertia * d.ixz;
  m->iyz += scale_inertia * mirror * d.iyz;
  m->ixy += scale_inertia * mirror * d.ixy;
}

double Uniform01(std::mt19937_64* rng) {
  // 53 random bits -> [0, 1); independent of the standard library's distributions.
  return static_cast<double>((*rng)() >> 11) * (1.0 / 9007199254740992.0);
}
double Uniform(std::mt19937_64* rng, double lo, double hi) {
  return lo + (hi - lo) * Uniform01(rng);
}

}  // namespace

std::string ToString(Side side) { return side == Side::kLeft ? "left" : "right"; }
bool FromString(const std::string& s, Side* side) {
  if (s == "left")
    *side = Side::kLeft;
  else if (s == "right")
    *side = Side::kRight;
  else
    return false;
  return true;
}

std::string ToString(JamMode m) {
  switch (m) {
    case JamMode::kNone: return "none";
    case JamMode::kAtValue: return "at_value";
    case JamMode::kAtOnset: return "at_onset";
  }
  return "unknown";
}
bool FromString(const std::string& s, JamMode* mode) {
  for (JamMode m : {JamMode::kNone, JamMode::kAtValue, JamMode::kAtOnset}) {
    if (ToString(m) == s) {
      *mode = m;
      return true;
    }
  }
  return false;
}

std::string ToString(Surface s) { return kSurfaceNames[static_cast<int>(s)]; }
bool FromString(const std::string& s, Surface* surface) {
  for (int i = 0; i < kNumSurfaces; ++i) {
    if (s == kSurfaceNames[i]) {
      *surface = static_cast<Surface>(i);
      return true;
    }
  }
  return false;
}

bool DamageVector::IsValid(std::string* why) const {
  if (!InRange(wing_tip_fraction, 0.0, 0.30)) {
    *why = "wing_tip.fraction must be in [0, 0.30], got " + Num(wing_tip_fraction);
    return false;
  }
  if (!InRange(vertical_tail_fraction, 0.0, 1.0)) {
    *why = "vertical_tail.fraction must be in [0, 1], got " + Num(vertical_tail_fraction);
    return false;
  }
  if (!InRange(stabilizer_fraction, 0.0, 1.0)) {
    *why = "stabilizer.fraction must be in [0, 1], got " + Num(stabilizer_fraction);
    return false;
  }
  for (int i = 0; i < kNumSurfaces; ++i) {
    const SurfaceFault& f = surfaces[i];
    if (!InRange(f.effectiveness, 0.0, 1.0)) {
      *why = std::string("surfaces.") + kSurfaceNames[i] +
             ".effectiveness must be in [0, 1], got " + Num(f.effectiveness);
      return false;
    }
    if (f.jam == JamMode::kAtValue && !InRange(f.jam_deg, -90.0, 90.0)) {
      *why = std::string("surfaces.") + kSurfaceNames[i] +
             ".jam_deg must be a finite angle within +-90 deg, got " + Num(f.jam_deg);
      return false;
    }
  }
  if (!InRange(thrust_left, 0.0, 1.0)) {
    *why = "engines.left must be in [0, 1], got " + Num(thrust_left);
    return false;
  }
  if (!InRange(thrust_right, 0.0, 1.0)) {
    *why = "engines.right must be in [0, 1], got " + Num(thrust_right);
    return false;
  }
  return true;
}

bool DamageVector::IsNominal() const {
  if (wing_tip_fraction != 0.0 || vertical_tail_fraction != 0.0 || stabilizer_fraction != 0.0)
    return false;
  for (const SurfaceFault& f : surfaces) {
    if (f.effectiveness != 1.0 || f.jam != JamMode::kNone) return false;
  }
  return thrust_left == 1.0 && thrust_right == 1.0 && !rudder_off && !outboard_flap_off &&
         !elevator_off;
}

Eigen::Matrix3d MassProperties::InertiaTensor() const {
  Eigen::Matrix3d j;
  j << ixx, -ixy, -ixz,  //
      -ixy, iyy, -iyz,   //
      -ixz, -iyz, izz;
  return j;
}

MassProperties NominalMassProperties() {
  MassProperties m;
  m.weight_lbf = gtm::kWeight;
  m.mass_slug = gtm::kWeight / gtm::kGravity;
  m.cg_ft = gtm::NominalCg();
  m.ixx = gtm::kIxx;
  m.iyy = gtm::kIyy;
  m.izz = gtm::kIzz;
  m.ixz = gtm::kIxz;
  m.iyz = gtm::kIyz;
  m.ixy = gtm::kIxy;
  return m;
}

MassProperties ComputeMassProperties(const DamageVector& d) {
  MassProperties m = NominalMassProperties();
  if (d.wing_tip_fraction > 0.0) {
    const double eta = d.wing_tip_fraction;
    AddMassDelta(gtm::NasaCase::kLeftWingTipOff,
                 gtm::Interp1(gtm::kEtaGrid, gtm::kEtaMass, gtm::kNumEta, eta),
                 gtm::Interp1(gtm::kEtaGrid, gtm::kEtaInertia, gtm::kNumEta, eta), d.wing_tip_side,
                 &m);
  }
  if (d.vertical_tail_fraction > 0.0) {
    AddMassDelta(gtm::NasaCase::kVerticalTailOff, d.vertical_tail_fraction,
                 d.vertical_tail_fraction, Side::kLeft, &m);
  }
  if (d.stabilizer_fraction > 0.0) {
    AddMassDelta(gtm::NasaCase::kLeftStabilizerOff, d.stabilizer_fraction, d.stabilizer_fraction,
                 d.stabilizer_side, &m);
  }
  if (d.rudder_off) AddMassDelta(gtm::NasaCase::kRudderOff, 1.0, 1.0, Side::kLeft, &m);
  if (d.outboard_flap_off) {
    AddMassDelta(gtm::NasaCase::kLeftOutboardFlapOff, 1.0, 1.0, *d.outboard_flap_off, &m);
  }
  if (d.elevator_off) {
    AddMassDelta(gtm::NasaCase::kLeftElevatorOff, 1.0, 1.0, *d.elevator_off, &m);
  }
  m.mass_slug = m.weight_lbf / gtm::kGravity;
  return m;
}

std::array<double, kNumSurfaces> EffectiveSurfaceGains(const DamageVector& d) {
  std::array<double, kNumSurfaces> e{};
  for (int i = 0; i < kNumSurfaces; ++i) e[i] = d.surfaces[i].effectiveness;
  auto at = [&e](Surface s) -> double& { return e[static_cast<int>(s)]; };
  if (d.wing_tip_fraction > 0.0) {
    const double keep = 1.0 - std::min(d.wing_tip_fraction / 0.25, 1.0);
    at(d.wing_tip_side == Side::kLeft ? Surface::kAileronLeft : Surface::kAileronRight) *= keep;
  }
  at(Surface::kRudder) *= 1.0 - d.vertical_tail_fraction;
  if (d.rudder_off) at(Surface::kRudder) = 0.0;
  if (d.stabilizer_fraction > 0.0) {
    at(d.stabilizer_side == Side::kLeft ? Surface::kElevatorLeft : Surface::kElevatorRight) *=
        1.0 - d.stabilizer_fraction;
  }
  if (d.elevator_off) {
    at(*d.elevator_off == Side::kLeft ? Surface::kElevatorLeft : Surface::kElevatorRight) = 0.0;
  }
  return e;
}

// ---- sampler ----

bool DamageSampler::Options::IsValid(std::string* why) const {
  struct P {
    const char* name;
    double v;
  };
  for (const P& p : {P{"wing_tip_probability", wing_tip_probability},
                     P{"vertical_tail_probability", vertical_tail_probability},
                     P{"stabilizer_probability", stabilizer_probability},
                     P{"surface_fault_probability", surface_fault_probability},
                     P{"engine_probability", engine_probability}}) {
    if (!InRange(p.v, 0.0, 1.0)) {
      *why = std::string(p.name) + " must be in [0, 1], got " + Num(p.v);
      return false;
    }
  }
  auto range = [why](const char* name, double lo, double hi, double max_allowed) {
    if (!InRange(lo, 0.0, max_allowed) || !InRange(hi, 0.0, max_allowed) || lo > hi) {
      *why = std::string(name) + " range must satisfy 0 <= min <= max <= " + Num(max_allowed) +
             ", got [" + Num(lo) + ", " + Num(hi) + "]";
      return false;
    }
    return true;
  };
  if (!range("wing_tip", wing_tip_min, wing_tip_max, 0.30)) return false;
  if (!range("vertical_tail", vertical_tail_min, vertical_tail_max, 1.0)) return false;
  if (!range("stabilizer", stabilizer_min, stabilizer_max, 1.0)) return false;
  if (!InRange(effectiveness_min, 0.0, 1.0)) {
    *why = "effectiveness_min must be in [0, 1], got " + Num(effectiveness_min);
    return false;
  }
  if (!InRange(jam_max_deg, 0.0, 30.0)) {
    *why = "jam_max_deg must be in [0, 30], got " + Num(jam_max_deg);
    return false;
  }
  if (!InRange(engine_thrust_max, 0.0, 1.0)) {
    *why = "engine_thrust_max must be in [0, 1], got " + Num(engine_thrust_max);
    return false;
  }
  if (require_damage && wing_tip_probability + vertical_tail_probability + stabilizer_probability +
                                surface_fault_probability + engine_probability <=
                            0.0) {
    *why = "require_damage needs at least one damage probability > 0";
    return false;
  }
  return true;
}

DamageSampler::DamageSampler(const Options& options) : options_(options) {}

DamageVector DamageSampler::Sample(std::mt19937_64* rng) const {
  const Options& o = options_;
  for (;;) {
    DamageVector d;
    // Every draw is consumed in a fixed order so that a seed always maps to the same vector.
    const double u_wing = Uniform01(rng), u_tail = Uniform01(rng), u_stab = Uniform01(rng),
                 u_surf = Uniform01(rng), u_eng = Uniform01(rng);
    if (u_wing < o.wing_tip_probability) {
      d.wing_tip_fraction = Uniform(rng, o.wing_tip_min, o.wing_tip_max);
      d.wing_tip_side = Uniform01(rng) < 0.5 ? Side::kLeft : Side::kRight;
    }
    if (u_tail < o.vertical_tail_probability) {
      d.vertical_tail_fraction = Uniform(rng, o.vertical_tail_min, o.vertical_tail_max);
    }
    if (u_stab < o.stabilizer_probability) {
      d.stabilizer_fraction = Uniform(rng, o.stabilizer_min, o.stabilizer_max);
      d.stabilizer_side = Uniform01(rng) < 0.5 ? Side::kLeft : Side::kRight;
    }
    if (u_surf < o.surface_fault_probability) {
      const int s = std::min(kNumSurfaces - 1, static_cast<int>(Uniform01(rng) * kNumSurfaces));
      SurfaceFault& f = d.surfaces[s];
      if (Uniform01(rng) < 0.5) {
        f.effectiveness = Uniform(rng, o.effectiveness_min, 1.0);
      } else {
        f.jam = JamMode::kAtValue;
        f.jam_deg = Uniform(rng, -o.jam_max_deg, o.jam_max_deg);
      }
    }
    if (u_eng < o.engine_probability) {
      const double tau = Uniform(rng, 0.0, o.engine_thrust_max);
      if (Uniform01(rng) < 0.5)
        d.thrust_left = tau;
      else
        d.thrust_right = tau;
    }
    if (!o.require_damage || !d.IsNominal()) return d;
  }
}

// ---- JSON ----

namespace {

using nlohmann::json;

bool Fail(FieldError* e, const std::string& field, const std::string& msg,
          FieldError::Kind kind = FieldError::Kind::kMalformed) {
  e->field = field;
  e->message = msg;
  e->kind = kind;
  return false;
}

// Rejects members not in `allowed`.
bool OnlyMembers(const json& j, const std::string& path, std::initializer_list<const char*> allowed,
                 FieldError* e) {
  if (!j.is_object()) return Fail(e, path, "must be an object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || it.key() == a;
    if (!ok) return Fail(e, path + "." + it.key(), "unknown member");
  }
  return true;
}

bool ReadNumber(const json& j, const std::string& path, double* out, FieldError* e) {
  if (!j.is_number()) return Fail(e, path, "must be a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) return Fail(e, path, "must be finite", FieldError::Kind::kInvalidValue);
  *out = v;
  return true;
}

bool ReadSide(const json& j, const std::string& path, Side* out, FieldError* e) {
  if (!j.is_string() || !FromString(j.get<std::string>(), out)) {
    return Fail(e, path, "must be \"left\" or \"right\"");
  }
  return true;
}

bool ReadFractionAndSide(const json& j, const std::string& path, double* fraction, Side* side,
                         bool with_side, FieldError* e) {
  if (with_side) {
    if (!OnlyMembers(j, path, {"fraction", "side"}, e)) return false;
  } else if (!OnlyMembers(j, path, {"fraction"}, e)) {
    return false;
  }
  if (!j.contains("fraction")) return Fail(e, path + ".fraction", "is required");
  if (!ReadNumber(j.at("fraction"), path + ".fraction", fraction, e)) return false;
  if (with_side && j.contains("side") && !ReadSide(j.at("side"), path + ".side", side, e))
    return false;
  return true;
}

}  // namespace

std::optional<DamageVector> DamageFromJson(const json& j, FieldError* error,
                                           const std::string& path) {
  DamageVector d;
  if (j.is_null()) return d;
  if (!OnlyMembers(j, path,
                   {"wing_tip", "vertical_tail", "stabilizer", "surfaces", "engines", "rudder_off",
                    "outboard_flap_off", "elevator_off"},
                   error)) {
    return std::nullopt;
  }
  if (j.contains("wing_tip") &&
      !ReadFractionAndSide(j.at("wing_tip"), path + ".wing_tip", &d.wing_tip_fraction,
                           &d.wing_tip_side, true, error)) {
    return std::nullopt;
  }
  Side unused = Side::kLeft;
  if (j.contains("vertical_tail") &&
      !ReadFractionAndSide(j.at("vertical_tail"), path + ".vertical_tail",
                           &d.vertical_tail_fraction, &unused, false, error)) {
    return std::nullopt;
  }
  if (j.contains("stabilizer") &&
      !ReadFractionAndSide(j.at("stabilizer"), path + ".stabilizer", &d.stabilizer_fraction,
                           &d.stabilizer_side, true, error)) {
    return std::nullopt;
  }
  if (j.contains("surfaces")) {
    const json& s = j.at("surfaces");
    const std::string sp = path + ".surfaces";
    if (!OnlyMembers(s, sp,
                     {"aileron_left", "aileron_right", "elevator_left", "elevator_right", "rudder"},
                     error)) {
      return std::nullopt;
    }
    for (auto it = s.begin(); it != s.end(); ++it) {
      Surface surface = Surface::kRudder;
      FromString(it.key(), &surface);
      SurfaceFault& f = d.fault(surface);
      const std::string fp = sp + "." + it.key();
      if (!OnlyMembers(it.value(), fp, {"effectiveness", "jam", "jam_deg"}, error))
        return std::nullopt;
      const json& fj = it.value();
      if (fj.contains("effectiveness") &&
          !ReadNumber(fj.at("effectiveness"), fp + ".effectiveness", &f.effectiveness, error)) {
        return std::nullopt;
      }
      if (fj.contains("jam") && fj.contains("jam_deg")) {
        Fail(error, fp + ".jam", "give either jam (\"onset\") or jam_deg, not both");
        return std::nullopt;
      }
      if (fj.contains("jam")) {
        if (!fj.at("jam").is_string() || fj.at("jam").get<std::string>() != "onset") {
          Fail(error, fp + ".jam", "must be \"onset\" (use jam_deg for a fixed angle)");
          return std::nullopt;
        }
        f.jam = JamMode::kAtOnset;
      }
      if (fj.contains("jam_deg")) {
        if (!ReadNumber(fj.at("jam_deg"), fp + ".jam_deg", &f.jam_deg, error)) return std::nullopt;
        f.jam = JamMode::kAtValue;
      }
    }
  }
  if (j.contains("engines")) {
    const json& e = j.at("engines");
    const std::string ep = path + ".engines";
    if (!OnlyMembers(e, ep, {"left", "right"}, error)) return std::nullopt;
    if (e.contains("left") && !ReadNumber(e.at("left"), ep + ".left", &d.thrust_left, error))
      return std::nullopt;
    if (e.contains("right") && !ReadNumber(e.at("right"), ep + ".right", &d.thrust_right, error))
      return std::nullopt;
  }
  if (j.contains("rudder_off")) {
    if (!j.at("rudder_off").is_boolean()) {
      Fail(error, path + ".rudder_off", "must be a boolean");
      return std::nullopt;
    }
    d.rudder_off = j.at("rudder_off").get<bool>();
  }
  for (const char* name : {"outboard_flap_off", "elevator_off"}) {
    if (!j.contains(name) || j.at(name).is_null()) continue;
    Side side = Side::kLeft;
    if (!ReadSide(j.at(name), path + "." + name, &side, error)) return std::nullopt;
    (std::string(name) == "elevator_off" ? d.elevator_off : d.outboard_flap_off) = side;
  }
  std::string why;
  if (!d.IsValid(&why)) {
    // IsValid's message starts with the member path below `path`.
    const std::size_t space = why.find(' ');
    Fail(error, path + "." + why.substr(0, space), why.substr(space + 1),
         FieldError::Kind::kInvalidValue);
    return std::nullopt;
  }
  return d;
}

json DamageToJson(const DamageVector& d) {
  json j = json::object();
  if (d.wing_tip_fraction > 0.0) {
    j["wing_tip"] = {{"fraction", d.wing_tip_fraction}, {"side", ToString(d.wing_tip_side)}};
  }
  if (d.vertical_tail_fraction > 0.0) {
    j["vertical_tail"] = {{"fraction", d.vertical_tail_fraction}};
  }
  if (d.stabilizer_fraction > 0.0) {
    j["stabilizer"] = {{"fraction", d.stabilizer_fraction}, {"side", ToString(d.stabilizer_side)}};
  }
  json surfaces = json::object();
  for (int i = 0; i < kNumSurfaces; ++i) {
    const SurfaceFault& f = d.surfaces[i];
    if (f.effectiveness == 1.0 && f.jam == JamMode::kNone) continue;
    json fj = {{"effectiveness", f.effectiveness}};
    if (f.jam == JamMode::kAtOnset) fj["jam"] = "onset";
    if (f.jam == JamMode::kAtValue) fj["jam_deg"] = f.jam_deg;
    surfaces[kSurfaceNames[i]] = fj;
  }
  if (!surfaces.empty()) j["surfaces"] = surfaces;
  if (d.thrust_left != 1.0 || d.thrust_right != 1.0) {
    j["engines"] = {{"left", d.thrust_left}, {"right", d.thrust_right}};
  }
  if (d.rudder_off) j["rudder_off"] = true;
  if (d.outboard_flap_off) j["outboard_flap_off"] = ToString(*d.outboard_flap_off);
  if (d.elevator_off) j["elevator_off"] = ToString(*d.elevator_off);
  return j;
}

}  // namespace safetune::aircraft
