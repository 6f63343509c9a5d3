#include "engine/safety/action_limits.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

namespace safetune {

bool ActionLimits::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  const int m = num_controls();
  if (steps < 1) return fail("steps must be >= 1");
  if (m < 1) return fail("lower must have at least one entry");
  if (upper.size() != m) return fail("upper must have the size of lower");
  if (!lower.allFinite() || !upper.allFinite()) return fail("lower and upper must be finite");
  if ((upper - lower).minCoeff() < 0.0) return fail("lower must be <= upper");
  if (max_rate.size() != 0 && max_rate.size() != m) return fail("max_rate must be empty or size m");
  if (max_rate.size() != 0 && (max_rate.hasNaN() || max_rate.minCoeff() < 0.0))
    return fail("max_rate entries must be >= 0");
  if (previous.size() != 0 && (previous.size() != m || !previous.allFinite()))
    return fail("previous must be empty or finite of size m");
  if (last_safe.size() != 0) {
    if (last_safe.size() != m || !last_safe.allFinite())
      return fail("last_safe must be empty or finite of size m");
    if (max_step.size() != m || max_step.hasNaN() || max_step.minCoeff() < 0.0)
      return fail("max_step must have size m and entries >= 0 when last_safe is given");
  }
  if (A.size() != 0 || c.size() != 0) {
    if (A.cols() != dimension()) return fail("A must have T*m columns");
    if (c.size() != A.rows()) return fail("c must have one entry per row of A");
    if (!A.allFinite() || !c.allFinite()) return fail("A and c must be finite");
  }
  return true;
}

namespace {

// Column interval of u_{s,i} from box and max step.
void ColumnInterval(const ActionLimits& l, int i, double* lo, double* hi) {
  *lo = l.lower(i);
  *hi = l.upper(i);
  if (l.last_safe.size() != 0 && std::isfinite(l.max_step(i))) {
    *lo = std::max(*lo, l.last_safe(i) - l.max_step(i));
    *hi = std::min(*hi, l.last_safe(i) + l.max_step(i));
  }
}

bool HasRate(const ActionLimits& l, int i) {
  return l.max_rate.size() != 0 && std::isfinite(l.max_rate(i));
}

}  // namespace

bool AddActionVariables(const ActionLimits& l, MilpModel* model, std::vector<int>* columns) {
  assert(l.IsValid(nullptr));
  const int m = l.num_controls();
  for (int i = 0; i < m; ++i) {
    double lo, hi;
    ColumnInterval(l, i, &lo, &hi);
    if (lo > hi) return false;
  }
  columns->clear();
  for (int s = 0; s < l.steps; ++s) {
    for (int i = 0; i < m; ++i) {
      double lo, hi;
      ColumnInterval(l, i, &lo, &hi);
      if (s == 0 && l.previous.size() != 0 && HasRate(l, i)) {
        lo = std::max(lo, l.previous(i) - l.max_rate(i));
        hi = std::min(hi, l.previous(i) + l.max_rate(i));
        if (lo > hi) {
          // Keep the model well formed; the rate row below makes it infeasible.
          ColumnInterval(l, i, &lo, &hi);
        }
      }
      columns->push_back(
          model->AddVariable(lo, hi, false, "u" + std::to_string(s) + "_" + std::to_string(i)));
    }
  }
  for (int s = 0; s < l.steps; ++s) {
    for (int i = 0; i < m; ++i) {
      if (!HasRate(l, i)) continue;
      const int col = (*columns)[s * m + i];
      const std::string id = std::to_string(s) + "_" + std::to_string(i);
      if (s == 0) {
        if (l.previous.size() == 0) continue;
        model->AddRow({{col, 1.0}}, l.previous(i) - l.max_rate(i), l.previous(i) + l.max_rate(i),
                      "rate" + id);
      } else {
        model->AddRow({{col, 1.0}, {(*columns)[(s - 1) * m + i], -1.0}}, -l.max_rate(i),
                      l.max_rate(i), "rate" + id);
      }
    }
  }
  for (int r = 0; r < l.A.rows(); ++r) {
    std::vector<std::pair<int, double>> t;
    for (int j = 0; j < l.A.cols(); ++j)
      if (l.A(r, j) != 0.0) t.push_back({(*columns)[j], l.A(r, j)});
    model->AddRow(t, -kMilpInfinity, l.c(r), "lin" + std::to_string(r));
  }
  return true;
}

double ActionLimitsViolation(const ActionLimits& l, const Eigen::VectorXd& U, std::string* which) {
  assert(U.size() == l.dimension());
  const int m = l.num_controls();
  double worst = 0.0;
  auto note = [&](double v, const char* what) {
    if (v > worst) {
      worst = v;
      if (which) *which = what;
    }
  };
  for (int s = 0; s < l.steps; ++s) {
    for (int i = 0; i < m; ++i) {
      const double u = U(s * m + i);
      note(l.lower(i) - u, "box");
      note(u - l.upper(i), "box");
      if (l.last_safe.size() != 0) note(std::abs(u - l.last_safe(i)) - l.max_step(i), "max_step");
      if (HasRate(l, i)) {
        if (s > 0) note(std::abs(u - U((s - 1) * m + i)) - l.max_rate(i), "rate");
        if (s == 0 && l.previous.size() != 0)
          note(std::abs(u - l.previous(i)) - l.max_rate(i), "rate");
      }
    }
  }
  if (l.A.rows() > 0) {
    const Eigen::VectorXd slack = l.A * U - l.c;
    note(slack.maxCoeff(), "linear");
  }
  return worst;
}

bool SampleWithinLimits(const ActionLimits& l, std::mt19937_64* rng, Eigen::VectorXd* U) {
  const int m = l.num_controls();
  U->resize(l.dimension());
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int s = 0; s < l.steps; ++s) {
    for (int i = 0; i < m; ++i) {
      double lo, hi;
      ColumnInterval(l, i, &lo, &hi);
      if (HasRate(l, i)) {
        const bool has_prev = s > 0 || l.previous.size() != 0;
        if (has_prev) {
          const double prev = s > 0 ? (*U)((s - 1) * m + i) : l.previous(i);
          lo = std::max(lo, prev - l.max_rate(i));
          hi = std::min(hi, prev + l.max_rate(i));
        }
      }
      if (lo > hi) return false;
      (*U)(s * m + i) = lo + (hi - lo) * unit(*rng);
    }
  }
  return true;
}

}  // namespace safetune
