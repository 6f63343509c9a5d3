#include "engine/policy/metabo.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <map>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "engine/common/json_double.h"

namespace safetune::policy {

namespace {

constexpr double kMinDelta = 1e-3;

// The nearest prior grid index to x (ties: the lower index). grid is strictly increasing.
int NearestIndex(const Eigen::VectorXd& grid, double x) {
  const double* begin = grid.data();
  const double* end = begin + grid.size();
  const double* it = std::lower_bound(begin, end, x);
  if (it == begin) return 0;
  if (it == end) return static_cast<int>(grid.size()) - 1;
  const int hi = static_cast<int>(it - begin);
  return (x - grid(hi - 1) <= grid(hi) - x) ? hi - 1 : hi;
}

}  // namespace

int MetaBoPrior::MinTasks(int grid_size) {
  // ζ_{t+1} needs N − (t + 1) − 1 >= 1 and N − (t + 1) > 4 log(6/δ) for every t <= G.
  const int log_term = static_cast<int>(std::floor(4.0 * std::log(6.0 / kMinDelta))) + 1;
  return grid_size + 2 + log_term;
}

bool MetaBoPrior::IsValid(std::string* why) const {
  const Eigen::Index g = grid.size();
  if (g < 1) {
    *why = "prior grid must have at least one point";
    return false;
  }
  if (mean.size() != g || noise_variance.size() != g || covariance.rows() != g ||
      covariance.cols() != g) {
    *why = "prior mean, noise_variance (G) and covariance (G×G) must match the grid";
    return false;
  }
  for (Eigen::Index i = 0; i < g; ++i) {
    if (!std::isfinite(grid(i)) || !std::isfinite(mean(i)) || !std::isfinite(noise_variance(i))) {
      *why = "prior grid, mean and noise_variance must be finite";
      return false;
    }
    if (i > 0 && !(grid(i) > grid(i - 1))) {
      *why = "prior grid must be strictly increasing";
      return false;
    }
    if (!(noise_variance(i) > 0.0)) {
      *why = "prior noise_variance must be > 0";
      return false;
    }
  }
  if (!covariance.allFinite()) {
    *why = "prior covariance must be finite";
    return false;
  }
  const double scale = std::max(covariance.diagonal().cwiseAbs().maxCoeff(), 1e-300);
  if ((covariance - covariance.transpose()).cwiseAbs().maxCoeff() > 1e-12 * scale) {
    *why = "prior covariance must be symmetric";
    return false;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(covariance, Eigen::EigenvaluesOnly);
  if (eig.info() != Eigen::Success || eig.eigenvalues().minCoeff() < -1e-9 * scale) {
    *why = "prior covariance must be positive semi-definite";
    return false;
  }
  if (num_tasks < MinTasks(static_cast<int>(g))) {
    *why = "prior needs at least " + std::to_string(MinTasks(static_cast<int>(g))) +
           " tasks for a grid of " + std::to_string(g) + " points (has " +
           std::to_string(num_tasks) + ")";
    return false;
  }
  if (!provenance.is_object() && !provenance.is_null()) {
    *why = "prior provenance must be an object";
    return false;
  }
  return true;
}

nlohmann::json MetaBoPrior::ToJson() const {
  return {{"format", "safetune.metabo_prior/1"},
          {"grid", VectorToJson(grid)},
          {"mean", VectorToJson(mean)},
          {"covariance", MatrixToJson(covariance)},
          {"noise_variance", VectorToJson(noise_variance)},
          {"num_tasks", num_tasks},
          {"provenance", provenance.is_null() ? nlohmann::json::object() : provenance}};
}

std::optional<MetaBoPrior> MetaBoPrior::FromJson(const nlohmann::json& j, std::string* why) {
  if (!j.is_object() || j.value("format", "") != "safetune.metabo_prior/1") {
    *why = "not a safetune.metabo_prior/1 object";
    return std::nullopt;
  }
  for (const char* key : {"grid", "mean", "covariance", "noise_variance", "num_tasks"}) {
    if (!j.contains(key)) {
      *why = std::string("missing '") + key + "'";
      return std::nullopt;
    }
  }
  MetaBoPrior p;
  std::string inner;
  std::optional<Eigen::VectorXd> grid = VectorFromJson(j["grid"], &inner);
  std::optional<Eigen::VectorXd> mean = grid ? VectorFromJson(j["mean"], &inner) : std::nullopt;
  std::optional<Eigen::VectorXd> noise =
      mean ? VectorFromJson(j["noise_variance"], &inner) : std::nullopt;
  std::optional<Eigen::MatrixXd> cov =
      noise ? MatrixFromJson(j["covariance"], &inner) : std::nullopt;
  if (!cov) {
    *why = inner;
    return std::nullopt;
  }
  if (!j["num_tasks"].is_number_integer()) {
    *why = "num_tasks must be an integer";
    return std::nullopt;
  }
  p.grid = *grid;
  p.mean = *mean;
  p.noise_variance = *noise;
  p.covariance = *cov;
  p.num_tasks = j["num_tasks"].get<int>();
  p.provenance = j.value("provenance", nlohmann::json::object());
  if (!p.IsValid(why)) return std::nullopt;
  return p;
}

MetaBoPrior EstimateMetaBoPrior(const Eigen::VectorXd& grid,
                                const std::vector<Eigen::MatrixXd>& sweeps, double noise_floor) {
  assert(sweeps.size() >= 2);
  const Eigen::Index n = sweeps[0].rows();
  const Eigen::Index g = sweeps[0].cols();
  assert(n >= 2 && g == grid.size());
  const double r = static_cast<double>(sweeps.size());
  Eigen::MatrixXd avg = Eigen::MatrixXd::Zero(n, g);
  for (const Eigen::MatrixXd& s : sweeps) {
    assert(s.rows() == n && s.cols() == g);
    avg += s;
  }
  avg /= r;
  // Pooled within-task variance: Σ_i Σ_r (y_ir − ȳ_i)² / (N (R − 1)).
  Eigen::VectorXd noise = Eigen::VectorXd::Zero(g);
  for (const Eigen::MatrixXd& s : sweeps) noise += (s - avg).colwise().squaredNorm().transpose();
  noise /= static_cast<double>(n) * (r - 1.0);
  noise = noise.cwiseMax(noise_floor);

  MetaBoPrior p;
  p.grid = grid;
  p.mean = avg.colwise().mean().transpose();
  const Eigen::MatrixXd centred = avg.rowwise() - p.mean.transpose();
  Eigen::MatrixXd cov = centred.transpose() * centred / static_cast<double>(n - 1);
  cov.diagonal() -= noise / r;  // Cov(ȳ) = K_f + diag(σ²)/R
  cov = 0.5 * (cov + cov.transpose()).eval();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  const Eigen::VectorXd values = eig.eigenvalues().cwiseMax(0.0);
  Eigen::MatrixXd psd = eig.eigenvectors() * values.asDiagonal() * eig.eigenvectors().transpose();
  p.covariance = 0.5 * (psd + psd.transpose());
  p.noise_variance = noise;
  p.num_tasks = static_cast<int>(n);
  return p;
}

MetaBoPosterior ComputeMetaBoPosterior(const MetaBoPrior& prior, const History& history,
                                       const Eigen::VectorXd& query) {
  // Repeats at one grid point: their mean, with the noise variance divided by the count.
  std::map<int, std::pair<double, int>> by_point;  // index -> (sum of outcomes, count)
  for (const Observation& o : history) {
    auto& [sum, count] = by_point[NearestIndex(prior.grid, o.setting)];
    sum += o.outcome;
    ++count;
  }
  const int t = static_cast<int>(by_point.size());
  MetaBoPosterior post;
  post.distinct_points = t;
  const int n_tasks = prior.num_tasks;
  post.scaling = static_cast<double>(n_tasks - 1) / static_cast<double>(n_tasks - t - 1);

  const Eigen::Index m = query.size();
  std::vector<int> qi(static_cast<std::size_t>(m));
  for (Eigen::Index i = 0; i < m; ++i)
    qi[static_cast<std::size_t>(i)] = NearestIndex(prior.grid, query(i));
  post.mean.resize(m);
  post.variance.resize(m);
  post.observation_variance.resize(m);
  auto add_noise = [&] {
    for (Eigen::Index i = 0; i < m; ++i) {
      post.observation_variance(i) =
          post.variance(i) + post.scaling * prior.noise_variance(qi[static_cast<std::size_t>(i)]);
    }
  };
  if (t == 0) {
    for (Eigen::Index i = 0; i < m; ++i) {
      const int q = qi[static_cast<std::size_t>(i)];
      post.mean(i) = prior.mean(q);
      post.variance(i) = post.scaling * std::max(prior.covariance(q, q), 0.0);
    }
    add_noise();
    return post;
  }
  std::vector<int> idx;
  Eigen::VectorXd resid(t), noise(t);
  for (const auto& [g, sc] : by_point) {
    const Eigen::Index k = static_cast<Eigen::Index>(idx.size());
    idx.push_back(g);
    resid(k) = sc.first / sc.second - prior.mean(g);
    noise(k) = prior.noise_variance(g) / sc.second;
  }
  Eigen::MatrixXd c(t, t);
  for (int a = 0; a < t; ++a) {
    for (int b = 0; b < t; ++b) c(a, b) = prior.covariance(idx[a], idx[b]);
  }
  c.diagonal() += noise;
  // The noise makes C positive definite; a jitter ladder guards against rounding.
  Eigen::LLT<Eigen::MatrixXd> llt(c);
  const double base = std::max(c.diagonal().maxCoeff(), 1e-300);
  for (double j = 1e-12; llt.info() != Eigen::Success && j <= 1e-2; j *= 10.0) {
    Eigen::MatrixXd cj = c;
    cj.diagonal().array() += j * base;
    llt.compute(cj);
    post.jitter = j * base;
  }
  assert(llt.info() == Eigen::Success);
  Eigen::MatrixXd cross(t, m);  // K̂_f(X_t, x)
  for (Eigen::Index i = 0; i < m; ++i) {
    for (int a = 0; a < t; ++a)
      cross(a, i) = prior.covariance(idx[a], qi[static_cast<std::size_t>(i)]);
  }
  const Eigen::VectorXd alpha = llt.solve(resid);
  const Eigen::MatrixXd v = llt.matrixL().solve(cross);  // L⁻¹ K̂_f(X_t, x)
  for (Eigen::Index i = 0; i < m; ++i) {
    const int q = qi[static_cast<std::size_t>(i)];
    post.mean(i) = prior.mean(q) + cross.col(i).dot(alpha);
    post.variance(i) =
        post.scaling * std::max(prior.covariance(q, q) - v.col(i).squaredNorm(), 0.0);
  }
  add_noise();
  return post;
}

bool MetaBoPolicy::Options::IsValid(std::string* why) const {
  if (!(delta >= kMinDelta && delta < 1.0)) {
    *why = "delta must be in [1e-3, 1)";
    return false;
  }
  return true;
}

MetaBoPolicy::MetaBoPolicy(std::shared_ptr<const MetaBoPrior> prior, const Options& options)
    : prior_(std::move(prior)), options_(options) {
  std::string why;
  assert(prior_ != nullptr && prior_->IsValid(&why) && options_.IsValid(&why));
  (void)why;
}

double MetaBoPolicy::Zeta(int t, int num_tasks, double delta) {
  const double n = static_cast<double>(num_tasks);
  const double tt = static_cast<double>(t);
  const double l6 = std::log(6.0 / delta);
  const double l3 = std::log(3.0 / delta);
  if (!(n - tt - 1.0 > 0.0) || !(n - tt > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  const double denom = 1.0 - 2.0 * std::sqrt(l6 / (n - tt));
  if (!(denom > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  const double first = std::sqrt(6.0 * (n - 3.0 + tt + 2.0 * std::sqrt(tt * l6) + 2.0 * l6) /
                                 (delta * n * (n - tt - 1.0)));
  return (first + std::sqrt(2.0 * l3)) / std::sqrt(denom);
}

GridPolicy::Choice MetaBoPolicy::Choose(const History& history, const GridModel& model,
                                        const SafeSet& safe, const SafetyLimits&,
                                        const ProposeOptions&) const {
  const MetaBoPosterior post = ComputeMetaBoPosterior(*prior_, history, model.grid);
  // Iteration t + 1 uses the posterior after t points and ζ_{t+1}.
  const double zeta = Zeta(post.distinct_points + 1, prior_->num_tasks, options_.delta);
  assert(std::isfinite(zeta));  // guaranteed by MetaBoPrior::MinTasks
  int best = -1;
  double best_value = -std::numeric_limits<double>::infinity();
  for (int g : safe.allowed) {
    const double var =
        options_.bonus_includes_noise ? post.observation_variance(g) : post.variance(g);
    const double v = model.objective_scale(g) * post.mean(g) +
                     zeta * std::abs(model.objective_scale(g)) * std::sqrt(var);
    if (best < 0 || v > best_value) {
      best = g;
      best_value = v;
    }
  }
  return {best, best_value};
}

}  // namespace safetune::policy
