// Linearized transition dynamics from a bootstrapped ensemble of Δx = f(x, u).
//
// The aircraft's MILP policy (algorithm.md §3) plans with x_{t+T} ≈ Ā_T x_t + B̄_T U + c̄_T and
// bounds the prediction's std with σ_A, σ_B: the element-wise std across ensemble members of the
// SAME (propagated) matrices. This header builds those matrices from an Ensemble whose inputs are
// z = [x; u] and whose outputs are the state change Δx = x' − x:
//
//   per member k, about (x0, u0):  x' ≈ A_k x + B_k u + c_k,
//     A_k = I + ∂f_k/∂x,  B_k = ∂f_k/∂u,  c_k = x0 + f_k(x0, u0) − A_k x0 − B_k u0,
//
// then their element-wise mean and std. Propagate() chains one linearization over T steps with
// U = (u_0, …, u_{T−1}) stacked: A_T = A^T, B_T = [A^{T−1}B, …, A B, B], c_T = Σ_{i<T} A^i c,
// per member first, then mean and std (the mean of products, not the product of means).
//
// Usage:
//   TransitionData data;
//   if (!MakeTransitionData(states, actions, next_states, &data, &why)) { ... }
//   FitSummary s = Ensemble::Fit(data.inputs, data.outputs, options, &ensemble);
//   LinearizedDynamics lin;
//   if (!Linearize(ensemble, x0, u0, &lin, &why)) { ... }
//   LinearizedDynamics two_step;
//   Propagate(lin, /*horizon=*/2, &two_step, &why);       // b_mean: n x (2 m)
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/ensemble/ensemble.h"

namespace safetune::ensemble {

// Regression data for Δx = f(x, u): inputs = [x u] (n x (state + action)), outputs = x' − x.
struct TransitionData {
  Eigen::MatrixXd inputs;
  Eigen::MatrixXd outputs;
};
// states, next_states: n x state_size; actions: n x action_size. False (and *why) on a row or
// column mismatch, or when state_size or action_size is 0.
bool MakeTransitionData(const Eigen::MatrixXd& states, const Eigen::MatrixXd& actions,
                        const Eigen::MatrixXd& next_states, TransitionData* out, std::string* why);

// x_next ≈ A x + B u + c, per member and summarized. Shapes: A n x n, B n x (horizon · m),
// c n (n = state size, m = action size).
struct LinearizedDynamics {
  int horizon = 1;
  std::vector<Eigen::MatrixXd> a_members;
  std::vector<Eigen::MatrixXd> b_members;
  std::vector<Eigen::VectorXd> c_members;
  Eigen::MatrixXd a_mean, a_std;  // element-wise over members (std: K − 1 denominator)
  Eigen::MatrixXd b_mean, b_std;
  Eigen::VectorXd c_mean, c_std;
};

// One-step linearization of an Ensemble of Δx about (x, u). False (and *why) when the ensemble is
// empty, or its input size is not x.size() + u.size(), or its output size is not x.size().
bool Linearize(const Ensemble& ensemble, const Eigen::VectorXd& x, const Eigen::VectorXd& u,
               LinearizedDynamics* out, std::string* why);

// A known model of the next state ("nominal", e.g. the undamaged aircraft) about (x0, u0):
// x' ≈ value + state (x − x0) + action (u − u0). value: n, state: n x n, action: n x m.
struct NominalStep {
  Eigen::VectorXd value;
  Eigen::MatrixXd state;
  Eigen::MatrixXd action;
};

// "Learn the difference": the ensemble models the residual r = x' − nominal(x, u), so member k
// predicts x' ≈ nominal(x, u) + f_k(x, u) and, about (x, u),
//   A_k = nominal.state + ∂f_k/∂x,  B_k = nominal.action + ∂f_k/∂u,
//   c_k = nominal.value + f_k(x, u) − A_k x − B_k u.
// Linearize() is the case nominal = (x, I, 0). False (and *why) as Linearize, or when the nominal
// step's shapes do not fit.
bool LinearizeResidual(const Ensemble& ensemble, const Eigen::VectorXd& x, const Eigen::VectorXd& u,
                       const NominalStep& nominal, LinearizedDynamics* out, std::string* why);

// The element-wise std (K − 1 denominator) across members of their predictions A_k x + B_k U + c_k
// at one point: the spread of the affine term at U when x is fixed (the chance constraint's
// centred form, engine/safety/linearized_chance.h u_center). Precondition: sizes fit.
Eigen::VectorXd MemberPredictionStd(const LinearizedDynamics& lin, const Eigen::VectorXd& x,
                                    const Eigen::VectorXd& U);

// T-step propagation of a one-step linearization (one.horizon must be 1), horizon >= 1.
bool Propagate(const LinearizedDynamics& one_step, int horizon, LinearizedDynamics* out,
               std::string* why);

}  // namespace safetune::ensemble
