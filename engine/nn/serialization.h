// Versioned JSON for network parameters (bit-exact).
//
// Trained weights are shipped as artifacts (algorithm.md §4) and stored with sessions, so their
// JSON form is a contract: every document carries "format_version" and "kind" and describes its
// architecture, and reading checks all three before touching the weights. A document written by
// another format version, for another kind of network, or for another architecture than the
// caller expects, is rejected with a message naming the mismatch — never silently reshaped.
// Doubles go through engine/common/json_double.h, so a round trip reproduces every bit.
//
//   {"format_version": 1, "kind": "mlp",
//    "architecture": {"input_size": 3, "hidden_sizes": [32, 32], "output_size": 1},
//    "layers": [{"weight": [[...], ...], "bias": [...]}, ...]}
//   {"format_version": 1, "kind": "lstm",
//    "architecture": {"input_size": 4, "hidden_size": 32},
//    "gate_order": "ifgo", "input_weight": [[...]], "recurrent_weight": [[...]], "bias": [...]}
//
// Usage:
//   nlohmann::json j = safetune::nn::MlpToJson(net);
//   std::string why;
//   std::optional<safetune::nn::Mlp> back = safetune::nn::MlpFromJson(j, &expected_arch, &why);
//   if (!back) { ... why says e.g. "mlp: architecture mismatch: ..." }
#pragma once

#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "engine/nn/dense.h"
#include "engine/nn/lstm.h"

namespace safetune::nn {

// The format this build writes and the only one it reads.
inline constexpr int kFormatVersion = 1;

// Checks j is an object with "format_version" == kFormatVersion and "kind" == kind.
bool CheckHeader(const nlohmann::json& j, const std::string& kind, std::string* why);

// A layer as {"weight": rows, "bias": [...]}; reading checks the shape against the arguments.
nlohmann::json DenseToJson(const Dense& layer);
std::optional<Dense> DenseFromJson(const nlohmann::json& j, int input_size, int output_size,
                                   std::string* why);

nlohmann::json ArchitectureToJson(const Mlp::Architecture& architecture);
std::optional<Mlp::Architecture> MlpArchitectureFromJson(const nlohmann::json& j, std::string* why);
nlohmann::json ArchitectureToJson(const Lstm::Architecture& architecture);
std::optional<Lstm::Architecture> LstmArchitectureFromJson(const nlohmann::json& j,
                                                           std::string* why);
// One-line descriptions for messages, e.g. "3-[32,32]-1" and "lstm(4->32)".
std::string Describe(const Mlp::Architecture& architecture);
std::string Describe(const Lstm::Architecture& architecture);

// Whole networks with header. `expected` (may be null) is the architecture the caller needs;
// a stored architecture that differs is rejected.
nlohmann::json MlpToJson(const Mlp& net);
std::optional<Mlp> MlpFromJson(const nlohmann::json& j, const Mlp::Architecture* expected,
                               std::string* why);
nlohmann::json LstmToJson(const Lstm& lstm);
std::optional<Lstm> LstmFromJson(const nlohmann::json& j, const Lstm::Architecture* expected,
                                 std::string* why);

// Small readers shared with other documents: false (and *why = "<key>: ...") when the key is
// missing or has the wrong type. Integers must be JSON integers.
bool ReadInt(const nlohmann::json& j, const std::string& key, int* out, std::string* why);
bool ReadDouble(const nlohmann::json& j, const std::string& key, double* out, std::string* why);

}  // namespace safetune::nn
