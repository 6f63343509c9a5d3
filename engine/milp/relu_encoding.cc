#include "engine/milp/relu_encoding.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>

#include <OsiClpSolverInterface.hpp>

#include "engine/milp/osi_load.h"

namespace safetune {

std::string ToString(ReluEncodingStatus s) {
  switch (s) {
    case ReluEncodingStatus::kOk: return "ok";
    case ReluEncodingStatus::kInvalidInput: return "invalid_input";
    case ReluEncodingStatus::kBoundSolveFailed: return "bound_solve_failed";
  }
  return "unknown";
}

std::string ReluEncodingSummary::BriefReport() const {
  char buf[200];
  std::snprintf(buf, sizeof buf, "%s: %d neurons, %d unstable (IA %d), %d bound LPs, %.2f ms",
                ToString(status).c_str(), num_neurons, num_unstable, num_unstable_interval,
                num_bound_lps, seconds * 1e3);
  return message.empty() ? buf : std::string(buf) + " (" + message + ")";
}

bool ReluEncodingOptions::IsValid(std::string* why) const {
  if (!grid_selector_columns.empty() &&
      grid_points.cols() != static_cast<Eigen::Index>(grid_selector_columns.size())) {
    if (why) *why = "grid_points must have one column per grid selector";
    return false;
  }
  if (!grid_points.allFinite()) {
    if (why) *why = "grid_points must be finite";
    return false;
  }
  if (name_prefix.empty()) {
    if (why) *why = "name_prefix must not be empty";
    return false;
  }
  return true;
}

namespace {

// LP-based bound tightening over the relaxation of the model as it is now.
class BoundLp {
 public:
  explicit BoundLp(const MilpModel& model) {
    internal::LoadIntoOsi(model, /*mark_integers=*/false, /*zero_objective=*/true, &lp_);
    lp_.setHintParam(OsiDoReducePrint, true, OsiHintTry);
    // Only the objective changes between solves: the basis stays primal feasible, so primal
    // simplex re-optimises from it.
    lp_.setHintParam(OsiDoDualInResolve, false, OsiHintDo);
  }
  // min (sense=+1) or max (sense=−1) of Σ coef·x over the relaxation. Returns false if the LP
  // did not solve to optimality (then *value is untouched).
  bool Optimize(const std::vector<int>& cols, const Eigen::VectorXd& coef, double sense,
                double* value) {
    for (int j : last_cols_) lp_.setObjCoeff(j, 0.0);
    for (std::size_t i = 0; i < cols.size(); ++i)
      if (cols[i] >= 0) lp_.setObjCoeff(cols[i], sense * coef(static_cast<Eigen::Index>(i)));
    last_cols_ = cols;
    last_cols_.erase(std::remove(last_cols_.begin(), last_cols_.end(), -1), last_cols_.end());
    if (first_) {
      lp_.initialSolve();
      first_ = false;
    } else {
      lp_.resolve();
    }
    ++solves_;
    if (!lp_.isProvenOptimal()) {
      infeasible_ = lp_.isProvenPrimalInfeasible();
      return false;
    }
    *value = sense * lp_.getObjValue();
    return true;
  }
  int solves() const { return solves_; }
  OsiClpSolverInterface* lp() { return &lp_; }
  bool infeasible() const { return infeasible_; }

 private:
  OsiClpSolverInterface lp_;
  std::vector<int> last_cols_;
  bool first_ = true;
  bool infeasible_ = false;
  int solves_ = 0;
};

double Widen(double v) { return 1e-7 * (1.0 + std::abs(v)); }

}  // namespace

ReluEncodingSummary EncodeReluNetwork(const ReluNetwork& net, const std::vector<int>& inputs,
                                      const ReluEncodingOptions& options, MilpModel* model,
                                      ReluEncoding* enc) {
  const auto start = std::chrono::steady_clock::now();
  ReluEncodingSummary summary;
  auto fail = [&](std::string msg) {
    summary.status = ReluEncodingStatus::kInvalidInput;
    summary.message = std::move(msg);
    return summary;
  };
  std::string why;
  if (!net.IsValid(&why)) return fail("network: " + why);
  if (!options.IsValid(&why)) return fail(why);
  if (static_cast<int>(inputs.size()) != net.input_size())
    return fail("inputs must have one column per network input");
  const bool grid = !options.grid_selector_columns.empty();
  if (grid && options.grid_points.rows() != net.input_size())
    return fail("grid_points must have one row per network input");
  for (int c : inputs) {
    if (c < 0 || c >= model->num_variables()) return fail("input column out of range");
    const MilpVariable& v = model->variable(c);
    if (std::abs(v.lower) >= kMilpInfinity || std::abs(v.upper) >= kMilpInfinity)
      return fail("input column " + v.name + " needs finite bounds");
  }
  for (int c : options.grid_selector_columns)
    if (c < 0 || c >= model->num_variables()) return fail("grid selector column out of range");

  *enc = ReluEncoding{};
  enc->input_columns = inputs;
  const std::string& p = options.name_prefix;

  // Grid: the allowed points (selectors not fixed to 0) and their pre-activations, per layer.
  std::vector<int> allowed;
  std::vector<Eigen::MatrixXd> grid_pre;  // per hidden layer: H_k × |allowed|
  if (grid) {
    for (std::size_t g = 0; g < options.grid_selector_columns.size(); ++g)
      if (model->variable(options.grid_selector_columns[g]).upper > 0.5)
        allowed.push_back(static_cast<int>(g));
    if (!allowed.empty()) {
      Eigen::MatrixXd h(net.input_size(), static_cast<Eigen::Index>(allowed.size()));
      for (std::size_t a = 0; a < allowed.size(); ++a)
        h.col(static_cast<Eigen::Index>(a)) = options.grid_points.col(allowed[a]);
      for (int k = 0; k < net.num_hidden_layers(); ++k) {
        Eigen::MatrixXd v = net.layers[k].weight * h;
        v.colwise() += net.layers[k].bias;
        grid_pre.push_back(v);
        h = v.cwiseMax(0.0);
      }
    }
  }

  std::vector<int> prev_cols = inputs;
  Eigen::VectorXd prev_lo(net.input_size()), prev_hi(net.input_size());
  for (int i = 0; i < net.input_size(); ++i) {
    prev_lo(i) = model->variable(inputs[i]).lower;
    prev_hi(i) = model->variable(inputs[i]).upper;
  }

  for (int k = 0; k < net.num_hidden_layers(); ++k) {
    const Eigen::MatrixXd& W = net.layers[k].weight;
    const Eigen::VectorXd& b = net.layers[k].bias;
    const int H = static_cast<int>(W.rows());
    const Eigen::MatrixXd Wp = W.cwiseMax(0.0);
    const Eigen::MatrixXd Wn = W.cwiseMin(0.0);
    Eigen::VectorXd lo = b + Wp * prev_lo + Wn * prev_hi;
    Eigen::VectorXd hi = b + Wp * prev_hi + Wn * prev_lo;
    for (int j = 0; j < H; ++j)
      if (lo(j) < 0.0 && hi(j) > 0.0) ++summary.num_unstable_interval;

    if (grid && !allowed.empty()) {
      for (int j = 0; j < H; ++j) {
        lo(j) = std::max(lo(j), grid_pre[k].row(j).minCoeff() - Widen(lo(j)));
        hi(j) = std::min(hi(j), grid_pre[k].row(j).maxCoeff() + Widen(hi(j)));
      }
    } else if (options.lp_bound_tightening && (k > 0 || model->num_rows() > 0)) {
      std::unique_ptr<BoundLp> lp;
      for (int j = 0; j < H; ++j) {
        if (!(lo(j) < 0.0 && hi(j) > 0.0)) continue;
        if (!lp) lp = std::make_unique<BoundLp>(*model);
        const Eigen::VectorXd w = W.row(j).transpose();
        double v = 0.0;
        if (lp->Optimize(prev_cols, w, -1.0, &v))
          hi(j) = std::min(hi(j), v + b(j) + Widen(v + b(j)));
        if (lp->infeasible()) break;  // the model itself is infeasible: keep the IA bounds
        if (hi(j) <= 0.0) continue;   // proven inactive, no need for the lower bound
        if (lp->Optimize(prev_cols, w, 1.0, &v))
          lo(j) = std::max(lo(j), v + b(j) - Widen(v + b(j)));
      }
      if (lp) summary.num_bound_lps += lp->solves();
    }

    std::vector<int> h_cols(H, -1), d_cols(H, -1), ge(H, -1), le(H, -1), ub(H, -1);
    for (int j = 0; j < H; ++j) {
      ++summary.num_neurons;
      const std::string id = std::to_string(k) + "_" + std::to_string(j);
      if (hi(j) <= 0.0) continue;                  // stably inactive
      std::vector<std::pair<int, double>> affine;  // w·x over the previous layer's columns
      for (int i = 0; i < static_cast<int>(prev_cols.size()); ++i)
        if (prev_cols[i] >= 0 && W(j, i) != 0.0) affine.push_back({prev_cols[i], W(j, i)});
      if (lo(j) >= 0.0) {  // stably active: h = w·x + b
        const int h = model->AddVariable(lo(j), hi(j), false, p + "_h" + id);
        std::vector<std::pair<int, double>> t = {{h, 1.0}};
        for (const auto& [c, a] : affine) t.push_back({c, -a});
        model->AddRow(t, b(j), b(j), p + "_eq" + id);
        h_cols[j] = h;
        continue;
      }
      ++summary.num_unstable;
      const int h = model->AddVariable(0.0, hi(j), false, p + "_h" + id);
      // With the phase rows δ = Σ_g [v(a_g) > 0] b_g, δ is integral whenever the grid binaries
      // are, so it need not be declared integer (CBC then branches on the grid only).
      const bool phase = grid && options.grid_phase_rows && !allowed.empty();
      const int d =
          model->AddVariable(0.0, 1.0, !(phase && options.grid_phase_continuous), p + "_d" + id);
      std::vector<std::pair<int, double>> t = {{h, 1.0}};
      for (const auto& [c, a] : affine) t.push_back({c, -a});
      ge[j] = model->AddRow(t, b(j), kMilpInfinity, p + "_ge" + id);  // h >= v
      t.push_back({d, -lo(j)});
      le[j] = model->AddRow(t, -kMilpInfinity, b(j) - lo(j), p + "_le" + id);  // h <= v − L(1−δ)
      ub[j] =
          model->AddRow({{h, 1.0}, {d, -hi(j)}}, -kMilpInfinity, 0.0, p + "_ub" + id);  // h <= Uδ
      if (grid && options.grid_phase_rows && !allowed.empty()) {
        std::vector<std::pair<int, double>> ph = {{d, 1.0}};
        for (std::size_t a = 0; a < allowed.size(); ++a)
          if (grid_pre[k](j, static_cast<Eigen::Index>(a)) > 0.0)
            ph.push_back({options.grid_selector_columns[allowed[a]], -1.0});
        model->AddRow(ph, 0.0, 0.0, p + "_ph" + id);
      }
      h_cols[j] = h;
      d_cols[j] = d;
    }
    enc->h_columns.push_back(h_cols);
    enc->delta_columns.push_back(d_cols);
    enc->ge_rows.push_back(ge);
    enc->le_rows.push_back(le);
    enc->ub_rows.push_back(ub);
    enc->lower.push_back(lo);
    enc->upper.push_back(hi);
    prev_cols = h_cols;
    prev_lo = lo.cwiseMax(0.0);
    prev_hi = hi.cwiseMax(0.0);
  }

  const Eigen::MatrixXd& Wo = net.layers.back().weight;
  enc->output_constant = net.layers.back().bias(0);
  for (int i = 0; i < static_cast<int>(prev_cols.size()); ++i)
    if (prev_cols[i] >= 0 && Wo(0, i) != 0.0) enc->output_terms.push_back({prev_cols[i], Wo(0, i)});
  const Eigen::RowVectorXd wp = Wo.row(0).cwiseMax(0.0), wn = Wo.row(0).cwiseMin(0.0);
  enc->output_lower = enc->output_constant + wp.dot(prev_lo) + wn.dot(prev_hi);
  enc->output_upper = enc->output_constant + wp.dot(prev_hi) + wn.dot(prev_lo);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

ReluEncodingSummary TightenReluEncodingWithCutoff(const ReluNetwork& net, int passes,
                                                  MilpModel* model, ReluEncoding* enc) {
  const auto start = std::chrono::steady_clock::now();
  ReluEncodingSummary summary;
  BoundLp lp(*model);
  OsiClpSolverInterface* osi = lp.lp();
  bool infeasible = false;
  for (int pass = 0; pass < passes && !infeasible; ++pass) {
    bool changed = false;
    for (std::size_t k = 0; k < enc->delta_columns.size() && !infeasible; ++k) {
      const Eigen::MatrixXd& W = net.layers[k].weight;
      const Eigen::VectorXd& b = net.layers[k].bias;
      const std::vector<int>& prev = k == 0 ? enc->input_columns : enc->h_columns[k - 1];
      for (std::size_t j = 0; j < enc->delta_columns[k].size(); ++j) {
        const int d = enc->delta_columns[k][j];
        if (d < 0 || model->variable(d).lower == model->variable(d).upper) continue;
        const int h = enc->h_columns[k][j];
        const Eigen::VectorXd w = W.row(static_cast<Eigen::Index>(j)).transpose();
        double& lo = enc->lower[k](static_cast<Eigen::Index>(j));
        double& hi = enc->upper[k](static_cast<Eigen::Index>(j));
        const double bj = b(static_cast<Eigen::Index>(j));
        double v = 0.0;
        if (!lp.Optimize(prev, w, -1.0, &v)) {
          infeasible = lp.infeasible();
          break;
        }
        const double new_hi = std::min(hi, v + bj + Widen(v + bj));
        double new_lo = lo;
        if (new_hi > 0.0) {
          if (!lp.Optimize(prev, w, 1.0, &v)) {
            infeasible = lp.infeasible();
            break;
          }
          new_lo = std::max(lo, v + bj - Widen(v + bj));
        }
        if (new_hi >= hi && new_lo <= lo) continue;
        changed = true;
        hi = new_hi;
        lo = new_lo;
        if (hi <= 0.0) {  // inactive on the region: δ = 0, h = 0 (row h >= v keeps v <= 0)
          model->mutable_variable(d).upper = 0.0;
          model->mutable_variable(h).upper = 0.0;
          osi->setColUpper(d, 0.0);
          osi->setColUpper(h, 0.0);
        } else if (lo >= 0.0) {  // active on the region: δ = 1, so the rows give h = v
          model->mutable_variable(d).lower = 1.0;
          model->mutable_variable(h).lower = lo;
          model->mutable_variable(h).upper = hi;
          osi->setColLower(d, 1.0);
          osi->setColBounds(h, lo, hi);
        } else {
          model->mutable_variable(h).upper = hi;
          osi->setColUpper(h, hi);
          const int ub = enc->ub_rows[k][j], le = enc->le_rows[k][j];
          model->SetCoefficient(ub, d, -hi);
          osi->modifyCoefficient(ub, d, -hi);
          model->SetCoefficient(le, d, -lo);
          osi->modifyCoefficient(le, d, -lo);
          model->mutable_row(le).upper = bj - lo;
          osi->setRowUpper(le, bj - lo);
        }
      }
    }
    if (!changed) break;
  }
  summary.num_bound_lps = lp.solves();
  for (std::size_t k = 0; k < enc->delta_columns.size(); ++k) {
    for (int d : enc->delta_columns[k]) {
      if (d < 0) continue;
      ++summary.num_neurons;
      if (model->variable(d).lower != model->variable(d).upper) ++summary.num_unstable;
    }
  }
  if (infeasible) summary.message = "nothing beats the cutoff (LP relaxation infeasible)";
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

void CompleteReluPoint(const ReluNetwork& net, const ReluEncoding& enc, const Eigen::VectorXd& u,
                       Eigen::VectorXd* x) {
  const std::vector<Eigen::VectorXd> pre = net.HiddenPreActivations(u);
  for (std::size_t k = 0; k < enc.h_columns.size(); ++k) {
    for (std::size_t j = 0; j < enc.h_columns[k].size(); ++j) {
      const double v = pre[k](static_cast<Eigen::Index>(j));
      if (enc.h_columns[k][j] >= 0) (*x)(enc.h_columns[k][j]) = std::max(0.0, v);
      if (enc.delta_columns[k][j] >= 0) (*x)(enc.delta_columns[k][j]) = v > 0.0 ? 1.0 : 0.0;
    }
  }
}

}  // namespace safetune
