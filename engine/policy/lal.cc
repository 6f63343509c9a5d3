#include "engine/policy/lal.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <sstream>

#include <dlib/random_forest.h>
#include <dlib/serialize.h>

#include "engine/eval/metrics.h"

namespace safetune::policy {

namespace {

using Sample = dlib::matrix<double, 0, 1>;
using Forest = dlib::random_forest_regression_function<dlib::dense_feature_extractor>;
constexpr const char* kFormat = "safetune.lal_forest/1";

}  // namespace

struct LalRegressor::Impl {
  Forest forest;
};

const std::array<std::string_view, kLalFeatureCount>& LalFeatureNames() {
  static const std::array<std::string_view, kLalFeatureCount> kNames = {
      "mean",    "std",         "pool_std", "error_proxy", "samples",
      "nearest", "to_estimate", "ucb_gap",  "prob_safe",   "position"};
  return kNames;
}

Eigen::MatrixXd LalCandidateFeatures(const History& history, const GridModel& model,
                                     const SafeSet& safe, const SafetyLimits& limits) {
  (void)limits;
  const int g_count = model.size();
  const double lo = model.grid(0);
  const double range = g_count > 1 ? model.grid(g_count - 1) - lo : 1.0;
  const double z = safe.z;
  double max_scale = 0.0;
  for (int g = 0; g < g_count; ++g)
    max_scale = std::max(max_scale, std::abs(model.objective_scale(g)));
  if (!(max_scale > 0.0)) max_scale = 1.0;

  double pool_std = 0.0;
  for (int g : safe.allowed) pool_std += model.std(g);
  pool_std /= std::max<double>(1.0, static_cast<double>(safe.allowed.size()));

  // The model-safe set (certified or declared safe, inside the hard limits), as the error
  // metric uses it.
  std::vector<char> eligible(static_cast<std::size_t>(g_count), 0);
  for (int g = 0; g < g_count; ++g) eligible[g] = safe.IsSafe(g) && safe.hard_ok[g];
  int estimate = eval::EstimatedOptimumIndex(model, eligible);
  if (estimate < 0) estimate = safe.allowed.empty() ? 0 : safe.allowed.front();
  double best_lower = -std::numeric_limits<double>::infinity();
  bool any = false;
  for (int g = 0; g < g_count; ++g) {
    if (!eligible[g]) continue;
    any = true;
    best_lower = std::max(best_lower, model.ObjectiveMean(g) - z * model.ObjectiveStd(g));
  }
  double plausible_lo = std::numeric_limits<double>::infinity();
  double plausible_hi = -std::numeric_limits<double>::infinity();
  if (any) {
    for (int g = 0; g < g_count; ++g) {
      if (eligible[g] && model.ObjectiveMean(g) + z * model.ObjectiveStd(g) >= best_lower) {
        plausible_lo = std::min(plausible_lo, model.grid(g));
        plausible_hi = std::max(plausible_hi, model.grid(g));
      }
    }
  }
  const double error_proxy = any ? (plausible_hi - plausible_lo) / range : 1.0;
  const double lower_ref = any ? best_lower : 0.0;

  Eigen::MatrixXd f(static_cast<Eigen::Index>(safe.allowed.size()), kLalFeatureCount);
  for (std::size_t r = 0; r < safe.allowed.size(); ++r) {
    const int g = safe.allowed[r];
    const Eigen::Index i = static_cast<Eigen::Index>(r);
    double nearest = std::numeric_limits<double>::infinity();
    for (const Observation& o : history)
      nearest = std::min(nearest, std::abs(model.grid(g) - o.setting));
    if (history.empty()) nearest = range;
    f(i, 0) = model.mean(g);
    f(i, 1) = model.std(g);
    f(i, 2) = pool_std;
    f(i, 3) = error_proxy;
    f(i, 4) = static_cast<double>(history.size());
    f(i, 5) = nearest / range;
    f(i, 6) = std::abs(model.grid(g) - model.grid(estimate)) / range;
    f(i, 7) = (model.ObjectiveMean(g) + z * model.ObjectiveStd(g) - lower_ref) / max_scale;
    f(i, 8) = safe.prob_safe(g);
    f(i, 9) = (model.grid(g) - lo) / range;
  }
  return f;
}

bool LalRegressor::TrainOptions::IsValid(std::string* why) const {
  if (num_trees < 1 || num_trees > 100000) {
    *why = "num_trees must be in [1, 100000]";
    return false;
  }
  if (min_samples_per_leaf < 1) {
    *why = "min_samples_per_leaf must be >= 1";
    return false;
  }
  if (!(feature_fraction > 0.0 && feature_fraction <= 1.0)) {
    *why = "feature_fraction must be in (0, 1]";
    return false;
  }
  return true;
}

std::string LalRegressor::TrainSummary::BriefReport() const {
  std::ostringstream os;
  os << (status == TrainStatus::kOk ? "ok" : "invalid_input");
  if (!message.empty()) os << ": " << message;
  if (status == TrainStatus::kOk) {
    os << " (" << samples << " samples, OOB MSE " << oob_mse << ", OOB R^2 " << oob_r2 << ")";
  }
  return os.str();
}

LalRegressor::LalRegressor(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
LalRegressor::LalRegressor(LalRegressor&&) noexcept = default;
LalRegressor& LalRegressor::operator=(LalRegressor&&) noexcept = default;
LalRegressor::~LalRegressor() = default;

std::optional<LalRegressor> LalRegressor::Train(const Eigen::MatrixXd& x, const Eigen::VectorXd& y,
                                                const TrainOptions& options,
                                                TrainSummary* summary) {
  summary->status = TrainStatus::kInvalidInput;
  std::string why;
  if (!options.IsValid(&why)) {
    summary->message = "options: " + why;
    return std::nullopt;
  }
  if (x.cols() != kLalFeatureCount || x.rows() != y.size() || x.rows() < 2) {
    summary->message = "need at least 2 samples of " + std::to_string(kLalFeatureCount) +
                       " features and one target each";
    return std::nullopt;
  }
  if (!x.allFinite() || !y.allFinite()) {
    summary->message = "features and targets must be finite";
    return std::nullopt;
  }
  std::vector<Sample> samples(static_cast<std::size_t>(x.rows()));
  std::vector<double> targets(static_cast<std::size_t>(x.rows()));
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    Sample s(kLalFeatureCount);
    for (int k = 0; k < kLalFeatureCount; ++k) s(k) = x(i, k);
    samples[static_cast<std::size_t>(i)] = s;
    targets[static_cast<std::size_t>(i)] = y(i);
  }
  dlib::random_forest_regression_trainer<dlib::dense_feature_extractor> trainer;
  trainer.set_num_trees(static_cast<std::size_t>(options.num_trees));
  trainer.set_min_samples_per_leaf(static_cast<std::size_t>(options.min_samples_per_leaf));
  trainer.set_feature_subsampling_fraction(options.feature_fraction);
  trainer.set_seed(std::to_string(options.seed));
  std::vector<double> oob;
  auto impl = std::make_unique<Impl>();
  impl->forest = trainer.train(samples, targets, oob);

  const double mean = y.mean();
  double var = 0.0, mse = 0.0;
  for (Eigen::Index i = 0; i < y.size(); ++i) {
    var += (y(i) - mean) * (y(i) - mean);
    const double e = oob[static_cast<std::size_t>(i)] - y(i);
    mse += e * e;
  }
  var /= static_cast<double>(y.size());
  mse /= static_cast<double>(y.size());
  summary->status = TrainStatus::kOk;
  summary->message.clear();
  summary->samples = static_cast<int>(y.size());
  summary->target_variance = var;
  summary->oob_mse = mse;
  summary->oob_r2 = var > 0.0 ? 1.0 - mse / var : 0.0;
  return LalRegressor(std::move(impl));
}

double LalRegressor::Predict(const Eigen::Ref<const Eigen::VectorXd>& features) const {
  assert(features.size() == kLalFeatureCount);
  Sample s(kLalFeatureCount);
  for (int k = 0; k < kLalFeatureCount; ++k) s(k) = features(k);
  return impl_->forest(s);
}

int LalRegressor::num_trees() const { return static_cast<int>(impl_->forest.get_num_trees()); }

std::size_t LalRegressor::num_nodes() const {
  std::size_t n = 0;
  for (const auto& t : impl_->forest.get_internal_tree_nodes()) n += t.size();
  for (const auto& l : impl_->forest.get_tree_leaves()) n += l.size();
  return n;
}

std::string LalRegressor::Serialize() const {
  std::ostringstream out(std::ios::binary);
  dlib::serialize(std::string(kFormat), out);
  dlib::serialize(metadata_.dump(), out);
  dlib::serialize(static_cast<int>(kLalFeatureCount), out);
  serialize(impl_->forest, out);  // a hidden friend: found by ADL only
  return out.str();
}

std::optional<LalRegressor> LalRegressor::Deserialize(const std::string& bytes, std::string* why) {
  // The tag first, byte for byte, so that another file is refused before dlib reads lengths.
  std::ostringstream tag(std::ios::binary);
  dlib::serialize(std::string(kFormat), tag);
  if (bytes.compare(0, tag.str().size(), tag.str()) != 0) {
    *why = "not a " + std::string(kFormat) + " artifact";
    return std::nullopt;
  }
  std::istringstream in(bytes, std::ios::binary);
  std::string format, meta_text;
  int features = 0;
  auto impl = std::make_unique<Impl>();
  try {
    dlib::deserialize(format, in);
    if (format != kFormat) {
      *why = "not a " + std::string(kFormat) + " artifact";
      return std::nullopt;
    }
    dlib::deserialize(meta_text, in);
    dlib::deserialize(features, in);
    if (features != kLalFeatureCount) {
      *why = "the forest was trained on " + std::to_string(features) +
             " features, this build has " + std::to_string(kLalFeatureCount);
      return std::nullopt;
    }
    deserialize(impl->forest, in);  // a hidden friend: found by ADL only
  } catch (const dlib::serialization_error& e) {
    *why = std::string("malformed forest: ") + e.what();
    return std::nullopt;
  } catch (const std::exception& e) {  // a corrupted length: bad_alloc or length_error
    *why = std::string("malformed forest: ") + e.what();
    return std::nullopt;
  }
  if (in.peek() != std::char_traits<char>::eof()) {
    *why = "trailing bytes after the forest";
    return std::nullopt;
  }
  if (impl->forest.get_num_trees() == 0 ||
      impl->forest.get_feature_extractor().max_num_feats() != kLalFeatureCount) {
    *why = "the forest is empty or has the wrong feature count";
    return std::nullopt;
  }
  // Every child index must point inside its tree (internal nodes, then leaves), so that Predict
  // can never read out of bounds on a corrupted file.
  const auto& trees = impl->forest.get_internal_tree_nodes();
  const auto& leaves = impl->forest.get_tree_leaves();
  for (std::size_t t = 0; t < trees.size(); ++t) {
    const std::size_t limit = trees[t].size() + leaves[t].size();
    if (leaves[t].empty()) {
      *why = "a tree has no leaves";
      return std::nullopt;
    }
    for (std::size_t k = 0; k < trees[t].size(); ++k) {
      const auto& node = trees[t][k];
      // Children come after their parent (dlib allocates them later), so walks always end.
      if (node.left >= limit || node.right >= limit || node.left <= k || node.right <= k ||
          node.split_feature >= kLalFeatureCount) {
        *why = "a tree node points outside its tree";
        return std::nullopt;
      }
    }
  }
  const nlohmann::json meta = nlohmann::json::parse(meta_text, nullptr, false);
  if (meta.is_discarded() || !meta.is_object()) {
    *why = "the forest's metadata is not a JSON object";
    return std::nullopt;
  }
  LalRegressor r(std::move(impl));
  r.metadata_ = meta;
  return r;
}

LalPolicy::LalPolicy(std::shared_ptr<const LalRegressor> regressor)
    : regressor_(std::move(regressor)) {
  assert(regressor_ != nullptr);
}

GridPolicy::Choice LalPolicy::Choose(const History& history, const GridModel& model,
                                     const SafeSet& safe, const SafetyLimits& limits,
                                     const ProposeOptions&) const {
  const Eigen::MatrixXd f = LalCandidateFeatures(history, model, safe, limits);
  int best = -1;
  double best_value = -std::numeric_limits<double>::infinity();
  for (Eigen::Index r = 0; r < f.rows(); ++r) {
    const double v = regressor_->Predict(f.row(r).transpose());
    if (best < 0 || v > best_value) {
      best = safe.allowed[static_cast<std::size_t>(r)];
      best_value = v;
    }
  }
  return {best, best_value};
}

}  // namespace safetune::policy
