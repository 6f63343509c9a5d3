#include "engine/acquisition/q_function.h"

#include <cassert>
#include <utility>

namespace safetune::acquisition {

bool QFunction::Architecture::IsValid(std::string* why) const {
  auto fail = [&](std::string msg) {
    if (why) *why = std::move(msg);
    return false;
  };
  if (query_size < 1) return fail("query_size must be >= 1");
  if (embedding_size < 1) return fail("embedding_size must be >= 1");
  if (hidden_sizes.empty()) return fail("hidden_sizes must name at least one ReLU layer");
  for (std::size_t k = 0; k < hidden_sizes.size(); ++k)
    if (hidden_sizes[k] < 1) return fail("hidden_sizes[" + std::to_string(k) + "] must be >= 1");
  return true;
}

QFunction::QFunction(const Architecture& architecture)
    : architecture_(architecture), mlp_(architecture.mlp()) {
  assert(architecture.IsValid(nullptr));
}

QFunction::QFunction(const Architecture& architecture, nn::Mlp mlp)
    : architecture_(architecture), mlp_(std::move(mlp)) {
  assert(architecture.IsValid(nullptr));
  assert(mlp_.architecture() == architecture.mlp());
}

void QFunction::Initialize(std::mt19937_64* rng) { mlp_.Initialize(nn::InitScheme::kHe, rng); }

double QFunction::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& u,
                           const Eigen::Ref<const Eigen::VectorXd>& z, Workspace* ws) const {
  assert(u.size() == architecture_.query_size && z.size() == architecture_.embedding_size);
  ws->input.resize(u.size() + z.size());
  ws->input.head(u.size()) = u;
  ws->input.tail(z.size()) = z;
  return mlp_.Forward(ws->input, &ws->mlp)(0, 0);
}

void QFunction::Backward(const Workspace& ws, double dq, Eigen::Ref<Eigen::VectorXd> grad,
                         Eigen::VectorXd* dz, Eigen::VectorXd* du) const {
  const Eigen::Matrix<double, 1, 1> dy(dq);
  if (dz == nullptr && du == nullptr) {
    mlp_.Backward(ws.mlp, dy, grad, nullptr);
    return;
  }
  Eigen::MatrixXd dinput;
  mlp_.Backward(ws.mlp, dy, grad, &dinput);
  if (du != nullptr) *du = dinput.col(0).head(architecture_.query_size);
  if (dz != nullptr) *dz = dinput.col(0).tail(architecture_.embedding_size);
}

ReluNetwork QFunction::FoldEmbedding(const Eigen::Ref<const Eigen::VectorXd>& z) const {
  assert(z.size() == architecture_.embedding_size);
  ReluNetwork net = mlp_.ToReluNetwork();
  const nn::Dense& first = mlp_.layers().front();
  const int q = architecture_.query_size;
  DenseLayerWeights& folded = net.layers.front();
  folded.weight = first.weight.leftCols(q);
  folded.bias = first.bias;
  folded.bias.noalias() += first.weight.rightCols(architecture_.embedding_size) * z;
  return net;
}

}  // namespace safetune::acquisition
