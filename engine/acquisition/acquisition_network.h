// AcquisitionNetwork: history encoder + Q-function, trained end to end by deep Q-learning.
//
// This is the meta-learned part of the method (algorithm.md §2, §4). At decision time the policy
// calls Encode(history) once, then hands QNetworkForMilp(Z) — a safetune::ReluNetwork over the
// candidate action U with Z folded into the first layer's bias — to the MILP encoder.
// During meta-training (engine/meta) the DQN loss on Q(U, Encode(history)) is backpropagated
// through the Q layers into Z and on through the encoder's projection and LSTM (BPTT); all
// trainable weights form one flat vector for nn::Adam, and the target network is a second
// AcquisitionNetwork updated softly, φ ← τθ + (1 − τ)φ.
//
// Flat parameter layout: encoder (LSTM: W, U, b; then projection: weight, bias), then the Q MLP
// (layer by layer: weight column-major, bias). Normalization constants are fixed data, not
// parameters.
//
// Usage:
//   AcquisitionNetwork::Architecture arch;            // ADMETS-sized defaults
//   AcquisitionNetwork net(arch);
//   std::mt19937_64 rng(seed);
//   net.Initialize(&rng);
//   AcquisitionNetwork::Workspace ws;
//   double q = net.Evaluate(history_steps, u, &ws);    // forward with caches
//   Eigen::VectorXd grad = Eigen::VectorXd::Zero(net.num_parameters());
//   net.Backward(ws, dloss_dq, grad);                  // into Q, Z, projection and LSTM
//   ...adam.Step(grad, &params); net.SetParameters(params);
//   target.SoftUpdateFrom(net, 0.01);
//   const Eigen::VectorXd& z = net.Encode(history_steps, &ws.encoder);
//   safetune::ReluNetwork for_milp = net.QNetworkForMilp(z);
#pragma once

#include <optional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "engine/acquisition/history_encoder.h"
#include "engine/acquisition/q_function.h"
#include "engine/nn/relu_network.h"

namespace safetune::acquisition {

class AcquisitionNetwork {
 public:
  struct Architecture {
    HistoryEncoder::Architecture encoder;        // per-step sizes, LSTM width, size of Z
    int query_size = 1;                          // size of the candidate action U
    std::vector<int> q_hidden_sizes = {32, 32};  // Q's ReLU widths

    bool IsValid(std::string* why) const;
    bool operator==(const Architecture&) const = default;
    QFunction::Architecture q() const {
      return {.query_size = query_size,
              .embedding_size = encoder.embedding_size,
              .hidden_sizes = q_hidden_sizes};
    }
  };

  struct Workspace {
    HistoryEncoder::Workspace encoder;
    QFunction::Workspace q;
  };

  AcquisitionNetwork() = default;
  // Zero weights, identity normalization. Precondition: architecture.IsValid().
  explicit AcquisitionNetwork(const Architecture& architecture);
  // Assembles a network from parts (e.g. read from JSON). Preconditions: the parts' architectures
  // agree with `architecture`.
  AcquisitionNetwork(const Architecture& architecture, HistoryEncoder encoder, QFunction q);

  const Architecture& architecture() const { return architecture_; }
  void Initialize(std::mt19937_64* rng);  // encoder first, then Q, from the same engine

  const HistoryEncoder& encoder() const { return encoder_; }
  HistoryEncoder& mutable_encoder() { return encoder_; }
  const QFunction& q_function() const { return q_; }
  QFunction& mutable_q_function() { return q_; }

  // Z for a history (step_size × T, T >= 0). Returns ws->embedding.
  const Eigen::VectorXd& Encode(const Eigen::Ref<const Eigen::MatrixXd>& steps,
                                HistoryEncoder::Workspace* ws) const {
    return encoder_.Encode(steps, ws);
  }
  // Q(U, Z) for a precomputed Z.
  double Q(const Eigen::Ref<const Eigen::VectorXd>& u, const Eigen::Ref<const Eigen::VectorXd>& z,
           QFunction::Workspace* ws) const {
    return q_.Evaluate(u, z, ws);
  }

  // Q(U, Encode(steps)), keeping every cache needed by Backward.
  double Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& steps,
                  const Eigen::Ref<const Eigen::VectorXd>& u, Workspace* ws) const;

  // After Evaluate(steps, u, ws), for a loss L with dL/dQ = dq:
  // grad (num_parameters entries) += dq · dQ/dθ over ALL parameters — the Q layers, and through
  // Z the encoder's projection and the LSTM (backpropagation through time).
  void Backward(const Workspace& ws, double dq, Eigen::Ref<Eigen::VectorXd> grad) const;

  // The Q-network over U alone for a fixed Z (Z folded into the first layer's bias):
  // QNetworkForMilp(z).Evaluate(u) == Q(u, z) up to rounding.
  ReluNetwork QNetworkForMilp(const Eigen::Ref<const Eigen::VectorXd>& z) const {
    return q_.FoldEmbedding(z);
  }

  int num_parameters() const { return encoder_.num_parameters() + q_.num_parameters(); }
  Eigen::VectorXd GetParameters() const;
  void GetParameters(Eigen::Ref<Eigen::VectorXd> out) const;
  void SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params);

  // Target-network update φ ← τθ + (1 − τ)φ, where this network is φ and `online` is θ; the
  // normalization constants are copied from `online`.
  // Preconditions: online.architecture() == architecture(), 0 <= tau <= 1.
  void SoftUpdateFrom(const AcquisitionNetwork& online, double tau);

 private:
  Architecture architecture_;
  HistoryEncoder encoder_;
  QFunction q_;
};

// Versioned JSON (engine/nn/serialization.h conventions; kind "acquisition_network"):
//   {"format_version": 1, "kind": "acquisition_network",
//    "architecture": {"action_size", "outcome_size", "hidden_size", "embedding_size",
//                     "query_size", "q_hidden_sizes"},
//    "normalization": {"shift": [...], "scale": [...]},
//    "lstm": <lstm document>, "projection": {"weight", "bias"}, "q": <mlp document>}
// Round trips bit-exactly. Reading rejects another format version, kind or architecture (when
// `expected` is given), and any weight whose shape disagrees with the architecture.
nlohmann::json AcquisitionNetworkToJson(const AcquisitionNetwork& net);
std::optional<AcquisitionNetwork> AcquisitionNetworkFromJson(
    const nlohmann::json& j, const AcquisitionNetwork::Architecture* expected, std::string* why);
std::string Describe(const AcquisitionNetwork::Architecture& architecture);

}  // namespace safetune::acquisition
