#include "engine/safety/linearized_chance.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

#include "engine/safety/normal.h"

namespace safetune {

const char* ToString(SafeRegionNorm norm) {
  switch (norm) {
    case SafeRegionNorm::kBox: return "box";
    case SafeRegionNorm::kL1: return "l1";
  }
  return "unknown";
}

bool FromString(const std::string& text, SafeRegionNorm* norm) {
  for (SafeRegionNorm v : {SafeRegionNorm::kBox, SafeRegionNorm::kL1}) {
    if (text == ToString(v)) {
      *norm = v;
      return true;
    }
  }
  return false;
}

bool LinearizedChanceSpec::IsValid(int n_u, std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  const Eigen::Index nx = x_t.size();
  if (nx < 1) return fail("x_t must not be empty");
  if (A_bar.rows() != nx || A_bar.cols() != nx) return fail("A_bar must be n_x × n_x");
  if (sigma_A.rows() != nx || sigma_A.cols() != nx) return fail("sigma_A must be n_x × n_x");
  if (B_bar.rows() != nx || B_bar.cols() != n_u) return fail("B_bar must be n_x × n_u");
  if (sigma_B.rows() != nx || sigma_B.cols() != n_u) return fail("sigma_B must be n_x × n_u");
  if (x_ref.size() != nx || radius.size() != nx || epsilon.size() != nx)
    return fail("x_ref, radius and epsilon must have size n_x");
  if (c_bar.size() != 0 && c_bar.size() != nx) return fail("c_bar must be empty or size n_x");
  if (u_center.size() != 0 && (u_center.size() != n_u || !u_center.allFinite()))
    return fail("u_center must be empty or finite of size n_u");
  if (sigma_c.size() != 0 && sigma_c.size() != nx) return fail("sigma_c must be empty or size n_x");
  if (!c_bar.allFinite() || !sigma_c.allFinite()) return fail("c_bar and sigma_c must be finite");
  if (sigma_c.size() != 0 && sigma_c.minCoeff() < 0.0) return fail("sigma_c must be >= 0");
  if (norm != SafeRegionNorm::kBox && norm != SafeRegionNorm::kL1)
    return fail("norm must be box or l1");
  if (!A_bar.allFinite() || !B_bar.allFinite() || !sigma_A.allFinite() || !sigma_B.allFinite() ||
      !x_t.allFinite() || !x_ref.allFinite())
    return fail("matrices and vectors must be finite");
  if (sigma_A.minCoeff() < 0.0 || sigma_B.minCoeff() < 0.0) return fail("sigmas must be >= 0");
  for (Eigen::Index d = 0; d < nx; ++d) {
    if (std::isinf(radius(d)) && radius(d) > 0) continue;
    if (!(radius(d) > 0.0) || !std::isfinite(radius(d))) return fail("radius must be > 0 or +inf");
    if (!(epsilon(d) > 0.0 && epsilon(d) < 1.0)) return fail("epsilon must be in (0, 1)");
  }
  if (confidence_levels.empty()) return fail("confidence_levels must not be empty");
  for (double p : confidence_levels)
    if (!(p > 0.0 && p < 1.0)) return fail("confidence levels must be in (0, 1)");
  if (!(lambda >= 0.0) || !std::isfinite(lambda)) return fail("lambda must be finite and >= 0");
  return true;
}

int LinearizedChanceSpec::num_constrained() const {
  int n = 0;
  for (Eigen::Index d = 0; d < radius.size(); ++d) n += std::isinf(radius(d)) ? 0 : 1;
  return n;
}

double LinearizedChanceSpec::ZScore(int d, double p) const {
  if (norm == SafeRegionNorm::kL1) {
    const double alpha = std::min((1.0 - p) / std::max(1, num_constrained()), epsilon(d));
    return NormalQuantile(1.0 - alpha / 2.0);
  }
  const double q = std::max(p, 1.0 - epsilon(d));
  return NormalQuantile(1.0 - (1.0 - q) / 2.0);
}

Eigen::VectorXd LinearizedChanceSpec::MeanDeviation(const Eigen::VectorXd& U) const {
  Eigen::VectorXd m = A_bar * x_t + B_bar * U - x_ref;
  if (c_bar.size() != 0) m += c_bar;
  return m;
}

Eigen::VectorXd LinearizedChanceSpec::SpreadBound(const Eigen::VectorXd& U) const {
  const Eigen::VectorXd du = u_center.size() != 0 ? Eigen::VectorXd(U - u_center) : U;
  Eigen::VectorXd s = sigma_A * x_t.cwiseAbs() + sigma_B * du.cwiseAbs();
  if (sigma_c.size() != 0) s += sigma_c;
  return s;
}

Eigen::MatrixXd LinearizedChanceSpec::ZScores() const {
  Eigen::MatrixXd z(x_t.size(), static_cast<Eigen::Index>(confidence_levels.size()));
  for (Eigen::Index k = 0; k < z.cols(); ++k)
    for (Eigen::Index d = 0; d < z.rows(); ++d)
      z(d, k) = std::isinf(radius(d)) ? 0.0 : ZScore(static_cast<int>(d), confidence_levels[k]);
  return z;
}

double LinearizedChanceSpec::Margin(const Eigen::VectorXd& U, double p, int* worst_dim) const {
  Eigen::VectorXd z(x_t.size());
  for (Eigen::Index d = 0; d < z.size(); ++d)
    z(d) = std::isinf(radius(d)) ? 0.0 : ZScore(static_cast<int>(d), p);
  return MarginFrom(MeanDeviation(U), SpreadBound(U), z, worst_dim);
}

double LinearizedChanceSpec::MarginFrom(const Eigen::VectorXd& mean, const Eigen::VectorXd& s,
                                        const Eigen::VectorXd& z, int* worst_dim) const {
  if (worst_dim) *worst_dim = -1;
  if (norm == SafeRegionNorm::kL1) {
    double total = 0.0, largest = -1.0;
    for (Eigen::Index d = 0; d < x_t.size(); ++d) {
      if (std::isinf(radius(d))) continue;
      const double term = (std::abs(mean(d)) + z(d) * s(d)) / radius(d);
      total += term;
      if (term > largest) {
        largest = term;
        if (worst_dim) *worst_dim = static_cast<int>(d);
      }
    }
    return largest < 0.0 ? std::numeric_limits<double>::infinity() : 1.0 - total;
  }
  double worst = std::numeric_limits<double>::infinity();
  for (Eigen::Index d = 0; d < x_t.size(); ++d) {
    if (std::isinf(radius(d))) continue;
    const double margin = radius(d) - (std::abs(mean(d)) + z(d) * s(d));
    if (margin < worst) {
      worst = margin;
      if (worst_dim) *worst_dim = static_cast<int>(d);
    }
  }
  return worst;
}

double LinearizedChanceSpec::GaussianProbability(const Eigen::VectorXd& U, int d) const {
  const double mean = MeanDeviation(U)(d);
  const Eigen::VectorXd du = u_center.size() != 0 ? Eigen::VectorXd(U - u_center) : U;
  double var = sigma_A.row(d).cwiseAbs2().dot(x_t.cwiseAbs2()) +
               sigma_B.row(d).cwiseAbs2().dot(du.cwiseAbs2());
  if (sigma_c.size() != 0) var += sigma_c(d) * sigma_c(d);
  const double sd = std::sqrt(var);
  if (sd == 0.0) return std::abs(mean) <= radius(d) ? 1.0 : 0.0;
  return NormalCdf((radius(d) - mean) / sd) - NormalCdf((-radius(d) - mean) / sd);
}

void AddLinearizedChanceConstraints(const LinearizedChanceSpec& spec, const std::vector<int>& u,
                                    MilpModel* model, LinearizedChanceEncoding* enc) {
  const int nu = static_cast<int>(u.size());
  assert(spec.IsValid(nu, nullptr));
  *enc = LinearizedChanceEncoding{};
  // U − U0 = U⁺ − U⁻.
  Eigen::VectorXd pos_hi(nu), neg_hi(nu), lo(nu), hi(nu);
  for (int j = 0; j < nu; ++j) {
    const double c = spec.u_center.size() != 0 ? spec.u_center(j) : 0.0;
    lo(j) = model->variable(u[j]).lower;
    hi(j) = model->variable(u[j]).upper;
    pos_hi(j) = std::max(0.0, hi(j) - c);
    neg_hi(j) = std::max(0.0, c - lo(j));
    const std::string id = std::to_string(j);
    const int p = model->AddVariable(0.0, pos_hi(j), false, "upos" + id);
    const int n = model->AddVariable(0.0, neg_hi(j), false, "uneg" + id);
    model->AddRow({{u[j], 1.0}, {p, -1.0}, {n, 1.0}}, c, c, "usplit" + id);
    enc->pos_columns.push_back(p);
    enc->neg_columns.push_back(n);
  }
  const int K = static_cast<int>(spec.confidence_levels.size());
  std::vector<std::pair<int, double>> one;
  for (int k = 0; k < K; ++k) {
    const double pk = spec.confidence_levels[k];
    const int c = model->AddVariable(0.0, 1.0, true, "level" + std::to_string(k),
                                     -spec.lambda * NormalQuantile(pk));
    enc->level_columns.push_back(c);
    enc->levels.push_back(pk);
    one.push_back({c, 1.0});
  }
  model->AddRow(one, 1.0, 1.0, "level_onehot");

  const Eigen::VectorXd m0 = spec.MeanDeviation(Eigen::VectorXd::Zero(nu));
  // The part of the spread bound that does not depend on U: σ_X |x_t| + σ_c.
  Eigen::VectorXd sx = spec.sigma_A * spec.x_t.cwiseAbs();
  if (spec.sigma_c.size() != 0) sx += spec.sigma_c;
  // IA bounds of B̄_d U and of σ_U,d (U⁺ + U⁻) over the column bounds.
  auto row_bounds = [&](Eigen::Index d, double* bu_min, double* bu_max, double* s_max) {
    *bu_max = *bu_min = *s_max = 0.0;
    for (int j = 0; j < nu; ++j) {
      const double b = spec.B_bar(d, j);
      *bu_max += std::max(b * lo(j), b * hi(j));
      *bu_min += std::min(b * lo(j), b * hi(j));
      *s_max += spec.sigma_B(d, j) * (pos_hi(j) + neg_hi(j));
    }
  };
  // Terms of sign·B̄_d U + z σ_U,d (U⁺ + U⁻), scaled by `w`.
  auto append_terms = [&](Eigen::Index d, double sign, double z, double w,
                          std::vector<std::pair<int, double>>* t) {
    for (int j = 0; j < nu; ++j) {
      const double b = spec.B_bar(d, j), sb = spec.sigma_B(d, j);
      if (b != 0.0 && sign != 0.0) t->push_back({u[j], w * sign * b});
      if (sb != 0.0 && z != 0.0) {
        t->push_back({enc->pos_columns[j], w * z * sb});
        t->push_back({enc->neg_columns[j], w * z * sb});
      }
    }
  };

  if (spec.norm == SafeRegionNorm::kL1) {
    // t_d >= ±m_d(U); per level: Σ_d (t_d + z_dk s_d(U)) / r_d <= 1 + M_k (1 − c_k).
    enc->abs_columns.assign(static_cast<std::size_t>(spec.x_t.size()), -1);
    std::vector<double> t_max(static_cast<std::size_t>(spec.x_t.size()), 0.0);
    std::vector<double> s_max(static_cast<std::size_t>(spec.x_t.size()), 0.0);
    for (Eigen::Index d = 0; d < spec.x_t.size(); ++d) {
      if (std::isinf(spec.radius(d))) continue;
      double bu_min, bu_max, sm;
      row_bounds(d, &bu_min, &bu_max, &sm);
      t_max[d] = std::max(std::abs(m0(d) + bu_max), std::abs(m0(d) + bu_min));
      s_max[d] = sx(d) + sm;
      const int td = model->AddVariable(0.0, t_max[d], false, "absm" + std::to_string(d));
      enc->abs_columns[d] = td;
      for (double sign : {+1.0, -1.0}) {
        // sign·(m0 + B̄U) − t <= 0
        std::vector<std::pair<int, double>> t;
        append_terms(d, sign, 0.0, 1.0, &t);
        t.push_back({td, -1.0});
        model->AddRow(t, -kMilpInfinity, -sign * m0(d),
                      std::string("abs") + (sign > 0 ? "p" : "m") + std::to_string(d));
      }
    }
    for (int k = 0; k < K; ++k) {
      const double pk = spec.confidence_levels[k];
      double lhs_max = 0.0, constant = 0.0;
      std::vector<std::pair<int, double>> t;
      for (Eigen::Index d = 0; d < spec.x_t.size(); ++d) {
        if (std::isinf(spec.radius(d))) continue;
        const double z = spec.ZScore(static_cast<int>(d), pk);
        const double w = 1.0 / spec.radius(d);
        lhs_max += w * (t_max[d] + z * s_max[d]);
        constant += w * z * sx(d);
        t.push_back({enc->abs_columns[d], w});
        append_terms(d, 0.0, z, w, &t);
      }
      const double M = lhs_max - 1.0;
      if (M <= 0.0) continue;  // always satisfied over the box
      t.push_back({enc->level_columns[k], M});
      model->AddRow(t, -kMilpInfinity, 1.0 - constant + M, "ccl1_" + std::to_string(k));
    }
    return;
  }

  for (Eigen::Index d = 0; d < spec.x_t.size(); ++d) {
    if (std::isinf(spec.radius(d))) continue;
    double bu_min, bu_max, s_max;
    row_bounds(d, &bu_min, &bu_max, &s_max);
    for (int k = 0; k < K; ++k) {
      const double z = spec.ZScore(static_cast<int>(d), spec.confidence_levels[k]);
      for (int sign : {+1, -1}) {
        // sign·(m0 + B̄U) + z(sx + σ_U(U⁺+U⁻)) <= r + M(1 − c_k)
        const double lhs_max = sign * m0(d) + (sign > 0 ? bu_max : -bu_min) + z * (sx(d) + s_max);
        const double M = lhs_max - spec.radius(d);
        if (M <= 0.0) continue;  // always satisfied over the box
        std::vector<std::pair<int, double>> t;
        append_terms(d, sign, z, 1.0, &t);
        t.push_back({enc->level_columns[k], M});
        const double rhs = spec.radius(d) - sign * m0(d) - z * sx(d) + M;
        model->AddRow(t, -kMilpInfinity, rhs,
                      std::string("cc") + (sign > 0 ? "p" : "m") + std::to_string(d) + "_" +
                          std::to_string(k));
      }
    }
  }
}

}  // namespace safetune
