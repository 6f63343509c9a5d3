#include "engine/safety/linearized_chance.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

#include "engine/safety/normal.h"

namespace safetune {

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

double LinearizedChanceSpec::ZScore(int d, double p) const {
  const double q = std::max(p, 1.0 - epsilon(d));
  return NormalQuantile(1.0 - (1.0 - q) / 2.0);
}

double LinearizedChanceSpec::Margin(const Eigen::VectorXd& U, double p, int* worst_dim) const {
  const Eigen::VectorXd mean = A_bar * x_t + B_bar * U - x_ref;
  const Eigen::VectorXd s = sigma_A * x_t.cwiseAbs() + sigma_B * U.cwiseAbs();
  double worst = std::numeric_limits<double>::infinity();
  if (worst_dim) *worst_dim = -1;
  for (Eigen::Index d = 0; d < x_t.size(); ++d) {
    if (std::isinf(radius(d))) continue;
    const double margin = radius(d) - (std::abs(mean(d)) + ZScore(static_cast<int>(d), p) * s(d));
    if (margin < worst) {
      worst = margin;
      if (worst_dim) *worst_dim = static_cast<int>(d);
    }
  }
  return worst;
}

double LinearizedChanceSpec::GaussianProbability(const Eigen::VectorXd& U, int d) const {
  const double mean = (A_bar * x_t + B_bar * U - x_ref)(d);
  const double var = sigma_A.row(d).cwiseAbs2().dot(x_t.cwiseAbs2()) +
                     sigma_B.row(d).cwiseAbs2().dot(U.cwiseAbs2());
  const double sd = std::sqrt(var);
  if (sd == 0.0) return std::abs(mean) <= radius(d) ? 1.0 : 0.0;
  return NormalCdf((radius(d) - mean) / sd) - NormalCdf((-radius(d) - mean) / sd);
}

void AddLinearizedChanceConstraints(const LinearizedChanceSpec& spec,
                                    const std::vector<int>& u, MilpModel* model,
                                    LinearizedChanceEncoding* enc) {
  const int nu = static_cast<int>(u.size());
  assert(spec.IsValid(nu, nullptr));
  *enc = LinearizedChanceEncoding{};
  // U = U⁺ − U⁻.
  Eigen::VectorXd pos_hi(nu), neg_hi(nu), lo(nu), hi(nu);
  for (int j = 0; j < nu; ++j) {
    lo(j) = model->variable(u[j]).lower;
    hi(j) = model->variable(u[j]).upper;
    pos_hi(j) = std::max(0.0, hi(j));
    neg_hi(j) = std::max(0.0, -lo(j));
    const std::string id = std::to_string(j);
    const int p = model->AddVariable(0.0, pos_hi(j), false, "upos" + id);
    const int n = model->AddVariable(0.0, neg_hi(j), false, "uneg" + id);
    model->AddRow({{u[j], 1.0}, {p, -1.0}, {n, 1.0}}, 0.0, 0.0, "usplit" + id);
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

  const Eigen::VectorXd m0 = spec.A_bar * spec.x_t - spec.x_ref;
  const Eigen::VectorXd sx = spec.sigma_A * spec.x_t.cwiseAbs();
  for (Eigen::Index d = 0; d < spec.x_t.size(); ++d) {
    if (std::isinf(spec.radius(d))) continue;
    const Eigen::RowVectorXd b = spec.B_bar.row(d);
    const Eigen::RowVectorXd sb = spec.sigma_B.row(d);
    // IA bounds of ±B̄U and of σ_U·(U⁺ + U⁻) over the column bounds.
    double bu_max = 0.0, bu_min = 0.0, s_max = 0.0;
    for (int j = 0; j < nu; ++j) {
      bu_max += std::max(b(j) * lo(j), b(j) * hi(j));
      bu_min += std::min(b(j) * lo(j), b(j) * hi(j));
      s_max += sb(j) * (pos_hi(j) + neg_hi(j));
    }
    for (int k = 0; k < K; ++k) {
      const double z = spec.ZScore(static_cast<int>(d), spec.confidence_levels[k]);
      for (int sign : {+1, -1}) {
        // sign·(m0 + B̄U) + z(sx + σ_U(U⁺+U⁻)) <= r + M(1 − c_k)
        const double lhs_max =
            sign * m0(d) + (sign > 0 ? bu_max : -bu_min) + z * (sx(d) + s_max);
        const double M = lhs_max - spec.radius(d);
        if (M <= 0.0) continue;  // always satisfied over the box
        std::vector<std::pair<int, double>> t;
        for (int j = 0; j < nu; ++j) {
          if (b(j) != 0.0) t.push_back({u[j], sign * b(j)});
          if (sb(j) != 0.0) {
            t.push_back({enc->pos_columns[j], z * sb(j)});
            t.push_back({enc->neg_columns[j], z * sb(j)});
          }
        }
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
