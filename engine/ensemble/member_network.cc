#include "engine/ensemble/member_network.h"

#include <cassert>
#include <cmath>
#include <utility>

namespace safetune::ensemble {

namespace {
using RowMajorMutableMap =
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>, 0,
               Eigen::OuterStride<>>;
using MutableBiasMap = Eigen::Map<Eigen::VectorXd, 0, Eigen::InnerStride<>>;
}  // namespace

MemberNetwork::MemberNetwork(int input_size, std::vector<int> hidden_sizes, int output_size,
                             bool linear_skip)
    : hidden_sizes_(std::move(hidden_sizes)) {
  assert(!(linear_skip && hidden_sizes_.empty()));
  assert(input_size >= 1 && output_size >= 1);
  sizes_.clear();
  sizes_.push_back(input_size);
  for (int h : hidden_sizes_) {
    assert(h >= 1);
    sizes_.push_back(h);
  }
  sizes_.push_back(output_size);
  layer_offsets_.clear();
  int offset = 0;
  for (int l = 0; l < num_layers(); ++l) {
    layer_offsets_.push_back(offset);
    offset += fan_out(l) * (fan_in(l) + 1);
  }
  if (linear_skip) {
    skip_offset_ = offset;
    offset += output_size * input_size;
  }
  parameters_ = Eigen::VectorXd::Zero(offset);
}

MemberNetwork::RowMajorMap MemberNetwork::Weight(int layer) const {
  return RowMajorMap(parameters_.data() + layer_offsets_[layer], fan_out(layer), fan_in(layer),
                     Eigen::OuterStride<>(fan_in(layer) + 1));
}

MemberNetwork::BiasMap MemberNetwork::Bias(int layer) const {
  return BiasMap(parameters_.data() + layer_offsets_[layer] + fan_in(layer), fan_out(layer),
                 Eigen::InnerStride<>(fan_in(layer) + 1));
}

Eigen::MatrixXd MemberNetwork::SkipWeight() const {
  if (!has_skip()) return Eigen::MatrixXd(0, 0);
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      parameters_.data() + skip_offset_, output_size(), input_size());
}

void MemberNetwork::SetSkipWeight(const Eigen::MatrixXd& skip) {
  assert(has_skip() && skip.rows() == output_size() && skip.cols() == input_size());
  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      parameters_.data() + skip_offset_, output_size(), input_size()) = skip;
}

void MemberNetwork::SetOutputBias(const Eigen::VectorXd& bias) {
  assert(bias.size() == output_size());
  const int last = num_layers() - 1;
  MutableBiasMap(parameters_.data() + layer_offsets_[last] + fan_in(last), fan_out(last),
                 Eigen::InnerStride<>(fan_in(last) + 1)) = bias;
}

void MemberNetwork::InitializeGlorot(std::mt19937_64* rng) {
  for (int l = 0; l < num_layers(); ++l) {
    const double limit = std::sqrt(6.0 / static_cast<double>(fan_in(l) + fan_out(l)));
    std::uniform_real_distribution<double> uniform(-limit, limit);
    for (int j = 0; j < fan_out(l); ++j) {
      double* row = parameters_.data() + RowOffset(l, j);
      for (int k = 0; k < fan_in(l); ++k) row[k] = uniform(*rng);
      row[fan_in(l)] = 0.0;
    }
  }
  if (has_skip()) parameters_.tail(parameters_.size() - skip_offset_).setZero();
}

Eigen::MatrixXd MemberNetwork::Forward(const Eigen::MatrixXd& inputs) const {
  assert(inputs.rows() == input_size());
  Eigen::MatrixXd a = inputs;
  for (int l = 0; l < num_layers(); ++l) {
    Eigen::MatrixXd p = Weight(l) * a;
    p.colwise() += Bias(l);
    if (l + 1 < num_layers()) {
      a = p.array().tanh().matrix();
    } else {
      a = std::move(p);
    }
  }
  if (has_skip()) a.noalias() += SkipWeight() * inputs;
  return a;
}

double MemberNetwork::LossAndGradient(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& targets,
                                      double weight_decay, Eigen::VectorXd* gradient) const {
  assert(inputs.rows() == input_size() && targets.rows() == output_size());
  assert(inputs.cols() == targets.cols() && inputs.cols() >= 1);
  const double n = static_cast<double>(inputs.cols());
  const int L = num_layers();
  // activations[l] = a_l (a_0 = inputs); hidden ones are tanh outputs.
  std::vector<Eigen::MatrixXd> activations;
  activations.reserve(L + 1);
  activations.push_back(inputs);
  for (int l = 0; l < L; ++l) {
    Eigen::MatrixXd p = Weight(l) * activations.back();
    p.colwise() += Bias(l);
    if (l + 1 < L) {
      activations.push_back(p.array().tanh().matrix());
    } else {
      activations.push_back(std::move(p));
    }
  }
  Eigen::MatrixXd skip;
  if (has_skip()) {
    skip = SkipWeight();
    activations.back().noalias() += skip * inputs;
  }
  Eigen::MatrixXd delta = activations.back() - targets;  // output_size x n
  double loss = 0.5 * delta.squaredNorm() / n;
  for (int l = 0; l < L; ++l) loss += 0.5 * weight_decay * Weight(l).squaredNorm();
  if (has_skip()) loss += 0.5 * weight_decay * skip.squaredNorm();
  if (gradient == nullptr) return loss;

  gradient->setZero(num_parameters());
  delta /= n;  // ∂L/∂(output pre-activation)
  if (has_skip()) {
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> grad_s(
        gradient->data() + skip_offset_, output_size(), input_size());
    grad_s.noalias() = delta * inputs.transpose();
    grad_s += weight_decay * skip;
  }
  for (int l = L - 1; l >= 0; --l) {
    RowMajorMutableMap grad_w(gradient->data() + layer_offsets_[l], fan_out(l), fan_in(l),
                              Eigen::OuterStride<>(fan_in(l) + 1));
    MutableBiasMap grad_b(gradient->data() + layer_offsets_[l] + fan_in(l), fan_out(l),
                          Eigen::InnerStride<>(fan_in(l) + 1));
    grad_w.noalias() = delta * activations[l].transpose();
    grad_w += weight_decay * Weight(l);
    grad_b = delta.rowwise().sum();
    if (l > 0) {
      Eigen::MatrixXd back = Weight(l).transpose() * delta;
      delta = (back.array() * (1.0 - activations[l].array().square())).matrix();
    }
  }
  return loss;
}

Eigen::MatrixXd MemberNetwork::InputJacobian(const Eigen::VectorXd& z) const {
  assert(z.size() == input_size());
  const int L = num_layers();
  // Forward, keeping the tanh derivatives 1 - a².
  std::vector<Eigen::VectorXd> slopes;
  Eigen::VectorXd a = z;
  for (int l = 0; l + 1 < L; ++l) {
    Eigen::VectorXd p = Weight(l) * a + Bias(l);
    a = p.array().tanh().matrix();
    slopes.push_back((1.0 - a.array().square()).matrix());
  }
  Eigen::MatrixXd jac = Weight(0);
  for (int l = 1; l < L; ++l) {
    jac = slopes[l - 1].asDiagonal() * jac;
    jac = Weight(l) * jac;
  }
  if (has_skip()) jac += SkipWeight();
  return jac;
}

std::vector<DenseLayerWeights> MemberNetwork::ToLayers() const {
  std::vector<DenseLayerWeights> layers;
  for (int l = 0; l < num_layers(); ++l) {
    DenseLayerWeights layer;
    layer.weight = Weight(l);
    layer.bias = Bias(l);
    layers.push_back(std::move(layer));
  }
  return layers;
}

bool MemberNetwork::FromLayers(const std::vector<DenseLayerWeights>& layers,
                               const Eigen::MatrixXd* skip, MemberNetwork* out, std::string* why) {
  if (layers.empty()) {
    *why = "a member needs at least one layer";
    return false;
  }
  std::vector<int> hidden;
  for (size_t l = 0; l < layers.size(); ++l) {
    const DenseLayerWeights& layer = layers[l];
    const std::string name = "layer " + std::to_string(l);
    if (layer.weight.rows() < 1 || layer.weight.cols() < 1) {
      *why = name + ": empty weight matrix";
      return false;
    }
    if (layer.bias.size() != layer.weight.rows()) {
      *why = name + ": bias size " + std::to_string(layer.bias.size()) + " != weight rows " +
             std::to_string(layer.weight.rows());
      return false;
    }
    if (l > 0 && layer.weight.cols() != layers[l - 1].weight.rows()) {
      *why = name + ": weight cols " + std::to_string(layer.weight.cols()) +
             " != previous layer rows " + std::to_string(layers[l - 1].weight.rows());
      return false;
    }
    if (!layer.weight.allFinite() || !layer.bias.allFinite()) {
      *why = name + ": non-finite value";
      return false;
    }
    if (l + 1 < layers.size()) hidden.push_back(static_cast<int>(layer.weight.rows()));
  }
  const bool with_skip = skip != nullptr && skip->size() > 0;
  if (with_skip) {
    if (hidden.empty()) {
      *why = "a linear skip needs at least one hidden layer";
      return false;
    }
    if (skip->rows() != layers.back().weight.rows() ||
        skip->cols() != layers.front().weight.cols()) {
      *why = "skip must be output_size x input_size";
      return false;
    }
    if (!skip->allFinite()) {
      *why = "skip: non-finite value";
      return false;
    }
  }
  MemberNetwork net(static_cast<int>(layers.front().weight.cols()), hidden,
                    static_cast<int>(layers.back().weight.rows()), with_skip);
  if (with_skip) net.SetSkipWeight(*skip);
  for (int l = 0; l < net.num_layers(); ++l) {
    RowMajorMutableMap w(net.parameters_.data() + net.layer_offsets_[l], net.fan_out(l),
                         net.fan_in(l), Eigen::OuterStride<>(net.fan_in(l) + 1));
    MutableBiasMap b(net.parameters_.data() + net.layer_offsets_[l] + net.fan_in(l), net.fan_out(l),
                     Eigen::InnerStride<>(net.fan_in(l) + 1));
    w = layers[l].weight;
    b = layers[l].bias;
  }
  *out = std::move(net);
  return true;
}

bool MemberNetwork::AllFinite() const { return parameters_.allFinite(); }

}  // namespace safetune::ensemble
