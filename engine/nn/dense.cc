#include "engine/nn/dense.h"

#include <cassert>
#include <cmath>

#include "engine/nn/random.h"

namespace safetune::nn {

const char* ToString(InitScheme scheme) {
  switch (scheme) {
    case InitScheme::kHe: return "he";
    case InitScheme::kGlorot: return "glorot";
    case InitScheme::kZero: return "zero";
  }
  return "unknown";
}

bool FromString(const std::string& name, InitScheme* scheme) {
  if (name == "he") {
    *scheme = InitScheme::kHe;
  } else if (name == "glorot") {
    *scheme = InitScheme::kGlorot;
  } else if (name == "zero") {
    *scheme = InitScheme::kZero;
  } else {
    return false;
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
Dense::Dense(int input_size, int output_size) {
  assert(input_size >= 1 && output_size >= 1);
  weight.setZero(output_size, input_size);
  bias.setZero(output_size);
}

void Dense::Forward(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* y) const {
  assert(x.rows() == weight.cols());
  y->resize(weight.rows(), x.cols());
  y->noalias() = weight * x;
  y->colwise() += bias;
}

void Dense::Forward(const Eigen::VectorXd& x, Eigen::VectorXd* y) const {
  assert(x.size() == weight.cols());
  y->resize(weight.rows());
  y->noalias() = weight * x;
  *y += bias;
}

void Dense::Backward(const Eigen::Ref<const Eigen::MatrixXd>& x,
                     const Eigen::Ref<const Eigen::MatrixXd>& dy,
                     Eigen::Ref<Eigen::MatrixXd> dweight, Eigen::Ref<Eigen::VectorXd> dbias,
                     Eigen::MatrixXd* dinput) const {
  assert(x.rows() == weight.cols() && dy.rows() == weight.rows() && x.cols() == dy.cols());
  assert(dweight.rows() == weight.rows() && dweight.cols() == weight.cols());
  assert(dbias.size() == bias.size());
  dweight.noalias() += dy * x.transpose();
  dbias += dy.rowwise().sum();
  if (dinput != nullptr) {
    dinput->resize(weight.cols(), dy.cols());
    dinput->noalias() = weight.transpose() * dy;
  }
}

void Dense::BackwardFlat(const Eigen::Ref<const Eigen::MatrixXd>& x,
                         const Eigen::Ref<const Eigen::MatrixXd>& dy,
                         Eigen::Ref<Eigen::VectorXd> grad, Eigen::MatrixXd* dinput) const {
  assert(grad.size() == num_parameters());
  Eigen::Map<Eigen::MatrixXd> dweight(grad.data(), weight.rows(), weight.cols());
  Backward(x, dy, dweight, grad.segment(weight.size(), bias.size()), dinput);
}

void Dense::Initialize(InitScheme scheme, std::mt19937_64* rng) {
  const double fan_in = static_cast<double>(weight.cols());
  const double fan_out = static_cast<double>(weight.rows());
  bias.setZero();
  switch (scheme) {
    case InitScheme::kHe: {
      const double sd = std::sqrt(2.0 / fan_in);
      for (Eigen::Index j = 0; j < weight.cols(); ++j)
        for (Eigen::Index i = 0; i < weight.rows(); ++i) weight(i, j) = sd * StandardNormal(rng);
      break;
    }
    case InitScheme::kGlorot: {
      const double a = std::sqrt(6.0 / (fan_in + fan_out));
      for (Eigen::Index j = 0; j < weight.cols(); ++j)
        for (Eigen::Index i = 0; i < weight.rows(); ++i) weight(i, j) = Uniform(-a, a, rng);
      break;
    }
    case InitScheme::kZero: weight.setZero(); break;
  }
}

void Dense::GetParameters(Eigen::Ref<Eigen::VectorXd> out) const {
  assert(out.size() == num_parameters());
  out.head(weight.size()) = Eigen::Map<const Eigen::VectorXd>(weight.data(), weight.size());
  out.tail(bias.size()) = bias;
}

void Dense::SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params) {
  assert(params.size() == num_parameters());
  Eigen::Map<Eigen::VectorXd>(weight.data(), weight.size()) = params.head(weight.size());
  bias = params.tail(bias.size());
}

// ---------------------------------------------------------------------------------------------
void Relu(const Eigen::Ref<const Eigen::MatrixXd>& v, Eigen::MatrixXd* h) { *h = v.cwiseMax(0.0); }

void ReluBackward(const Eigen::Ref<const Eigen::MatrixXd>& v,
                  const Eigen::Ref<const Eigen::MatrixXd>& dh, Eigen::MatrixXd* dv) {
  assert(v.rows() == dh.rows() && v.cols() == dh.cols());
  *dv = (v.array() > 0.0).select(dh, 0.0);
}

// ---------------------------------------------------------------------------------------------
bool Mlp::Architecture::IsValid(std::string* why) const {
  auto fail = [&](std::string msg) {
    if (why) *why = std::move(msg);
    return false;
  };
  if (input_size < 1) return fail("input_size must be >= 1");
  if (output_size < 1) return fail("output_size must be >= 1");
  for (std::size_t k = 0; k < hidden_sizes.size(); ++k)
    if (hidden_sizes[k] < 1) return fail("hidden_sizes[" + std::to_string(k) + "] must be >= 1");
  return true;
}

Mlp::Mlp(const Architecture& architecture) : architecture_(architecture) {
  assert(architecture.IsValid(nullptr));
  int in = architecture.input_size;
  for (int width : architecture.hidden_sizes) {
    layers_.emplace_back(in, width);
    in = width;
  }
  layers_.emplace_back(in, architecture.output_size);
}

int Mlp::num_parameters() const {
  int n = 0;
  for (const Dense& l : layers_) n += l.num_parameters();
  return n;
}

void Mlp::Initialize(InitScheme scheme, std::mt19937_64* rng) {
  for (std::size_t k = 0; k < layers_.size(); ++k) {
    const bool last = k + 1 == layers_.size();
    const InitScheme s = (last && scheme == InitScheme::kHe) ? InitScheme::kGlorot : scheme;
    layers_[k].Initialize(s, rng);
  }
}

const Eigen::MatrixXd& Mlp::Forward(const Eigen::Ref<const Eigen::MatrixXd>& x,
                                    Workspace* ws) const {
  assert(!layers_.empty() && x.rows() == input_size());
  const std::size_t L = layers_.size();
  ws->pre.resize(L);
  ws->post.resize(L);
  ws->post[0] = x;
  for (std::size_t k = 0; k < L; ++k) {
    layers_[k].Forward(ws->post[k], &ws->pre[k]);
    if (k + 1 < L) ws->post[k + 1] = ws->pre[k].cwiseMax(0.0);
  }
  return ws->pre.back();
}

double Mlp::ForwardScalar(const Eigen::VectorXd& x, Workspace* ws) const {
  assert(output_size() == 1);
  return Forward(x, ws)(0, 0);
}

void Mlp::Backward(const Workspace& ws, const Eigen::Ref<const Eigen::MatrixXd>& dy,
                   Eigen::Ref<Eigen::VectorXd> grad, Eigen::MatrixXd* dx) const {
  assert(grad.size() == num_parameters());
  const std::size_t L = layers_.size();
  assert(ws.pre.size() == L && dy.rows() == output_size() && dy.cols() == ws.pre.back().cols());
  // Offsets of each layer's block in the flat vector.
  Eigen::Index offset = grad.size();
  Eigen::MatrixXd delta = dy;
  Eigen::MatrixXd delta_in;
  for (std::size_t kk = L; kk-- > 0;) {
    const Dense& layer = layers_[kk];
    offset -= layer.num_parameters();
    const bool need_input_grad = kk > 0 || dx != nullptr;
    layer.BackwardFlat(ws.post[kk], delta, grad.segment(offset, layer.num_parameters()),
                       need_input_grad ? &delta_in : nullptr);
    if (kk > 0) {
      ReluBackward(ws.pre[kk - 1], delta_in, &delta);
    } else if (dx != nullptr) {
      *dx = std::move(delta_in);
    }
  }
}

Eigen::MatrixXd Mlp::InputJacobian(const Eigen::VectorXd& x, Workspace* ws) const {
  Forward(x, ws);
  Eigen::MatrixXd jac = layers_[0].weight;  // d v_1 / dx
  for (std::size_t k = 1; k < layers_.size(); ++k) {
    const Eigen::VectorXd mask = (ws->pre[k - 1].col(0).array() > 0.0).cast<double>();
    Eigen::MatrixXd next = layers_[k].weight * mask.asDiagonal() * jac;
    jac = std::move(next);
  }
  return jac;
}

Eigen::VectorXd Mlp::GetParameters() const {
  Eigen::VectorXd out(num_parameters());
  GetParameters(out);
  return out;
}

void Mlp::GetParameters(Eigen::Ref<Eigen::VectorXd> out) const {
  assert(out.size() == num_parameters());
  Eigen::Index offset = 0;
  for (const Dense& l : layers_) {
    l.GetParameters(out.segment(offset, l.num_parameters()));
    offset += l.num_parameters();
  }
}

void Mlp::SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params) {
  assert(params.size() == num_parameters());
  Eigen::Index offset = 0;
  for (Dense& l : layers_) {
    l.SetParameters(params.segment(offset, l.num_parameters()));
    offset += l.num_parameters();
  }
}

ReluNetwork Mlp::ToReluNetwork() const {
  assert(output_size() == 1);
  ReluNetwork net;
  for (const Dense& l : layers_) net.layers.push_back({l.weight, l.bias});
  return net;
}

// ---------------------------------------------------------------------------------------------
namespace {

double MseImpl(const Eigen::Ref<const Eigen::MatrixXd>& p,
               const Eigen::Ref<const Eigen::MatrixXd>& t, Eigen::Ref<Eigen::MatrixXd>* grad) {
  assert(p.rows() == t.rows() && p.cols() == t.cols() && p.size() > 0);
  const double n = static_cast<double>(p.size());
  const Eigen::MatrixXd r = p - t;
  if (grad != nullptr) *grad = (2.0 / n) * r;
  return r.squaredNorm() / n;
}

double HuberImpl(const Eigen::Ref<const Eigen::MatrixXd>& p,
                 const Eigen::Ref<const Eigen::MatrixXd>& t, double delta,
                 Eigen::Ref<Eigen::MatrixXd>* grad) {
  assert(p.rows() == t.rows() && p.cols() == t.cols() && p.size() > 0);
  assert(std::isfinite(delta) && delta > 0.0);
  const double n = static_cast<double>(p.size());
  const Eigen::ArrayXXd r = (p - t).array();
  const Eigen::ArrayXXd a = r.abs();
  const Eigen::ArrayXXd l = (a <= delta).select(0.5 * r.square(), delta * (a - 0.5 * delta));
  if (grad != nullptr) grad->array() = r.min(delta).max(-delta) / n;
  return l.sum() / n;
}

}  // namespace

double MeanSquaredError(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                        const Eigen::Ref<const Eigen::MatrixXd>& target) {
  return MseImpl(prediction, target, nullptr);
}

double MeanSquaredError(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                        const Eigen::Ref<const Eigen::MatrixXd>& target, Eigen::MatrixXd* grad) {
  grad->resize(prediction.rows(), prediction.cols());
  Eigen::Ref<Eigen::MatrixXd> g(*grad);
  return MseImpl(prediction, target, &g);
}

double MeanSquaredError(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                        const Eigen::Ref<const Eigen::MatrixXd>& target, Eigen::VectorXd* grad) {
  assert(prediction.cols() == 1);
  grad->resize(prediction.rows());
  Eigen::Ref<Eigen::MatrixXd> g(*grad);
  return MseImpl(prediction, target, &g);
}

double HuberLoss(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                 const Eigen::Ref<const Eigen::MatrixXd>& target, double delta) {
  return HuberImpl(prediction, target, delta, nullptr);
}

double HuberLoss(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                 const Eigen::Ref<const Eigen::MatrixXd>& target, double delta,
                 Eigen::MatrixXd* grad) {
  grad->resize(prediction.rows(), prediction.cols());
  Eigen::Ref<Eigen::MatrixXd> g(*grad);
  return HuberImpl(prediction, target, delta, &g);
}

double HuberLoss(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                 const Eigen::Ref<const Eigen::MatrixXd>& target, double delta,
                 Eigen::VectorXd* grad) {
  assert(prediction.cols() == 1);
  grad->resize(prediction.rows());
  Eigen::Ref<Eigen::MatrixXd> g(*grad);
  return HuberImpl(prediction, target, delta, &g);
}

}  // namespace safetune::nn
