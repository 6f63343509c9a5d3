#include "engine/nn/lstm.h"

#include <cassert>
#include <cmath>

#include "engine/nn/lstm_kernel.h"
#include "engine/nn/random.h"

namespace safetune::nn {

bool Lstm::Architecture::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (input_size < 1) return fail("input_size must be >= 1");
  if (hidden_size < 1) return fail("hidden_size must be >= 1");
  return true;
}

Lstm::Lstm(const Architecture& architecture) : architecture_(architecture) {
  assert(architecture.IsValid(nullptr));
  const int h = architecture.hidden_size;
  input_weight.setZero(4 * h, architecture.input_size);
  recurrent_weight.setZero(4 * h, h);
  bias.setZero(4 * h);
}

int Lstm::num_parameters() const {
  return static_cast<int>(input_weight.size() + recurrent_weight.size() + bias.size());
}

void Lstm::Initialize(std::mt19937_64* rng) {
  const int h = hidden_size();
  const int d = input_size();
  // Glorot per gate block: fan_in = D (or H), fan_out = H.
  const double a_in = std::sqrt(6.0 / static_cast<double>(d + h));
  const double a_rec = std::sqrt(6.0 / static_cast<double>(h + h));
  for (Eigen::Index j = 0; j < input_weight.cols(); ++j)
    for (Eigen::Index i = 0; i < input_weight.rows(); ++i)
      input_weight(i, j) = Uniform(-a_in, a_in, rng);
  for (Eigen::Index j = 0; j < recurrent_weight.cols(); ++j)
    for (Eigen::Index i = 0; i < recurrent_weight.rows(); ++i)
      recurrent_weight(i, j) = Uniform(-a_rec, a_rec, rng);
  bias.setZero();
  bias.segment(h, h).setOnes();  // forget gate
}

void Lstm::Forward(const Eigen::Ref<const Eigen::MatrixXd>& x, Workspace* ws) const {
  assert(x.rows() == input_size());
  const int h = hidden_size();
  const int steps = static_cast<int>(x.cols());
  ws->steps = steps;
  ws->gates.resize(4 * h, steps);
  ws->cell.resize(h, steps + 1);
  ws->hidden.resize(h, steps + 1);
  ws->tanh_cell.resize(h, steps);
  ws->cell.col(0).setZero();
  ws->hidden.col(0).setZero();
  if (steps == 0) return;
  // Input contributions of all steps at once (one matrix product), then the recurrence.
  ws->gates.noalias() = input_weight * x;
  ws->gates.colwise() += bias;
  for (int t = 0; t < steps; ++t) {
    internal::LstmStepForward(h, recurrent_weight.data(), ws->hidden.col(t).data(),
                              ws->cell.col(t).data(), t > 0, ws->gates.col(t).data(),
                              ws->cell.col(t + 1).data(), ws->tanh_cell.col(t).data(),
                              ws->hidden.col(t + 1).data());
  }
}

void Lstm::Backward(const Eigen::Ref<const Eigen::MatrixXd>& x, const Workspace& ws,
                    const Eigen::Ref<const Eigen::MatrixXd>& dh, Eigen::Ref<Eigen::VectorXd> grad,
                    Eigen::MatrixXd* dx) const {
  assert(dh.rows() == hidden_size() && dh.cols() == ws.steps);
  BackwardImpl(x, ws, &dh, nullptr, grad, dx);
}

void Lstm::BackwardFinal(const Eigen::Ref<const Eigen::MatrixXd>& x, const Workspace& ws,
                         const Eigen::Ref<const Eigen::VectorXd>& dh_final,
                         Eigen::Ref<Eigen::VectorXd> grad, Eigen::MatrixXd* dx) const {
  assert(dh_final.size() == hidden_size());
  BackwardImpl(x, ws, nullptr, &dh_final, grad, dx);
}

void Lstm::BackwardImpl(const Eigen::Ref<const Eigen::MatrixXd>& x, const Workspace& ws,
                        const Eigen::Ref<const Eigen::MatrixXd>* dh,
                        const Eigen::Ref<const Eigen::VectorXd>* dh_final,
                        Eigen::Ref<Eigen::VectorXd> grad, Eigen::MatrixXd* dx) const {
  assert(grad.size() == num_parameters());
  assert(x.rows() == input_size() && x.cols() == ws.steps);
  const int h = hidden_size();
  const int steps = ws.steps;
  if (dx != nullptr) dx->setZero(input_size(), steps);
  if (steps == 0) return;

  Eigen::MatrixXd da(4 * h, steps);                    // dL/da_t for every step
  Eigen::VectorXd dh_next = Eigen::VectorXd::Zero(h);  // recurrent part of dL/dh_t
  Eigen::VectorXd dc_next = Eigen::VectorXd::Zero(h);  // dL/dc_t from step t+1
  Eigen::VectorXd dh_t(h), dc(h);
  for (int t = steps - 1; t >= 0; --t) {
    dh_t = dh_next;
    if (dh != nullptr) {
      dh_t += dh->col(t);
    } else if (t == steps - 1) {
      dh_t += *dh_final;
    }
    const Eigen::ArrayXd i = ws.gates.col(t).head(h).array();
    const Eigen::ArrayXd f = ws.gates.col(t).segment(h, h).array();
    const Eigen::ArrayXd g = ws.gates.col(t).segment(2 * h, h).array();
    const Eigen::ArrayXd o = ws.gates.col(t).tail(h).array();
    const Eigen::ArrayXd tc = ws.tanh_cell.col(t).array();
    dc.array() = dc_next.array() + dh_t.array() * o * (1.0 - tc.square());
    Eigen::Ref<Eigen::VectorXd> dat = da.col(t);
    dat.head(h).array() = dc.array() * g * i * (1.0 - i);
    dat.segment(h, h).array() = dc.array() * ws.cell.col(t).array() * f * (1.0 - f);
    dat.segment(2 * h, h).array() = dc.array() * i * (1.0 - g.square());
    dat.tail(h).array() = dh_t.array() * tc * o * (1.0 - o);
    dc_next.array() = dc.array() * f;
    if (t > 0) dh_next.noalias() = recurrent_weight.transpose() * dat;
  }

  const Eigen::Index n_in = input_weight.size();
  const Eigen::Index n_rec = recurrent_weight.size();
  Eigen::Map<Eigen::MatrixXd> d_in(grad.data(), input_weight.rows(), input_weight.cols());
  Eigen::Map<Eigen::MatrixXd> d_rec(grad.data() + n_in, recurrent_weight.rows(),
                                    recurrent_weight.cols());
  d_in.noalias() += da * x.transpose();
  // h_0 = 0, so step 0 contributes nothing to the recurrent weight gradient.
  d_rec.noalias() += da * ws.hidden.leftCols(steps).transpose();
  grad.segment(n_in + n_rec, bias.size()) += da.rowwise().sum();
  if (dx != nullptr) dx->noalias() = input_weight.transpose() * da;
}

Eigen::VectorXd Lstm::GetParameters() const {
  Eigen::VectorXd out(num_parameters());
  GetParameters(out);
  return out;
}

void Lstm::GetParameters(Eigen::Ref<Eigen::VectorXd> out) const {
  assert(out.size() == num_parameters());
  const Eigen::Index n_in = input_weight.size();
  const Eigen::Index n_rec = recurrent_weight.size();
  out.head(n_in) = Eigen::Map<const Eigen::VectorXd>(input_weight.data(), n_in);
  out.segment(n_in, n_rec) = Eigen::Map<const Eigen::VectorXd>(recurrent_weight.data(), n_rec);
  out.tail(bias.size()) = bias;
}

void Lstm::SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params) {
  assert(params.size() == num_parameters());
  const Eigen::Index n_in = input_weight.size();
  const Eigen::Index n_rec = recurrent_weight.size();
  Eigen::Map<Eigen::VectorXd>(input_weight.data(), n_in) = params.head(n_in);
  Eigen::Map<Eigen::VectorXd>(recurrent_weight.data(), n_rec) = params.segment(n_in, n_rec);
  bias = params.tail(bias.size());
}

}  // namespace safetune::nn
