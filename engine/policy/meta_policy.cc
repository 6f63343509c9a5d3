#include "engine/policy/meta_policy.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <utility>

namespace safetune::policy {

namespace {

// Linear interpolation of v (on the increasing grid) at x, clamped to the ends.
double Interpolate(const Eigen::VectorXd& grid, const Eigen::VectorXd& v, double x) {
  const Eigen::Index n = grid.size();
  if (n == 1 || x <= grid(0)) return v(0);
  if (x >= grid(n - 1)) return v(n - 1);
  const double* begin = grid.data();
  const Eigen::Index hi = std::upper_bound(begin, begin + n, x) - begin;  // grid(hi) > x
  const Eigen::Index lo = hi - 1;
  const double t = (x - grid(lo)) / (grid(hi) - grid(lo));
  return (1.0 - t) * v(lo) + t * v(hi);
}

// The safety basis on the constrained table, also for the unconstrained variant (whose decision
// table passes every point's chance family): a point it picks outside the certified and declared
// sets is "unconstrained".
void LabelBasis(const SafeSet& safe, int g, Proposal* p) {
  p->certified = safe.chance_ok[static_cast<std::size_t>(g)] != 0;
  p->safety_basis = safe.declared[static_cast<std::size_t>(g)] ? "declared_safe"
                    : p->certified                             ? "certified"
                                                               : "unconstrained";
}

}  // namespace

Eigen::MatrixXd MetaHistorySteps(const History& history, const GridModel& model) {
  Eigen::MatrixXd steps(4, static_cast<Eigen::Index>(history.size()));
  for (std::size_t t = 0; t < history.size(); ++t) {
    const Eigen::Index c = static_cast<Eigen::Index>(t);
    const double a = history[t].setting;
    steps(0, c) = a;
    steps(1, c) = history[t].outcome;
    steps(2, c) = Interpolate(model.grid, model.mean, a);
    steps(3, c) = Interpolate(model.grid, model.std, a);
  }
  return steps;
}

GridSafetySpec MetaDecisionSpec(const History& history, const GridModel& model,
                                const SafetyLimits& limits, bool unconstrained, SafeSet* safe) {
  assert(safe != nullptr);
  *safe = ComputeSafeSet(model, limits, history);
  GridSafetySpec spec = safe->spec;
  spec.chance_constraint = !unconstrained;
  return spec;
}

bool IsMetaQuerySize(int query_size) {
  return query_size == 1 || query_size == 3 || query_size == 5;
}

Eigen::MatrixXd MetaQueryInputs(const GridModel& model, int query_size) {
  assert(IsMetaQuerySize(query_size));
  const Eigen::Index g = model.grid.size();
  Eigen::MatrixXd u(query_size, g);
  u.row(0) = model.grid.transpose();
  if (query_size >= 3) {
    u.row(1) = model.mean.transpose();
    u.row(2) = model.std.transpose();
  }
  if (query_size >= 5) {
    u.row(3) = model.grid.cwiseProduct(model.mean).transpose();
    u.row(4) = model.grid.cwiseProduct(model.std).transpose();
  }
  return u;
}

Eigen::VectorXd QOnGrid(const acquisition::AcquisitionNetwork& net,
                        const Eigen::Ref<const Eigen::VectorXd>& z,
                        const Eigen::Ref<const Eigen::MatrixXd>& inputs) {
  assert(inputs.rows() == net.architecture().query_size);
  const Eigen::Index g = inputs.cols();
  Eigen::MatrixXd input(inputs.rows() + z.size(), g);
  input.topRows(inputs.rows()) = inputs;
  input.bottomRows(z.size()) = z.replicate(1, g);
  nn::Mlp::Workspace ws;
  const Eigen::MatrixXd& out = net.q_function().mlp().Forward(input, &ws);
  return out.row(0).transpose();
}

MetaChoice ArgmaxMetaObjective(const Eigen::VectorXd& q_on_grid, const GridSafetyTable& table,
                               double lambda1) {
  MetaChoice c;
  if (table.allowed.empty()) return c;
  double sum = 0.0;
  for (int g : table.allowed) sum += q_on_grid(g);
  c.q_bar = sum / static_cast<double>(table.allowed.size());
  double best = -std::numeric_limits<double>::infinity();
  for (int g : table.allowed) {
    const double v = lambda1 * (q_on_grid(g) - c.q_bar) + table.prob_safe(g);
    if (c.grid_index < 0 || v > best) {
      best = v;
      c.grid_index = g;
    }
  }
  c.q = q_on_grid(c.grid_index);
  c.prob_term = table.prob_safe(c.grid_index);
  c.objective = best;
  return c;
}

bool MetaPolicy::Options::IsValid(std::string* why) const {
  if (!std::isfinite(lambda1) || lambda1 < 0.0) {
    if (why) *why = "lambda1 must be finite and >= 0";
    return false;
  }
  std::string inner;
  if (!milp.IsValid(&inner)) {
    if (why) *why = "milp: " + inner;
    return false;
  }
  return true;
}

MetaPolicy::MetaPolicy(std::shared_ptr<const acquisition::AcquisitionNetwork> net,
                       const Options& options)
    : net_(std::move(net)), options_(options) {
  assert(net_ != nullptr);
  assert(net_->architecture().encoder.action_size == 1 &&
         net_->architecture().encoder.outcome_size == 1 &&
         IsMetaQuerySize(net_->architecture().query_size));
  assert(options_.IsValid(nullptr));
}

Proposal MetaPolicy::Propose(const History& history, const GridModel& model,
                             const SafetyLimits& limits, const ProposeOptions& options) const {
  Proposal p;
  p.policy = std::string(name());
  std::string why;
  auto fail = [&](ProposalStatus status, std::string reason, std::string message) {
    p.status = status;
    p.reason = std::move(reason);
    p.message = std::move(message);
    return p;
  };
  auto invalid = [&](const std::string& what) {
    return fail(ProposalStatus::kInvalidInput, "invalid_input", what);
  };
  if (!model.IsValid(&why)) return invalid("model: " + why);
  if (!limits.IsValid(&why)) return invalid("limits: " + why);
  if (!options.IsValid(&why)) return invalid("options: " + why);
  for (const Observation& o : history) {
    if (!std::isfinite(o.setting) || !std::isfinite(o.outcome)) {
      return invalid("history: settings and outcomes must be finite");
    }
  }

  SafeSet safe;
  const GridSafetySpec spec =
      MetaDecisionSpec(history, model, limits, options_.unconstrained, &safe);
  // The decision table (the baselines' safe set, without the chance family when unconstrained).
  SafeSet decision = safe;
  if (options_.unconstrained) {
    decision.spec = spec;
    decision.table = EvaluateGridSafety(spec);
    decision.chance_ok = decision.table.chance_ok;  // all 1
    decision.allowed = decision.table.allowed;
    // decision.prob_safe stays safe's: the model's probability, reported with the answer.
  }
  p.safe_set_size = static_cast<int>(decision.allowed.size());
  if (decision.allowed.empty()) {
    return fail(ProposalStatus::kNoSafeSetting, decision.ReasonCode(), decision.Diagnose());
  }

  const Eigen::MatrixXd steps = MetaHistorySteps(history, model);
  if (!net_->encoder().CheckSteps(steps, &why)) return invalid(why);
  acquisition::HistoryEncoder::Workspace ws;
  const Eigen::VectorXd z = net_->Encode(steps, &ws);
  const Eigen::MatrixXd inputs = MetaQueryInputs(model, net_->architecture().query_size);
  if (options_.enumerate) {
    const GridSafetyTable table = EvaluateGridSafety(spec);
    const MetaChoice c = ArgmaxMetaObjective(QOnGrid(*net_, z, inputs), table, options_.lambda1);
    AcceptGridPoint(model, decision, c.grid_index, c.objective, &p);
    LabelBasis(safe, c.grid_index, &p);
    return p;
  }
  const ReluNetwork q_net = net_->QNetworkForMilp(z);

  SafeMilpOptions milp_options = options_.milp;
  milp_options.want_lp_text = options.want_lp_text;
  const GridProposal g =
      ProposeGridSetting(q_net, spec, inputs, options_.lambda1, solver_, milp_options);

  MilpDetails d;
  d.lambda1 = options_.lambda1;
  d.q = g.q;
  d.q_bar = g.q_bar;
  d.objective = g.objective;
  d.prob_term = g.prob_term;
  d.solver_status = ToString(g.status);
  d.mip_gap = g.solver.gap;
  d.solver_seconds = g.solver.seconds;
  d.nodes = g.solver.nodes;
  d.variables = g.num_variables;
  d.rows = g.num_rows;
  d.binaries = g.num_binaries;
  d.lp_text = g.lp_text;
  p.milp = std::move(d);

  switch (g.status) {
    case safetune::ProposalStatus::kOptimal:
    case safetune::ProposalStatus::kTimeLimit: break;
    case safetune::ProposalStatus::kInfeasible:
      // The MILP's own table agrees with `decision` (same spec), so this is unreachable unless the
      // two disagree; report it as nothing allowed, with the MILP's diagnosis.
      return fail(ProposalStatus::kNoSafeSetting, g.binding, g.message);
    case safetune::ProposalStatus::kInvalidInput: return invalid("milp: " + g.message);
    case safetune::ProposalStatus::kSolverError:
      return fail(ProposalStatus::kSolverError, "solver_error", "milp: " + g.message);
  }
  const int k = g.grid_index;
  if (k < 0 || k >= model.size() || !decision.IsAllowed(k)) {
    return fail(ProposalStatus::kSolverError, "solver_error",
                "milp: the answer is not an allowed grid point");
  }
  // decision.prob_safe is safe's (the unconstrained variant only relaxes the chance family).
  AcceptGridPoint(model, decision, k, g.objective, &p);
  LabelBasis(safe, k, &p);
  return p;
}

}  // namespace safetune::policy
