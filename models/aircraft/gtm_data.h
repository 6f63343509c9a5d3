// The NASA Generic Transport Model (GTM T2) data the aircraft simulator is built from.
//
// Attribution. Every number in this header and in gtm_data.cc comes from NASA's public
// GTM_DesignSim (designation LAR-17625-1, released under the NASA Open Source Agreement 1.3):
// mass and geometry from `gtm_design/config/AC_baseparams_T2.m`, thrust and ram drag from
// `AC_calcparams_T2.m` and `gtm_design.mdl`, damage mass properties from `DamageModels_T2.m`, and
// the aerodynamic tables are the project's compact reduction (docs: aircraft-gtm.md, appendix) of
// NASA's "Polynomial Fit Aero database (unlimited distribution), Version 0.2 with damage"
// (`T2_polynomial_aerodatabase.mat`). The project does not ship NASA's files or code; it
// hard-codes about 600 numbers of the reduced model with this attribution.
//
// Units are ft, slug, lbf, seconds; the Aircraft Reference System (ARS) has x forward, y right,
// z down. Angles in the tables are degrees; derivatives are per radian or per unit rate-hat
// (p-hat = p b / 2V, q-hat = q cbar / 2V, r-hat = r b / 2V).
//
// This header is plain data plus the piecewise-linear lookup used everywhere in the model:
//
//   const AlphaIndex ia = AlphaIndex::OnGrid(kAlphaB, kNumAlphaB, alpha_deg);   // clamps
//   double cx0 = ia.Interp(&kTableB1[0][1], 7);                                  // column 1
#pragma once

#include <Eigen/Core>

namespace safetune::aircraft::gtm {

// ---- Geometry and mass (section 2.1.1) ----
inline constexpr double kWingArea = 5.9018;  // S, ft^2
inline constexpr double kChord = 0.9153;     // mean aerodynamic chord, ft
inline constexpr double kSpan = 6.8488;      // b, ft
inline constexpr double kWeight = 57.75;     // gross weight W0, lbf (full fuel)
inline constexpr double kGravity = 32.174;   // ft/s^2; m = W / g = 1.7949 slug
inline constexpr double kIxx = 1.221, kIyy = 4.655, kIzz = 5.587;  // slug ft^2, full-fuel CG
inline constexpr double kIxz = 0.274, kIxy = 0.006, kIyz = 0.0;
inline constexpr double kKnotToFps = 1.689;         // NASA's kt -> ft/s factor (pqrhat block)
inline constexpr double kRhoSeaLevel = 0.0023769;   // slug/ft^3
inline constexpr double kRamDragPerEngine = 0.010;  // ram drag = 0.010 qbar S per engine

// Points in the ARS, ft.
Eigen::Vector3d NominalCg();            // 21.99 % MAC: (-4.7475, -0.0118, -0.9761)
Eigen::Vector3d AeroReferencePoint();   // 25 % MAC:    (-4.7750, 0, -0.9401)
Eigen::Vector3d LeftEnginePosition();   // (-4.3253, -1.1833, -0.6425)
Eigen::Vector3d RightEnginePosition();  // (-4.3253, +1.1833, -0.6425)

// ---- Controls (section 2.1.1; degrees) ----
inline constexpr double kElevatorMinDeg = -30.0, kElevatorMaxDeg = 20.0;
inline constexpr double kAileronMaxDeg = 20.0;  // symmetric
inline constexpr double kRudderMaxDeg = 30.0;   // symmetric
inline constexpr double kActuatorBandwidthHz = 5.0;
inline constexpr double kActuatorRateLimitDegS = 300.0;
// Engine spool ("Throttle Lag"): (-0.1474 s + 0.7314) / (s^2 + 1.336 s + 0.7314).
inline constexpr double kEngineLagOmega2 = 0.7314;
inline constexpr double kEngineLagTwoZetaOmega = 1.336;
inline constexpr double kEngineLagZeroCoef = 0.1474;

// ---- Thrust per engine versus throttle percent (`thrust_model`) ----
inline constexpr int kNumThrust = 16;
extern const double kThrottlePct[kNumThrust];
extern const double kThrustLbf[kNumThrust];
// Thrust of one engine (lbf) at a throttle setting (%), clamped to [0, 100].
double ThrustPerEngine(double throttle_pct);
// Inverse of ThrustPerEngine on [kThrustLbf[0], kThrustLbf[last]]; values outside are clamped.
double ThrottleForThrust(double thrust_lbf);

// ---- Aero tables (appendix) ----
inline constexpr int kNumAlphaB = 13;     // B1..B3 grid: -5, -2, 0, 2, ..., 20 deg
inline constexpr int kNumAlphaD = 11;     // D1..D6 grid: -5, -2, 0, 2, ..., 16 deg
inline constexpr int kNumElevatorB4 = 6;  // -30 .. 20 deg
inline constexpr int kNumAileronB5 = 7;   // -30 .. 30 deg
extern const double kAlphaB[kNumAlphaB];
extern const double kAlphaD[kNumAlphaD];
extern const double kTableB1[kNumAlphaB][7];  // alpha, CX0, CZ0, Cm0, CXq, CZq, Cmq
extern const double kTableB2[kNumAlphaB]
                            [10];  // alpha, CYb, Clb, Cnb, CYdr, Cldr, Cndr, Clda, Cnda, CYda
extern const double kTableB3[kNumAlphaB][7];      // alpha, CYp, Clp, Cnp, CYr, Clr, Cnr
extern const double kTableB4[kNumElevatorB4][4];  // deflection, dCX, dCZ, dCm
extern const double kTableB5[kNumAileronB5][7];   // deflection, dCX dCY dCZ dCl dCm dCn

// One row of a damage table (D1..D6): increments for the whole measured damage case.
struct DamageRow {
  double alpha_deg;
  double dc[6];       // [CX CY CZ Cl Cm Cn] increments at beta = 0
  double dc_beta[3];  // [CYbeta Clbeta Cnbeta] increments, per rad
  double scale[6]
              [3];   // multiplier on the baseline derivative of coefficient i w.r.t. rate j (p q r)
  double inc[6][3];  // additive increment of that derivative, per unit rate-hat
};
struct DamageTable {
  DamageRow rows[kNumAlphaD];
};
// NASA's six measured cases, in NASA's order.
enum class NasaCase {
  kRudderOff = 0,
  kVerticalTailOff,
  kLeftOutboardFlapOff,
  kLeftWingTipOff,
  kLeftElevatorOff,
  kLeftStabilizerOff
};
extern const DamageTable kDamageTables[6];

// Mass-property deltas of the six cases (DamageModels_T2.m; ARS; the .m file's signs).
struct MassDelta {
  double weight_lbf;
  double cg_in[3];                      // x, y, z in inches
  double ixx, iyy, izz, ixz, iyz, ixy;  // slug ft^2
};
extern const MassDelta kMassDeltas[6];

// Strip-theory shape functions k(eta) for wing-tip loss, normalised to 1 at eta = 0.25.
inline constexpr int kNumEta = 9;
extern const double kEtaGrid[kNumEta];
extern const double kEtaLift[kNumEta], kEtaRoll[kNumEta], kEtaRollDamping[kNumEta],
    kEtaMass[kNumEta], kEtaInertia[kNumEta];
// Piecewise-linear interpolation of y(x) on an increasing grid, clamped at the ends.
double Interp1(const double* x, const double* y, int n, double xq);

// A located segment of an increasing grid: value = y[i] + f (y[i+1] - y[i]). Computing it once
// per evaluation lets all columns of a table share the search.
struct AlphaIndex {
  int i = 0;
  double f = 0.0;
  static AlphaIndex OnGrid(const double* grid, int n, double x);
  // Interpolates column values laid out with `stride` doubles between consecutive rows.
  double Interp(const double* first, int stride) const {
    return first[i * stride] + f * (first[(i + 1) * stride] - first[i * stride]);
  }
};

}  // namespace safetune::aircraft::gtm
