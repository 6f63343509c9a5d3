// Exact MILP encoding of a ReluNetwork, with per-neuron bounds (big-M constants).
//
// EncodeReluNetwork appends to a MilpModel the columns and rows that make a set of existing
// "input" columns u and a new expression q satisfy q = net.Evaluate(u) exactly, at every integer
// feasible point. For hidden neuron j of layer k with pre-activation v = w·h_{k−1} + b and proven
// bounds L <= v <= U:
//   U <= 0 (stably inactive): no column at all (h = 0);
//   L >= 0 (stably active):   h continuous in [L, U], row h = w·h_{k−1} + b;
//   L < 0 < U (unstable):     h in [0, U], δ binary, rows h >= v, h <= v − L(1−δ), h <= U δ.
// The output layer is linear and returned as an expression (terms + constant), so the caller
// puts it in the objective with whatever weight it needs.
//
// Bounds, cheapest first (progressive tightening, Tjeng et al.):
//   1. interval arithmetic over the input columns' bounds (exact for layer 1 over a box);
//   2. LP-based OBBT with Clp: min and max v over the LP relaxation of everything already in the
//      model (the caller's rows on u and the earlier layers' encoding), warm-started, only for
//      neurons interval arithmetic leaves unstable; layer 1 only when the model has rows (IA is
//      exact over a bare box);
//   3. when the inputs can only take finitely many values (a grid chosen by one-hot binaries),
//      exact bounds by enumeration, plus rows δ = Σ_g [v(a_g) > 0] b_g that tie each unstable
//      neuron's phase to the grid binaries (valid at every integer point; tighter relaxation).
// LP bounds are widened by a small tolerance so a simplex round-off can never cut off a point.
//
// Usage:
//   ReluEncoding enc;
//   ReluEncodingSummary s = EncodeReluNetwork(net, u_columns, ReluEncodingOptions{}, &model, &enc);
//   if (!s.IsUsable()) ...;
//   for (auto [j, c] : enc.output_terms) model.AddCost(j, -lambda * c);   // minimise −λ·Q
#pragma once

#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "engine/milp/milp_model.h"
#include "engine/nn/relu_network.h"

namespace safetune {

struct ReluEncodingOptions {
  bool lp_bound_tightening = true;  // step 2 above
  // Step 3: columns of the one-hot binaries b_g (size G) and the input value at each grid point
  // (input_size × G). Empty = not a grid. When set, Σ_g b_g = 1 must hold in the model and the
  // input columns must equal Σ_g b_g a_g (the caller's rows); bounds come from enumeration.
  std::vector<int> grid_selector_columns;
  Eigen::MatrixXd grid_points;
  bool grid_phase_rows = true;        // add δ = Σ_g [v(a_g) > 0] b_g rows (grid only)
  bool grid_phase_continuous = true;  // with phase rows, declare δ continuous (implied integral)
  std::string name_prefix = "q";      // column/row names start with this
  bool IsValid(std::string* why) const;
};

struct ReluEncoding {
  // Per hidden layer k and neuron j: the column of h_{k,j} (−1 when stably inactive) and of its
  // binary δ_{k,j} (−1 when stable).
  std::vector<std::vector<int>> h_columns;
  std::vector<std::vector<int>> delta_columns;
  std::vector<Eigen::VectorXd> lower, upper;  // proven pre-activation bounds, per hidden layer
  std::vector<int> input_columns;
  // Per hidden layer and neuron: the rows h >= v, h <= v − L(1−δ), h <= Uδ (−1 when stable).
  std::vector<std::vector<int>> ge_rows, le_rows, ub_rows;
  // q = Σ coefficient * x[column] + output_constant.
  std::vector<std::pair<int, double>> output_terms;
  double output_constant = 0.0;
  // Bounds on q implied by the last layer's bounds (interval arithmetic).
  double output_lower = 0.0, output_upper = 0.0;
};

enum class ReluEncodingStatus { kOk = 0, kInvalidInput = 1, kBoundSolveFailed = 2 };
std::string ToString(ReluEncodingStatus s);

struct ReluEncodingSummary {
  ReluEncodingStatus status = ReluEncodingStatus::kOk;
  std::string message;
  int num_neurons = 0;
  int num_unstable_interval = 0;  // unstable after interval arithmetic
  int num_unstable = 0;           // unstable after all tightening = number of binaries δ
  int num_bound_lps = 0;
  double seconds = 0.0;
  bool IsUsable() const { return status == ReluEncodingStatus::kOk; }
  std::string BriefReport() const;
};

// Appends the encoding of `net` on the input columns `inputs` (size net.input_size(); each must
// have finite bounds in *model). Does not take ownership of anything; fills *encoding.
ReluEncodingSummary EncodeReluNetwork(const ReluNetwork& net, const std::vector<int>& inputs,
                                      const ReluEncodingOptions& options, MilpModel* model,
                                      ReluEncoding* encoding);

// Optimality-based bound tightening, after the caller has added a row that cuts the objective
// off at a known feasible value ("objective <= value of an incumbent + tolerance"). Every
// still-unstable neuron's bounds are re-optimised over the LP relaxation of the whole model
// (which now excludes everything worse than the incumbent), `passes` times. A neuron found stable
// keeps its rows and gets δ fixed (0: h = 0 and the row h >= v then forces v <= 0; 1: h = v), so
// any point outside the region the bounds hold on becomes infeasible rather than mis-encoded:
// every feasible point of the model stays exactly encoded and the optimum is unchanged. Updates
// the big-M coefficients and bounds in *model and *encoding.
ReluEncodingSummary TightenReluEncodingWithCutoff(const ReluNetwork& net, int passes,
                                                  MilpModel* model, ReluEncoding* encoding);

// Completes a MILP point from the inputs alone: sets every h and δ column of `encoding` in *x
// from a forward pass at u (x must already hold u in the input columns). Used for incumbents and
// in tests.
void CompleteReluPoint(const ReluNetwork& net, const ReluEncoding& encoding,
                       const Eigen::VectorXd& u, Eigen::VectorXd* x);

}  // namespace safetune
