#include "engine/ensemble/linearized_dynamics.h"

#include <cassert>
#include <cmath>
#include <utility>

#include "engine/common/fail.h"
#include "engine/common/mean_and_std.h"

namespace safetune::ensemble {

namespace {

void SummarizeAll(LinearizedDynamics* lin) {
  MeanAndStd(lin->a_members, &lin->a_mean, &lin->a_std);
  MeanAndStd(lin->b_members, &lin->b_mean, &lin->b_std);
  std::vector<Eigen::MatrixXd> c(lin->c_members.begin(), lin->c_members.end());
  Eigen::MatrixXd c_mean;
  Eigen::MatrixXd c_std;
  MeanAndStd(c, &c_mean, &c_std);
  lin->c_mean = c_mean.col(0);
  lin->c_std = c_std.col(0);
}

}  // namespace

bool MakeTransitionData(const Eigen::MatrixXd& states, const Eigen::MatrixXd& actions,
                        const Eigen::MatrixXd& next_states, TransitionData* out, std::string* why) {
  if (states.cols() < 1 || actions.cols() < 1) {
    return Fail(why, "state and action sizes must be >= 1");
  }
  if (states.rows() != actions.rows() || states.rows() != next_states.rows()) {
    return Fail(why, "states, actions and next_states must have the same number of rows");
  }
  if (next_states.cols() != states.cols()) {
    return Fail(why, "next_states must have as many columns as states");
  }
  TransitionData data;
  data.inputs.resize(states.rows(), states.cols() + actions.cols());
  data.inputs << states, actions;
  data.outputs = next_states - states;
  *out = std::move(data);
  return true;
}

bool Linearize(const Ensemble& ensemble, const Eigen::VectorXd& x, const Eigen::VectorXd& u,
               LinearizedDynamics* out, std::string* why) {
  NominalStep identity;
  identity.value = x;
  identity.state = Eigen::MatrixXd::Identity(x.size(), x.size());
  identity.action = Eigen::MatrixXd::Zero(x.size(), u.size());
  return LinearizeResidual(ensemble, x, u, identity, out, why);
}

bool LinearizeResidual(const Ensemble& ensemble, const Eigen::VectorXd& x, const Eigen::VectorXd& u,
                       const NominalStep& nominal, LinearizedDynamics* out, std::string* why) {
  if (ensemble.num_members() == 0) return Fail(why, "the ensemble is empty (not fitted)");
  if (ensemble.input_size() != x.size() + u.size() || ensemble.output_size() != x.size()) {
    return Fail(why, "ensemble sizes " + std::to_string(ensemble.input_size()) + "->" +
                         std::to_string(ensemble.output_size()) + " do not fit a state of size " +
                         std::to_string(x.size()) + " and an action of size " +
                         std::to_string(u.size()));
  }
  if (nominal.value.size() != x.size() || nominal.state.rows() != x.size() ||
      nominal.state.cols() != x.size() || nominal.action.rows() != x.size() ||
      nominal.action.cols() != u.size()) {
    return Fail(why, "the nominal step's shapes do not fit the state and action sizes");
  }
  if (!nominal.value.allFinite() || !nominal.state.allFinite() || !nominal.action.allFinite()) {
    return Fail(why, "the nominal step must be finite");
  }
  const int n = static_cast<int>(x.size());
  Eigen::VectorXd z(x.size() + u.size());
  z << x, u;
  LinearizedDynamics lin;
  for (int k = 0; k < ensemble.num_members(); ++k) {
    const Eigen::MatrixXd jac = ensemble.MemberJacobian(k, z);
    const JacobianBlocks blocks = SplitJacobian(jac, n);
    Eigen::MatrixXd a = nominal.state + blocks.state;
    Eigen::MatrixXd b = nominal.action + blocks.action;
    const Eigen::VectorXd residual = ensemble.MemberPredict(k, z);
    Eigen::VectorXd c = nominal.value + residual - a * x - b * u;
    lin.a_members.push_back(std::move(a));
    lin.b_members.push_back(std::move(b));
    lin.c_members.push_back(std::move(c));
  }
  SummarizeAll(&lin);
  *out = std::move(lin);
  return true;
}

Eigen::VectorXd MemberPredictionStd(const LinearizedDynamics& lin, const Eigen::VectorXd& x,
                                    const Eigen::VectorXd& U) {
  assert(!lin.a_members.empty());
  std::vector<Eigen::MatrixXd> predictions;
  for (std::size_t k = 0; k < lin.a_members.size(); ++k)
    predictions.push_back(lin.a_members[k] * x + lin.b_members[k] * U + lin.c_members[k]);
  Eigen::MatrixXd mean, sd;
  MeanAndStd(predictions, &mean, &sd);
  return sd.col(0);
}

bool Propagate(const LinearizedDynamics& one_step, int horizon, LinearizedDynamics* out,
               std::string* why) {
  if (horizon < 1) return Fail(why, "horizon must be >= 1");
  if (one_step.horizon != 1 || one_step.a_members.empty()) {
    return Fail(why, "Propagate needs a non-empty one-step linearization");
  }
  LinearizedDynamics lin;
  lin.horizon = horizon;
  for (size_t k = 0; k < one_step.a_members.size(); ++k) {
    const Eigen::MatrixXd& a = one_step.a_members[k];
    const Eigen::MatrixXd& b = one_step.b_members[k];
    const Eigen::VectorXd& c = one_step.c_members[k];
    const Eigen::Index n = a.rows();
    const Eigen::Index m = b.cols();
    // Step i of U enters through A^{T−1−i} B.
    Eigen::MatrixXd b_t(n, horizon * m);
    Eigen::MatrixXd power = Eigen::MatrixXd::Identity(n, n);  // A^j
    Eigen::VectorXd c_t = Eigen::VectorXd::Zero(n);
    for (int j = 0; j < horizon; ++j) {
      b_t.middleCols((horizon - 1 - j) * m, m) = power * b;
      c_t += power * c;
      power = (a * power).eval();
    }
    lin.a_members.push_back(std::move(power));
    lin.b_members.push_back(std::move(b_t));
    lin.c_members.push_back(std::move(c_t));
  }
  SummarizeAll(&lin);
  *out = std::move(lin);
  return true;
}

}  // namespace safetune::ensemble
