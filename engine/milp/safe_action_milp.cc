#include "engine/milp/safe_action_milp.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <random>
#include <set>

#include "engine/common/seconds.h"
#include "engine/safety/normal.h"

namespace safetune {

std::string ToString(ProposalStatus s) {
  switch (s) {
    case ProposalStatus::kOptimal: return "optimal";
    case ProposalStatus::kTimeLimit: return "time_limit";
    case ProposalStatus::kInfeasible: return "infeasible";
    case ProposalStatus::kInvalidInput: return "invalid_input";
    case ProposalStatus::kSolverError: return "solver_error";
  }
  return "unknown";
}

bool FromString(const std::string& s, ProposalStatus* out) {
  for (ProposalStatus v :
       {ProposalStatus::kOptimal, ProposalStatus::kTimeLimit, ProposalStatus::kInfeasible,
        ProposalStatus::kInvalidInput, ProposalStatus::kSolverError}) {
    if (ToString(v) == s) {
      *out = v;
      return true;
    }
  }
  return false;
}

std::string ProposalCommon::BriefReport() const {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s: Q=%.9g Qbar=%.6g objective=%.9g prob_term=%.6g %.1f ms",
                ToString(status).c_str(), q, q_bar, objective, prob_term, seconds * 1e3);
  std::string s = buf;
  if (!binding.empty()) s += " binding=" + binding;
  if (!message.empty()) s += " (" + message + ")";
  return s + "; solver " + solver.BriefReport();
}

bool SafeMilpOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (!solver.IsValid(why)) return false;
  if (incumbent_samples < 0) return fail("incumbent_samples must be >= 0");
  if (q_bar_samples < 1) return fail("q_bar_samples must be >= 1");
  if (max_sample_draws < 0) return fail("max_sample_draws must be >= 0");
  if (local_search_evaluations < 0) return fail("local_search_evaluations must be >= 0");
  if (cutoff_tightening_passes < 0) return fail("cutoff_tightening_passes must be >= 0");
  if (domain_split_depth < 0 || domain_split_depth > 10)
    return fail("domain_split_depth must be in [0, 10]");
  if (!(verify_tolerance > 0.0) || !std::isfinite(verify_tolerance))
    return fail("verify_tolerance must be finite and > 0");
  if (!(feasibility_tolerance > 0.0) || !std::isfinite(feasibility_tolerance))
    return fail("feasibility_tolerance must be finite and > 0");
  return true;
}

MilpSolverOptions SafeMilpSolverDefaults() {
  MilpSolverOptions o;
  o.strong_candidates = 5;
  o.trust_before = 1;
  return o;
}

SafeMilpOptions GridMilpDefaults() {
  SafeMilpOptions o;
  o.solver.strong_candidates = 0;
  o.solver.trust_before = 0;
  return o;
}

namespace {

// A step that ends the proposal: the status and the message it returns with.
struct Failure {
  ProposalStatus status;
  std::string message;
};

// Ends a proposal call: its status, message and the call's wall clock, set in one place for
// every return of ProposeGridSetting and ProposeActionSequence.
template <typename Proposal>
class ProposalFinisher {
 public:
  explicit ProposalFinisher(Proposal* out) : out_(out), start_(std::chrono::steady_clock::now()) {}
  Proposal operator()(ProposalStatus s, std::string msg) const {
    out_->status = s;
    out_->message = std::move(msg);
    out_->seconds = Seconds(start_);
    return *out_;
  }
  Proposal operator()(const Failure& f) const { return (*this)(f.status, f.message); }

 private:
  Proposal* out_;
  std::chrono::steady_clock::time_point start_;
};

// "a,b,c" in the set's (sorted) order.
std::string JoinFamilies(const std::set<std::string>& families) {
  std::string s;
  for (const std::string& f : families) s += (s.empty() ? "" : ",") + f;
  return s;
}

bool Close(double a, double b, double tol) { return std::abs(a - b) <= tol * (1.0 + std::abs(a)); }

double OutputValue(const ReluEncoding& enc, const Eigen::VectorXd& x) {
  double q = enc.output_constant;
  for (const auto& [j, c] : enc.output_terms) q += c * x(j);
  return q;
}

// Puts −λ1 (Q − Q̄) into the (minimised) objective.
void AddQObjective(const ReluEncoding& enc, double lambda1, double q_bar, MilpModel* model) {
  for (const auto& [j, c] : enc.output_terms) model->AddCost(j, -lambda1 * c);
  model->set_objective_offset(model->objective_offset() - lambda1 * (enc.output_constant - q_bar));
}

void FillModelStats(const MilpModel& m, ProposalCommon* p) {
  p->num_variables = m.num_variables();
  p->num_rows = m.num_rows();
  p->num_binaries = m.num_integer_variables();
}

}  // namespace

// ------------------------------------------------------------------------------------------------
// Grid (ADMETS)

GridProposal ProposeGridSetting(const ReluNetwork& net, const GridSafetySpec& spec, double lambda1,
                                const MilpSolver& solver, const SafeMilpOptions& options) {
  if (net.input_size() != 1) {
    GridProposal out;
    out.status = ProposalStatus::kInvalidInput;
    out.message = "network: the grid form without inputs needs a network with one input";
    return out;
  }
  return ProposeGridSetting(net, spec, Eigen::MatrixXd(spec.grid.transpose()), lambda1, solver,
                            options);
}

namespace {

// The grid case's sample step: Q at every allowed point by forward passes, Q̄ (their mean), and
// with grid_incumbent the best allowed point, handed to CBC as a cutoff.
struct GridEnumeration {
  double q_bar = 0.0;
  int incumbent = -1;  // grid index, −1 when grid_incumbent is off
  double incumbent_objective = -std::numeric_limits<double>::infinity();
};

GridEnumeration EnumerateGrid(const ReluNetwork& net, const GridSafetyTable& table,
                              const Eigen::MatrixXd& inputs, double lambda1,
                              const SafeMilpOptions& options) {
  GridEnumeration e;
  std::vector<double> q_allowed;
  q_allowed.reserve(table.allowed.size());
  double q_sum = 0.0;
  for (int g : table.allowed) {
    q_allowed.push_back(net.Evaluate(inputs.col(g)));
    q_sum += q_allowed.back();
  }
  e.q_bar = q_sum / static_cast<double>(table.allowed.size());
  for (std::size_t k = 0; options.grid_incumbent && k < table.allowed.size(); ++k) {
    const double v = lambda1 * (q_allowed[k] - e.q_bar) + table.prob_safe(table.allowed[k]);
    if (e.incumbent < 0 || v > e.incumbent_objective) {
      e.incumbent = table.allowed[k];
      e.incumbent_objective = v;
    }
  }
  return e;
}

// The grid MILP and the solver options for it.
struct GridMilp {
  MilpModel model;
  std::vector<int> x_cols;  // the network's inputs
  std::vector<int> b_cols;  // per grid point: its binary, −1 when excluded
  std::vector<int> selectors;
  ReluEncoding enc;
  MilpSolverOptions sopt;
};

// Columns: one binary per allowed grid point (excluded points have no column: b_g = 0), and
// x_i = Σ_g b_g inputs(i, g), the network's inputs, exact because the b_g are one-hot.
void AddGridSelection(const GridSafetyTable& table, const Eigen::MatrixXd& inputs, GridMilp* m) {
  MilpModel& model = m->model;
  const int n_in = static_cast<int>(inputs.rows());
  m->x_cols.assign(static_cast<std::size_t>(n_in), -1);
  for (int i = 0; i < n_in; ++i) {
    double lo = inputs(i, table.allowed.front()), hi = lo;
    for (int g : table.allowed) {
      lo = std::min(lo, inputs(i, g));
      hi = std::max(hi, inputs(i, g));
    }
    m->x_cols[static_cast<std::size_t>(i)] =
        model.AddVariable(lo, hi, false, n_in == 1 ? std::string("a") : "x" + std::to_string(i));
  }
  m->b_cols.assign(static_cast<std::size_t>(inputs.cols()), -1);
  std::vector<std::pair<int, double>> onehot;
  std::vector<std::vector<std::pair<int, double>>> links(static_cast<std::size_t>(n_in));
  for (int i = 0; i < n_in; ++i)
    links[static_cast<std::size_t>(i)] = {{m->x_cols[static_cast<std::size_t>(i)], 1.0}};
  for (int g : table.allowed) {
    // Maximise Σ b_g Φ(...): cost −Φ on b_g.
    const int c = model.AddVariable(0.0, 1.0, true, "b" + std::to_string(g), -table.prob_safe(g));
    m->b_cols[static_cast<std::size_t>(g)] = c;
    m->selectors.push_back(c);
    onehot.push_back({c, 1.0});
    for (int i = 0; i < n_in; ++i)
      if (inputs(i, g) != 0.0) links[static_cast<std::size_t>(i)].push_back({c, -inputs(i, g)});
  }
  model.AddRow(onehot, 1.0, 1.0, "onehot");
  for (int i = 0; i < n_in; ++i)
    model.AddRow(links[static_cast<std::size_t>(i)], 0.0, 0.0,
                 n_in == 1 ? std::string("a_link") : "x" + std::to_string(i) + "_link");
}

// The build step: selection, the network's encoding over the allowed points, the objective, and
// the solver options (cutoff from the incumbent, grid binaries branched first).
std::optional<Failure> BuildGridMilp(const ReluNetwork& net, const GridSafetyTable& table,
                                     const Eigen::MatrixXd& inputs, double lambda1,
                                     const SafeMilpOptions& options, const GridEnumeration& e,
                                     GridMilp* m, GridProposal* out) {
  AddGridSelection(table, inputs, m);
  Eigen::MatrixXd points(inputs.rows(), static_cast<Eigen::Index>(table.allowed.size()));
  for (std::size_t k = 0; k < table.allowed.size(); ++k)
    points.col(static_cast<Eigen::Index>(k)) = inputs.col(table.allowed[k]);
  ReluEncodingOptions enc_opt;
  enc_opt.lp_bound_tightening = options.lp_bound_tightening;
  enc_opt.grid_selector_columns = m->selectors;
  enc_opt.grid_points = points;
  enc_opt.grid_phase_rows = options.grid_phase_rows;
  out->encoding = EncodeReluNetwork(net, m->x_cols, enc_opt, &m->model, &m->enc);
  if (!out->encoding.IsUsable())
    return Failure{ProposalStatus::kSolverError, "encoding: " + out->encoding.message};
  AddQObjective(m->enc, lambda1, e.q_bar, &m->model);
  FillModelStats(m->model, out);
  if (options.want_lp_text) out->lp_text = ToLpString(m->model);

  m->sopt = options.solver;
  m->sopt.cutoff = std::numeric_limits<double>::quiet_NaN();
  if (options.grid_incumbent)
    m->sopt.cutoff = -e.incumbent_objective + 1e-7 * (1.0 + std::abs(e.incumbent_objective));
  m->sopt.priorities.clear();
  if (options.branch_on_grid_first) {
    m->sopt.priorities.assign(m->model.num_variables(), 2);
    for (int c : m->selectors) m->sopt.priorities[c] = 1;
  }
  return std::nullopt;
}

// The MILP point to verify: CBC's, or the incumbent completed by a forward pass when CBC proved
// that nothing beats it (infeasible under the cutoff).
std::optional<Failure> GridAnswer(const ReluNetwork& net, const Eigen::MatrixXd& inputs,
                                  const SafeMilpOptions& options, const GridEnumeration& e,
                                  const GridMilp& m, const MilpResult& r, Eigen::VectorXd* x,
                                  ProposalStatus* status, std::string* note) {
  *status = ProposalStatus::kOptimal;
  if (r.has_solution) {
    *x = r.x;
    if (r.model_status != MilpModelStatus::kOptimal) {
      *status = ProposalStatus::kTimeLimit;
      *note = r.message;
    }
    return std::nullopt;
  }
  if (options.grid_incumbent && r.model_status == MilpModelStatus::kInfeasible) {
    *x = Eigen::VectorXd::Zero(m.model.num_variables());
    (*x)(m.b_cols[static_cast<std::size_t>(e.incumbent)]) = 1.0;
    for (std::size_t i = 0; i < m.x_cols.size(); ++i)
      (*x)(m.x_cols[i]) = inputs(static_cast<Eigen::Index>(i), e.incumbent);
    CompleteReluPoint(net, m.enc, inputs.col(e.incumbent), x);
    std::string where;
    if (m.model.MaxViolation(*x, &where) > 1e-6)
      return Failure{ProposalStatus::kSolverError, "the incumbent violates the MILP's " + where};
    *note = "CBC proved that no allowed point beats the incumbent";
    return std::nullopt;
  }
  if (r.model_status == MilpModelStatus::kInfeasible)
    return Failure{ProposalStatus::kSolverError,
                   "MILP reported infeasible although grid points are allowed"};
  return Failure{ProposalStatus::kSolverError,
                 "no solution (" + ToString(r.model_status) + ": " + r.message + ")"};
}

// The verify step: one allowed grid binary is 1, the inputs are that point's, and the forward
// pass and the objective match the MILP's. Fills the answer's fields.
std::optional<Failure> VerifyGrid(const ReluNetwork& net, const GridSafetySpec& spec,
                                  const GridSafetyTable& table, const Eigen::MatrixXd& inputs,
                                  double lambda1, const SafeMilpOptions& options, const GridMilp& m,
                                  const MilpResult& r, const Eigen::VectorXd& x,
                                  GridProposal* out) {
  const auto b = [&](int g) { return x(m.b_cols[static_cast<std::size_t>(g)]); };
  int g = -1;
  for (int k : table.allowed)
    if (g < 0 || b(k) > b(g)) g = k;
  if (!Close(b(g), 1.0, 1e-6))
    return Failure{ProposalStatus::kSolverError, "verification: no grid binary is 1"};
  if (!table.IsAllowed(g))
    return Failure{ProposalStatus::kSolverError, "verification: chosen grid point is excluded"};
  for (std::size_t i = 0; i < m.x_cols.size(); ++i)
    if (!Close(x(m.x_cols[i]), inputs(static_cast<Eigen::Index>(i), g), options.verify_tolerance))
      return Failure{ProposalStatus::kSolverError,
                     "verification: the network's inputs do not equal the grid point's"};
  out->grid_index = g;
  out->setting = spec.grid(g);
  out->q = net.Evaluate(inputs.col(g));
  out->prob_safe = table.prob_safe(g);
  out->prob_term = table.prob_safe(g);
  out->objective = lambda1 * (out->q - out->q_bar) + out->prob_term;
  const double q_milp = OutputValue(m.enc, x);
  if (!Close(out->q, q_milp, options.verify_tolerance))
    return Failure{ProposalStatus::kSolverError,
                   "verification: forward pass Q=" + std::to_string(out->q) +
                       " but MILP Q=" + std::to_string(q_milp)};
  const double milp_objective = r.has_solution ? -r.objective : -m.model.Objective(x);
  if (!Close(out->objective, milp_objective, options.verify_tolerance))
    return Failure{ProposalStatus::kSolverError, "verification: objective mismatch"};
  return std::nullopt;
}

// Which families stop the setting from moving to a neighbouring grid point (the safety family
// is the table's own IsSafe: declared or certified).
std::string GridBinding(const GridSafetyTable& table, int g) {
  const int G = static_cast<int>(table.hard_ok.size());
  std::set<std::string> fam;
  for (int nb : {g - 1, g + 1}) {
    if (nb < 0 || nb >= G) continue;
    if (!table.IsSafe(nb)) fam.insert("chance");
    if (!table.hard_ok[nb]) fam.insert("hard_limit");
    if (!table.step_ok[nb]) fam.insert("max_step");
  }
  return JoinFamilies(fam);
}

std::optional<Failure> ValidateGridRequest(const ReluNetwork& net, const GridSafetySpec& spec,
                                           const Eigen::MatrixXd& inputs, double lambda1,
                                           const SafeMilpOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Failure{ProposalStatus::kInvalidInput, "options: " + why};
  if (!spec.IsValid(&why)) return Failure{ProposalStatus::kInvalidInput, "safety: " + why};
  if (!net.IsValid(&why)) return Failure{ProposalStatus::kInvalidInput, "network: " + why};
  const int G = static_cast<int>(spec.grid.size());
  if (inputs.rows() != net.input_size() || inputs.cols() != G)
    return Failure{ProposalStatus::kInvalidInput,
                   "inputs: need one column per grid point (" + std::to_string(G) +
                       ") and one row per network input (" + std::to_string(net.input_size()) +
                       "), got " + std::to_string(inputs.rows()) + " x " +
                       std::to_string(inputs.cols())};
  if (!inputs.allFinite()) return Failure{ProposalStatus::kInvalidInput, "inputs must be finite"};
  if (!std::isfinite(lambda1))
    return Failure{ProposalStatus::kInvalidInput, "lambda1 must be finite"};
  return std::nullopt;
}

}  // namespace

GridProposal ProposeGridSetting(const ReluNetwork& net, const GridSafetySpec& spec,
                                const Eigen::MatrixXd& inputs, double lambda1,
                                const MilpSolver& solver, const SafeMilpOptions& options) {
  GridProposal out;
  const ProposalFinisher<GridProposal> finish(&out);
  if (auto f = ValidateGridRequest(net, spec, inputs, lambda1, options)) return finish(*f);
  const GridSafetyTable table = EvaluateGridSafety(spec);
  if (table.allowed.empty()) {
    out.binding = table.InfeasibleFamily();
    return finish(ProposalStatus::kInfeasible, table.Diagnose());
  }
  const GridEnumeration e = EnumerateGrid(net, table, inputs, lambda1, options);
  out.q_bar = e.q_bar;
  GridMilp m;
  if (auto f = BuildGridMilp(net, table, inputs, lambda1, options, e, &m, &out)) return finish(*f);
  out.solver = solver.Solve(m.model, m.sopt);
  if (out.solver.call_status != MilpCallStatus::kOk)
    return finish(ProposalStatus::kSolverError, "solver: " + out.solver.message);
  Eigen::VectorXd x;
  ProposalStatus status = ProposalStatus::kOptimal;
  std::string note;
  if (auto f = GridAnswer(net, inputs, options, e, m, out.solver, &x, &status, &note))
    return finish(*f);
  if (auto f = VerifyGrid(net, spec, table, inputs, lambda1, options, m, out.solver, x, &out))
    return finish(*f);
  out.verified = true;
  out.binding = GridBinding(table, out.grid_index);
  return finish(status, note);
}

// ------------------------------------------------------------------------------------------------
// Continuous sequence (aircraft)

namespace {

// HighestFeasibleLevel for many U of one spec: z-scores once, levels from the most rewarded down.
class LevelChecker {
 public:
  explicit LevelChecker(const LinearizedChanceSpec& spec) : spec_(spec), z_(spec.ZScores()) {
    for (int k = 0; k < static_cast<int>(spec.confidence_levels.size()); ++k) order_.push_back(k);
    std::stable_sort(order_.begin(), order_.end(), [&](int a, int b) {
      return NormalQuantile(spec.confidence_levels[a]) > NormalQuantile(spec.confidence_levels[b]);
    });
  }
  int Highest(const Eigen::VectorXd& U) const {
    const Eigen::VectorXd mean = spec_.MeanDeviation(U);
    const Eigen::VectorXd spread = spec_.SpreadBound(U);
    for (int k : order_)
      if (spec_.MarginFrom(mean, spread, z_.col(k), nullptr) >= 0.0) return k;
    return -1;
  }

 private:
  const LinearizedChanceSpec& spec_;
  Eigen::MatrixXd z_;
  std::vector<int> order_;
};

}  // namespace

int HighestFeasibleLevel(const LinearizedChanceSpec& spec, const Eigen::VectorXd& U) {
  return LevelChecker(spec).Highest(U);
}

std::vector<FeasibleDraw> DrawFeasibleSequences(const ActionLimits& limits,
                                                const LinearizedChanceSpec* chance, int wanted,
                                                int max_draws, std::mt19937_64* rng) {
  std::vector<FeasibleDraw> draws;
  std::optional<LevelChecker> checker;
  if (chance != nullptr) checker.emplace(*chance);
  Eigen::VectorXd U;
  for (int t = 0; t < max_draws && static_cast<int>(draws.size()) < wanted; ++t) {
    if (!SampleWithinLimits(limits, rng, &U)) break;
    if (limits.A.rows() > 0 && (limits.A * U - limits.c).maxCoeff() > 0.0) continue;
    int level = 0;
    if (checker && (level = checker->Highest(U)) < 0) continue;
    draws.push_back({U, level});
  }
  return draws;
}

FeasibleDraw PatternSearch(const std::function<double(const Eigen::VectorXd&, int)>& score,
                           const ActionLimits& limits, const LinearizedChanceSpec* chance,
                           const FeasibleDraw& start, int evaluations, double* value) {
  FeasibleDraw best = start;
  std::optional<LevelChecker> checker;
  if (chance != nullptr) checker.emplace(*chance);
  double f0 = score(start.action, start.level);
  Eigen::VectorXd step = 0.25 * (limits.upper - limits.lower);
  const int m = limits.num_controls();
  int evals = 0;
  while (evals < evaluations && step.maxCoeff() > 1e-5) {
    bool improved = false;
    for (int j = 0; j < limits.dimension() && evals < evaluations; ++j) {
      for (double dir : {1.0, -1.0}) {
        Eigen::VectorXd y = best.action;
        y(j) += dir * step(j % m);
        ++evals;
        if (ActionLimitsViolation(limits, y, nullptr) > 0.0) continue;
        int lv = 0;
        if (checker && (lv = checker->Highest(y)) < 0) continue;
        const double f = score(y, lv);
        if (f > f0) {
          best = {y, lv};
          f0 = f;
          improved = true;
          break;
        }
      }
    }
    if (!improved) step *= 0.5;
  }
  if (value != nullptr) *value = f0;
  return best;
}

namespace {

// Names the family that leaves no feasible sequence (called only when the MILP is infeasible).
std::string DiagnoseSequence(const ActionLimits& limits, const LinearizedChanceSpec* chance,
                             const MilpSolver& solver, const MilpSolverOptions& sopt,
                             std::string* message) {
  MilpModel hard;
  std::vector<int> u;
  if (!AddActionVariables(limits, &hard, &u)) {
    *message = "the box and max_step leave no value for some control";
    return "hard_limit+max_step";
  }
  MilpSolverOptions o = sopt;
  o.priorities.clear();
  o.cutoff = std::numeric_limits<double>::quiet_NaN();
  MilpResult r = solver.Solve(hard, o);
  if (r.model_status == MilpModelStatus::kInfeasible) {
    *message = "the hard limits (box, rate limits, max step, linear rows) admit no action";
    return "hard_limit";
  }
  if (chance != nullptr && chance->norm == SafeRegionNorm::kL1) {
    // One joint row: the dimensions do not separate.
    *message = "no action satisfies the L1 sphere-of-safety chance constraint (" +
               std::to_string(chance->num_constrained()) +
               " dimensions, union bound) within the hard limits";
    return "chance";
  }
  if (chance != nullptr) {
    // Per dimension, at the weakest level.
    std::string dims;
    for (Eigen::Index d = 0; d < chance->x_t.size(); ++d) {
      if (std::isinf(chance->radius(d))) continue;
      LinearizedChanceSpec one = *chance;
      for (Eigen::Index e = 0; e < one.radius.size(); ++e)
        if (e != d) one.radius(e) = std::numeric_limits<double>::infinity();
      MilpModel m;
      AddActionVariables(limits, &m, &u);
      LinearizedChanceEncoding enc;
      AddLinearizedChanceConstraints(one, u, &m, &enc);
      if (solver.Solve(m, o).model_status == MilpModelStatus::kInfeasible)
        dims += (dims.empty() ? "" : ",") + std::to_string(d);
    }
    *message = dims.empty()
                   ? "no action satisfies all chance constraints together within the hard limits"
                   : "no action satisfies the chance constraint of state dimension(s) " + dims +
                         " within the hard limits";
    return "chance";
  }
  *message = "infeasible";
  return "unknown";
}

}  // namespace

namespace {

double LevelReward(const LinearizedChanceSpec* chance, int level) {
  return chance == nullptr ? 0.0
                           : chance->lambda * NormalQuantile(chance->confidence_levels[level]);
}

// The sample and search steps' result: seeded feasible draws with Q and the chance level at each,
// Q̄ over the first q_bar_samples of them, and the incumbent: the best of the first
// incumbent_samples, improved by the pattern search (appended as the last draw).
struct SequenceSamples {
  std::vector<Eigen::VectorXd> draws;
  std::vector<double> q;
  std::vector<int> level;
  int q_bar_samples = 0;
  double q_bar = 0.0;
  int best = -1;  // index of the incumbent in draws, −1 when there is none
  double best_objective = -std::numeric_limits<double>::infinity();
};

SequenceSamples SampleSequences(const ReluNetwork& net, const ActionLimits& limits,
                                const LinearizedChanceSpec* chance, double lambda1,
                                const SafeMilpOptions& options) {
  SequenceSamples s;
  std::mt19937_64 rng(options.seed);
  const int wanted = std::max(options.q_bar_samples, options.incumbent_samples);
  for (FeasibleDraw& d :
       DrawFeasibleSequences(limits, chance, wanted, options.max_sample_draws, &rng)) {
    s.q.push_back(net.Evaluate(d.action));
    s.level.push_back(d.level);
    s.draws.push_back(std::move(d.action));
  }
  const int nq = std::min<int>(options.q_bar_samples, static_cast<int>(s.draws.size()));
  for (int i = 0; i < nq; ++i) s.q_bar += s.q[i] / nq;
  s.q_bar_samples = nq;
  const int ni = std::min<int>(options.incumbent_samples, static_cast<int>(s.draws.size()));
  for (int i = 0; i < ni; ++i) {
    const double obj = lambda1 * (s.q[i] - s.q_bar) + LevelReward(chance, s.level[i]);
    if (obj > s.best_objective) {
      s.best_objective = obj;
      s.best = i;
    }
  }
  return s;
}

// The search step: pattern search from the best draw (coordinate moves that stay feasible and
// improve); the result becomes the incumbent.
void SearchIncumbent(const ReluNetwork& net, const ActionLimits& limits,
                     const LinearizedChanceSpec* chance, double lambda1,
                     const SafeMilpOptions& options, SequenceSamples* s) {
  if (s->best < 0 || options.local_search_evaluations <= 0) return;
  const double q_bar = s->q_bar;
  const FeasibleDraw found = PatternSearch(
      [&](const Eigen::VectorXd& y, int lv) {
        return lambda1 * (net.Evaluate(y) - q_bar) + LevelReward(chance, lv);
      },
      limits, chance, {s->draws[s->best], s->level[s->best]}, options.local_search_evaluations,
      &s->best_objective);
  s->draws.push_back(found.action);
  s->q.push_back(net.Evaluate(found.action));
  s->level.push_back(found.level);
  s->best = static_cast<int>(s->draws.size()) - 1;
}

// A sub-box of U's columns (input-domain splitting).
struct Box {
  Eigen::VectorXd lower, upper;
  bool Contains(const Eigen::VectorXd& U) const {
    return (U.array() >= lower.array()).all() && (U.array() <= upper.array()).all();
  }
};

// The box halved `depth` times, each time every box along its widest side (ties: the first).
std::vector<Box> SplitDomain(const Box& full, int depth) {
  std::vector<Box> boxes = {full};
  for (int level = 0; level < depth; ++level) {
    std::vector<Box> next;
    for (const Box& b : boxes) {
      Eigen::Index j = 0;
      (b.upper - b.lower).maxCoeff(&j);
      const double mid = 0.5 * (b.lower(j) + b.upper(j));
      Box lo = b, hi = b;
      lo.upper(j) = mid;
      hi.lower(j) = mid;
      next.push_back(lo);
      next.push_back(hi);
    }
    boxes = std::move(next);
  }
  return boxes;
}

// The sequence MILP and the solver options for it.
struct SequenceMilp {
  MilpModel model;
  std::vector<int> u_cols;
  LinearizedChanceEncoding cenc;
  ReluEncoding enc;
  MilpSolverOptions sopt;
};

// The build step: U's columns and hard limits, the chance rows, the network's encoding, the
// objective, and the solver options (cutoff at the incumbent, optional re-tightening under it,
// optional priorities).
Eigen::VectorXd CompleteSequencePoint(const ReluNetwork& net, const LinearizedChanceSpec* chance,
                                      const SequenceMilp& m, const Eigen::VectorXd& U, int level);

// `box` (may be null: the whole domain) narrows U's column bounds before the encoding.
std::optional<Failure> BuildSequenceMilp(const ReluNetwork& net, const ActionLimits& limits,
                                         const LinearizedChanceSpec* chance, double lambda1,
                                         const SafeMilpOptions& options, const SequenceSamples& s,
                                         const Box* box, SequenceMilp* m, SequenceProposal* out) {
  MilpModel& model = m->model;
  if (!AddActionVariables(limits, &model, &m->u_cols)) {
    out->binding = "hard_limit+max_step";
    return Failure{ProposalStatus::kInfeasible,
                   "the box and max_step leave no value for some control"};
  }
  for (std::size_t j = 0; box != nullptr && j < m->u_cols.size(); ++j) {
    MilpVariable& v = model.mutable_variable(m->u_cols[j]);
    v.lower = std::max(v.lower, box->lower(static_cast<Eigen::Index>(j)));
    v.upper = std::min(v.upper, box->upper(static_cast<Eigen::Index>(j)));
  }
  if (chance != nullptr) AddLinearizedChanceConstraints(*chance, m->u_cols, &model, &m->cenc);
  ReluEncodingOptions enc_opt;
  enc_opt.lp_bound_tightening = options.lp_bound_tightening;
  out->encoding = EncodeReluNetwork(net, m->u_cols, enc_opt, &model, &m->enc);
  if (!out->encoding.IsUsable())
    return Failure{ProposalStatus::kSolverError, "encoding: " + out->encoding.message};
  AddQObjective(m->enc, lambda1, s.q_bar, &model);
  MilpSolverOptions& sopt = m->sopt;
  sopt = options.solver;
  sopt.priorities.clear();
  sopt.cutoff = std::numeric_limits<double>::quiet_NaN();
  if (s.best >= 0) {
    sopt.cutoff = -s.best_objective + 1e-7 * (1.0 + std::abs(s.best_objective));
    if (options.cutoff_tightening_passes > 0) {
      std::vector<std::pair<int, double>> obj;
      for (int j = 0; j < model.num_variables(); ++j)
        if (model.variable(j).cost != 0.0) obj.push_back({j, model.variable(j).cost});
      model.AddRow(obj, -kMilpInfinity, sopt.cutoff - model.objective_offset(), "cutoff");
      const ReluEncodingSummary t =
          TightenReluEncodingWithCutoff(net, options.cutoff_tightening_passes, &model, &m->enc);
      out->encoding.num_unstable = t.num_unstable;
      out->encoding.num_bound_lps += t.num_bound_lps;
      out->encoding.seconds += t.seconds;
    }
  }
  if (options.warm_start && s.best >= 0 && (box == nullptr || box->Contains(s.draws[s.best])))
    sopt.initial_solution =
        CompleteSequencePoint(net, chance, *m, s.draws[s.best], s.level[s.best]);
  FillModelStats(model, out);
  if (options.want_lp_text) out->lp_text = ToLpString(model);
  if (options.branch_by_layer) {
    sopt.priorities.assign(model.num_variables(), 1000);
    for (int c : m->cenc.level_columns) sopt.priorities[c] = 1;
    for (std::size_t k = 0; k < m->enc.delta_columns.size(); ++k)
      for (int c : m->enc.delta_columns[k])
        if (c >= 0) sopt.priorities[c] = 2 + static_cast<int>(k);
  }
  return std::nullopt;
}

// The sampled incumbent as a full MILP point: U, the network's h and δ by a forward pass, and
// the chance encoding's U⁺, U⁻, level and |m_d| columns.
Eigen::VectorXd CompleteSequencePoint(const ReluNetwork& net, const LinearizedChanceSpec* chance,
                                      const SequenceMilp& m, const Eigen::VectorXd& U, int level) {
  Eigen::VectorXd x = Eigen::VectorXd::Zero(m.model.num_variables());
  for (std::size_t j = 0; j < m.u_cols.size(); ++j)
    x(m.u_cols[j]) = U(static_cast<Eigen::Index>(j));
  CompleteReluPoint(net, m.enc, U, &x);
  if (chance == nullptr) return x;
  for (std::size_t j = 0; j < m.u_cols.size(); ++j) {
    const Eigen::Index i = static_cast<Eigen::Index>(j);
    const double c = chance->u_center.size() != 0 ? chance->u_center(i) : 0.0;
    x(m.cenc.pos_columns[j]) = std::max(0.0, U(i) - c);
    x(m.cenc.neg_columns[j]) = std::max(0.0, c - U(i));
  }
  x(m.cenc.level_columns[level]) = 1.0;
  if (!m.cenc.abs_columns.empty()) {
    const Eigen::VectorXd mean = chance->MeanDeviation(U);
    for (std::size_t d = 0; d < m.cenc.abs_columns.size(); ++d)
      if (m.cenc.abs_columns[d] >= 0)
        x(m.cenc.abs_columns[d]) = std::abs(mean(static_cast<Eigen::Index>(d)));
  }
  return x;
}

// The MILP vector to verify: CBC's, or the best draw completed by a forward pass when CBC proved
// that nothing beats it (infeasible under the cutoff) or ran out of time first. Without either,
// the failure: infeasible (with the family diagnosed), a time limit without any action, or a
// solver error.
std::optional<Failure> SequenceAnswer(const ReluNetwork& net, const ActionLimits& limits,
                                      const LinearizedChanceSpec* chance, const MilpSolver& solver,
                                      const SequenceSamples& s, const SequenceMilp& m,
                                      const MilpResult& r, Eigen::VectorXd* x,
                                      ProposalStatus* status, std::string* note,
                                      std::string* binding) {
  *status = ProposalStatus::kOptimal;
  if (r.has_solution) {
    *x = r.x;
    if (r.model_status != MilpModelStatus::kOptimal) {
      *status = ProposalStatus::kTimeLimit;
      *note = r.message;
    }
    return std::nullopt;
  }
  if (s.best >= 0 && (r.model_status == MilpModelStatus::kInfeasible ||
                      r.model_status == MilpModelStatus::kTimeLimit)) {
    *x = CompleteSequencePoint(net, chance, m, s.draws[s.best], s.level[s.best]);
    if (r.model_status == MilpModelStatus::kInfeasible) {
      *note = "the best sampled action is optimal (nothing beats it)";
    } else {
      *status = ProposalStatus::kTimeLimit;
      *note = "time limit; best sampled action";
    }
    std::string where;
    if (m.model.MaxViolation(*x, &where) > 1e-6)
      return Failure{ProposalStatus::kSolverError, "sampled incumbent violates " + where};
    return std::nullopt;
  }
  if (r.model_status == MilpModelStatus::kInfeasible) {
    std::string msg;
    *binding = DiagnoseSequence(limits, chance, solver, m.sopt, &msg);
    return Failure{ProposalStatus::kInfeasible, msg};
  }
  if (r.model_status == MilpModelStatus::kTimeLimit)
    return Failure{ProposalStatus::kTimeLimit, "time limit before any feasible action was found"};
  return Failure{ProposalStatus::kSolverError,
                 "no solution (" + ToString(r.model_status) + ": " + r.message + ")"};
}

// U's column bounds (box ∩ max step) as a Box; nullopt when some interval is empty.
std::optional<Box> ActionDomain(const ActionLimits& limits) {
  MilpModel bare;
  std::vector<int> cols;
  if (!AddActionVariables(limits, &bare, &cols)) return std::nullopt;
  Box full{Eigen::VectorXd(cols.size()), Eigen::VectorXd(cols.size())};
  for (std::size_t j = 0; j < cols.size(); ++j) {
    full.lower(static_cast<Eigen::Index>(j)) = bare.variable(cols[j]).lower;
    full.upper(static_cast<Eigen::Index>(j)) = bare.variable(cols[j]).upper;
  }
  return full;
}

// The combined status of the sub-box solves: optimal when every sub-box was solved (or proven
// unable to beat the cutoff), else the time limit; `bound` is the least dual bound seen.
void CloseSubBoxResult(bool proven, double bound, double cutoff, bool had_incumbent,
                       MilpResult* total) {
  if (total->has_solution) {
    total->model_status = proven ? MilpModelStatus::kOptimal : MilpModelStatus::kTimeLimit;
    total->dual_bound = proven ? total->objective : std::min(bound, total->objective);
    total->gap = std::max(0.0, total->objective - total->dual_bound) /
                 std::max(1.0, std::abs(total->objective));
    if (!proven) total->message = "time limit; incumbent not proven optimal";
  } else if (!proven) {
    total->model_status = MilpModelStatus::kTimeLimit;
    total->message = "time limit before any solution was found";
  } else {
    total->message =
        std::isnan(cutoff) && !had_incumbent ? "proven infeasible" : "no solution below the cutoff";
  }
}

// The solve step with input-domain splitting: one MILP per sub-box, the sub-box holding the
// incumbent first, each cut off at the best value so far; *answer is the model of the best
// solution (or, without one, of the incumbent's sub-box), and out->solver the combined result:
// optimal when every sub-box was solved or proven unable to beat the cutoff.
std::optional<Failure> SolveOverSubBoxes(const ReluNetwork& net, const ActionLimits& limits,
                                         const LinearizedChanceSpec* chance, double lambda1,
                                         const SafeMilpOptions& options, const SequenceSamples& s,
                                         const MilpSolver& solver, SequenceMilp* answer,
                                         SequenceProposal* out) {
  const auto start = std::chrono::steady_clock::now();
  const std::optional<Box> full = ActionDomain(limits);
  if (!full) {
    out->binding = "hard_limit+max_step";
    return Failure{ProposalStatus::kInfeasible,
                   "the box and max_step leave no value for some control"};
  }
  const std::vector<Box> boxes = SplitDomain(*full, options.domain_split_depth);
  std::vector<int> order;
  for (int k = 0; k < static_cast<int>(boxes.size()); ++k) {
    if (s.best >= 0 && order.empty() && boxes[k].Contains(s.draws[s.best]))
      order.insert(order.begin(), k);
    else
      order.push_back(k);
  }
  MilpResult& total = out->solver;
  total = MilpResult{};
  total.model_status = MilpModelStatus::kInfeasible;
  double cutoff = std::numeric_limits<double>::quiet_NaN();
  double bound = std::numeric_limits<double>::infinity();
  bool proven = true;
  out->domain_boxes = 0;
  ReluEncodingSummary encoding;
  for (std::size_t i = 0; i < order.size(); ++i) {
    SequenceMilp mb;
    SequenceProposal scratch;
    if (auto f = BuildSequenceMilp(net, limits, chance, lambda1, options, s, &boxes[order[i]], &mb,
                                   &scratch))
      return f;
    encoding.num_neurons = scratch.encoding.num_neurons;
    encoding.num_bound_lps += scratch.encoding.num_bound_lps;
    encoding.seconds += scratch.encoding.seconds;
    if (!std::isnan(cutoff)) mb.sopt.cutoff = cutoff;
    if (i > 0) mb.sopt.initial_solution.resize(0);
    mb.sopt.time_limit_seconds = options.solver.time_limit_seconds - Seconds(start);
    if (!(mb.sopt.time_limit_seconds > 0.0)) {
      proven = false;
      break;
    }
    const MilpResult r = solver.Solve(mb.model, mb.sopt);
    ++out->domain_boxes;
    if (r.call_status != MilpCallStatus::kOk) {
      total = r;
      return Failure{ProposalStatus::kSolverError, "solver: " + r.message};
    }
    total.nodes += r.nodes;
    const bool better = r.has_solution && (!total.has_solution || r.objective < total.objective);
    if (r.model_status == MilpModelStatus::kInfeasible) {
      if (!std::isnan(mb.sopt.cutoff)) bound = std::min(bound, mb.sopt.cutoff);
    } else {
      bound = std::min(bound, r.dual_bound);
      if (r.model_status != MilpModelStatus::kOptimal) proven = false;
    }
    if (better) {
      total.has_solution = true;
      total.x = r.x;
      total.objective = r.objective;
      cutoff = r.objective + options.solver.absolute_gap;
    }
    if (i == 0 || better) {
      *answer = std::move(mb);
      encoding.num_unstable = scratch.encoding.num_unstable;
      encoding.num_unstable_interval = scratch.encoding.num_unstable_interval;
      FillModelStats(answer->model, out);
      if (options.want_lp_text) out->lp_text = std::move(scratch.lp_text);
    }
  }
  out->encoding = encoding;
  CloseSubBoxResult(proven, bound, cutoff, s.best >= 0, &total);
  total.seconds = Seconds(start);
  return std::nullopt;
}

// The verify step: the forward pass at U matches the MILP's Q, U keeps the hard limits and the
// chance rows of the chosen level, and the objective matches the MILP's. Fills the answer.
std::optional<Failure> VerifySequence(const ReluNetwork& net, const ActionLimits& limits,
                                      const LinearizedChanceSpec* chance, double lambda1,
                                      const SafeMilpOptions& options, const SequenceSamples& s,
                                      const SequenceMilp& m, const MilpResult& r,
                                      const Eigen::VectorXd& x, SequenceProposal* out) {
  out->action.resize(limits.dimension());
  for (int j = 0; j < limits.dimension(); ++j) out->action(j) = x(m.u_cols[j]);
  out->q = net.Evaluate(out->action);
  const double q_milp = OutputValue(m.enc, x);
  if (!Close(out->q, q_milp, options.verify_tolerance))
    return Failure{ProposalStatus::kSolverError,
                   "verification: forward pass Q=" + std::to_string(out->q) +
                       " but MILP Q=" + std::to_string(q_milp)};
  std::string which;
  if (ActionLimitsViolation(limits, out->action, &which) > options.feasibility_tolerance)
    return Failure{ProposalStatus::kSolverError,
                   "verification: hard limit violated (" + which + ")"};
  if (chance != nullptr) {
    int level = 0;
    for (int k = 1; k < static_cast<int>(m.cenc.level_columns.size()); ++k)
      if (x(m.cenc.level_columns[k]) > x(m.cenc.level_columns[level])) level = k;
    out->confidence_level = chance->confidence_levels[level];
    int dim = -1;
    if (chance->Margin(out->action, out->confidence_level, &dim) < -options.feasibility_tolerance)
      return Failure{ProposalStatus::kSolverError, "verification: chance constraint of dimension " +
                                                       std::to_string(dim) +
                                                       " violated at the chosen level"};
    out->prob_term = LevelReward(chance, level);
  }
  out->q_bar = s.q_bar;
  out->objective = lambda1 * (out->q - s.q_bar) + out->prob_term;
  const double milp_obj = r.has_solution ? -r.objective : -m.model.Objective(x);
  if (!Close(out->objective, milp_obj, options.verify_tolerance))
    return Failure{ProposalStatus::kSolverError, "verification: objective mismatch"};
  if (s.q_bar_samples == 0) {
    // No feasible draw: Q̄ is taken as Q at the answer (the information term is then 0).
    out->q_bar = out->q;
    out->objective = out->prob_term;
  }
  return std::nullopt;
}

// The families tight at the answer U.
std::string SequenceBinding(const ActionLimits& limits, const LinearizedChanceSpec* chance,
                            const Eigen::VectorXd& U, double confidence_level) {
  std::set<std::string> fam;
  const int m = limits.num_controls();
  for (int s = 0; s < limits.steps; ++s) {
    for (int i = 0; i < m; ++i) {
      const double v = U(s * m + i);
      if (std::abs(v - limits.lower(i)) <= 1e-7 || std::abs(v - limits.upper(i)) <= 1e-7)
        fam.insert("box");
      if (limits.last_safe.size() != 0 &&
          std::abs(std::abs(v - limits.last_safe(i)) - limits.max_step(i)) <= 1e-7)
        fam.insert("max_step");
      if (limits.max_rate.size() != 0 && std::isfinite(limits.max_rate(i))) {
        const bool has_prev = s > 0 || limits.previous.size() != 0;
        const double prev = s > 0 ? U((s - 1) * m + i) : (has_prev ? limits.previous(i) : 0.0);
        if (has_prev && std::abs(std::abs(v - prev) - limits.max_rate(i)) <= 1e-7)
          fam.insert("rate");
      }
    }
  }
  if (limits.A.rows() > 0 && (limits.A * U - limits.c).maxCoeff() >= -1e-7) fam.insert("linear");
  if (chance != nullptr && chance->Margin(U, confidence_level, nullptr) <= 1e-6)
    fam.insert("chance");
  return JoinFamilies(fam);
}

std::optional<Failure> ValidateSequenceRequest(const ReluNetwork& net, const ActionLimits& limits,
                                               const LinearizedChanceSpec* chance, double lambda1,
                                               const SafeMilpOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Failure{ProposalStatus::kInvalidInput, "options: " + why};
  if (!limits.IsValid(&why)) return Failure{ProposalStatus::kInvalidInput, "limits: " + why};
  if (chance != nullptr && !chance->IsValid(limits.dimension(), &why))
    return Failure{ProposalStatus::kInvalidInput, "chance: " + why};
  if (!net.IsValid(&why)) return Failure{ProposalStatus::kInvalidInput, "network: " + why};
  if (net.input_size() != limits.dimension())
    return Failure{ProposalStatus::kInvalidInput, "network: input size must be T*m"};
  if (!std::isfinite(lambda1))
    return Failure{ProposalStatus::kInvalidInput, "lambda1 must be finite"};
  return std::nullopt;
}

}  // namespace

SequenceProposal ProposeActionSequence(const ReluNetwork& net, const ActionLimits& limits,
                                       const LinearizedChanceSpec* chance, double lambda1,
                                       const MilpSolver& solver, const SafeMilpOptions& options) {
  SequenceProposal out;
  const ProposalFinisher<SequenceProposal> finish(&out);
  if (auto f = ValidateSequenceRequest(net, limits, chance, lambda1, options)) return finish(*f);
  SequenceSamples s = SampleSequences(net, limits, chance, lambda1, options);
  out.q_bar_samples = s.q_bar_samples;
  SearchIncumbent(net, limits, chance, lambda1, options, &s);
  SequenceMilp m;
  if (options.domain_split_depth > 0) {
    if (auto f = SolveOverSubBoxes(net, limits, chance, lambda1, options, s, solver, &m, &out))
      return finish(*f);
  } else {
    if (auto f = BuildSequenceMilp(net, limits, chance, lambda1, options, s, nullptr, &m, &out))
      return finish(*f);
    out.solver = solver.Solve(m.model, m.sopt);
  }
  if (out.solver.call_status != MilpCallStatus::kOk)
    return finish(ProposalStatus::kSolverError, "solver: " + out.solver.message);
  Eigen::VectorXd x;
  ProposalStatus status = ProposalStatus::kOptimal;
  std::string note;
  if (auto f = SequenceAnswer(net, limits, chance, solver, s, m, out.solver, &x, &status, &note,
                              &out.binding))
    return finish(*f);
  if (auto f = VerifySequence(net, limits, chance, lambda1, options, s, m, out.solver, x, &out))
    return finish(*f);
  out.verified = true;
  out.binding = SequenceBinding(limits, chance, out.action, out.confidence_level);
  return finish(status, note);
}

}  // namespace safetune
