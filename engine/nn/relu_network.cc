#include "engine/nn/relu_network.h"

#include <cassert>

namespace safetune {

bool ReluNetwork::IsValid(std::string* why) const {
  auto fail = [&](std::string msg) {
    if (why) *why = std::move(msg);
    return false;
  };
  if (layers.empty()) return fail("network has no layers");
  for (std::size_t k = 0; k < layers.size(); ++k) {
    const DenseLayerWeights& l = layers[k];
    const std::string name = "layer " + std::to_string(k);
    if (l.weight.rows() == 0 || l.weight.cols() == 0) return fail(name + " is empty");
    if (l.bias.size() != l.weight.rows()) return fail(name + ": bias size != weight rows");
    if (k > 0 && l.weight.cols() != layers[k - 1].weight.rows())
      return fail(name + ": input size does not match the previous layer's output size");
    if (!l.weight.allFinite() || !l.bias.allFinite()) return fail(name + " has non-finite weights");
  }
  if (layers.back().weight.rows() != 1) return fail("output layer must have exactly one row");
  return true;
}

int ReluNetwork::input_size() const {
  return layers.empty() ? 0 : static_cast<int>(layers.front().weight.cols());
}

double ReluNetwork::Evaluate(const Eigen::VectorXd& u) const {
  assert(!layers.empty() && u.size() == input_size());
  Eigen::VectorXd h = u;
  for (std::size_t k = 0; k + 1 < layers.size(); ++k) {
    h = (layers[k].weight * h + layers[k].bias).cwiseMax(0.0);
  }
  return (layers.back().weight * h + layers.back().bias)(0);
}

std::vector<Eigen::VectorXd> ReluNetwork::HiddenPreActivations(const Eigen::VectorXd& u) const {
  assert(!layers.empty() && u.size() == input_size());
  std::vector<Eigen::VectorXd> out;
  Eigen::VectorXd h = u;
  for (std::size_t k = 0; k + 1 < layers.size(); ++k) {
    Eigen::VectorXd v = layers[k].weight * h + layers[k].bias;
    h = v.cwiseMax(0.0);
    out.push_back(std::move(v));
  }
  return out;
}

}  // namespace safetune
