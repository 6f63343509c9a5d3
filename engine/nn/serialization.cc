#include "engine/nn/serialization.h"

#include <cmath>
#include <limits>

#include "engine/common/fail.h"
#include "engine/common/json_double.h"

namespace safetune::nn {

namespace {

std::string Shape(Eigen::Index rows, Eigen::Index cols) {
  return std::to_string(rows) + "x" + std::to_string(cols);
}

// Reads a matrix field and checks its shape.
bool ReadMatrix(const nlohmann::json& j, const std::string& key, Eigen::Index rows,
                Eigen::Index cols, Eigen::MatrixXd* out, std::string* why) {
  if (!j.contains(key)) return Fail(why, key + ": missing");
  std::string inner;
  std::optional<Eigen::MatrixXd> m = MatrixFromJson(j.at(key), &inner);
  if (!m) return Fail(why, key + ": " + inner);
  if (m->rows() != rows || m->cols() != cols)
    return Fail(why, key + ": shape " + Shape(m->rows(), m->cols()) + ", architecture says " +
                         Shape(rows, cols));
  *out = std::move(*m);
  return true;
}

bool ReadVector(const nlohmann::json& j, const std::string& key, Eigen::Index size,
                Eigen::VectorXd* out, std::string* why) {
  if (!j.contains(key)) return Fail(why, key + ": missing");
  std::string inner;
  std::optional<Eigen::VectorXd> v = VectorFromJson(j.at(key), &inner);
  if (!v) return Fail(why, key + ": " + inner);
  if (v->size() != size)
    return Fail(why, key + ": size " + std::to_string(v->size()) + ", architecture says " +
                         std::to_string(size));
  *out = std::move(*v);
  return true;
}

}  // namespace

bool ReadInt(const nlohmann::json& j, const std::string& key, int* out, std::string* why) {
  if (!j.is_object() || !j.contains(key)) return Fail(why, key + ": missing");
  const nlohmann::json& v = j.at(key);
  if (!v.is_number_integer()) return Fail(why, key + ": expected an integer");
  const long long x = v.get<long long>();
  if (x < std::numeric_limits<int>::min() || x > std::numeric_limits<int>::max())
    return Fail(why, key + ": out of range");
  *out = static_cast<int>(x);
  return true;
}

bool ReadDouble(const nlohmann::json& j, const std::string& key, double* out, std::string* why) {
  if (!j.is_object() || !j.contains(key)) return Fail(why, key + ": missing");
  const nlohmann::json& v = j.at(key);
  if (!v.is_number()) return Fail(why, key + ": expected a number");
  const double x = v.get<double>();
  if (!std::isfinite(x)) return Fail(why, key + ": not finite");
  *out = x;
  return true;
}

bool CheckHeader(const nlohmann::json& j, const std::string& kind, std::string* why) {
  if (!j.is_object()) return Fail(why, kind + ": expected a JSON object");
  int version = 0;
  std::string inner;
  if (!ReadInt(j, "format_version", &version, &inner)) return Fail(why, kind + ": " + inner);
  if (version != kFormatVersion)
    return Fail(why, kind + ": format_version " + std::to_string(version) +
                         " is not supported (this build reads " + std::to_string(kFormatVersion) +
                         ")");
  if (!j.contains("kind") || !j.at("kind").is_string())
    return Fail(why, kind + ": kind: missing or not a string");
  const std::string stored = j.at("kind").get<std::string>();
  if (stored != kind) return Fail(why, "expected kind \"" + kind + "\", got \"" + stored + "\"");
  return true;
}

// ---------------------------------------------------------------------------------------------
nlohmann::json DenseToJson(const Dense& layer) {
  return nlohmann::json{{"weight", MatrixToJson(layer.weight)}, {"bias", VectorToJson(layer.bias)}};
}

std::optional<Dense> DenseFromJson(const nlohmann::json& j, int input_size, int output_size,
                                   std::string* why) {
  if (!j.is_object()) {
    Fail(why, "expected a JSON object");
    return std::nullopt;
  }
  Dense layer;
  if (!ReadMatrix(j, "weight", output_size, input_size, &layer.weight, why)) return std::nullopt;
  if (!ReadVector(j, "bias", output_size, &layer.bias, why)) return std::nullopt;
  return layer;
}

// ---------------------------------------------------------------------------------------------
nlohmann::json ArchitectureToJson(const Mlp::Architecture& a) {
  return nlohmann::json{{"input_size", a.input_size},
                        {"hidden_sizes", a.hidden_sizes},
                        {"output_size", a.output_size}};
}

std::optional<Mlp::Architecture> MlpArchitectureFromJson(const nlohmann::json& j,
                                                         std::string* why) {
  Mlp::Architecture a;
  if (!j.is_object()) {
    Fail(why, "architecture: expected a JSON object");
    return std::nullopt;
  }
  std::string inner;
  if (!ReadInt(j, "input_size", &a.input_size, &inner) ||
      !ReadInt(j, "output_size", &a.output_size, &inner)) {
    Fail(why, "architecture: " + inner);
    return std::nullopt;
  }
  if (!j.contains("hidden_sizes") || !j.at("hidden_sizes").is_array()) {
    Fail(why, "architecture: hidden_sizes: missing or not an array");
    return std::nullopt;
  }
  for (const nlohmann::json& w : j.at("hidden_sizes")) {
    if (!w.is_number_integer() || w.get<long long>() < 1 || w.get<long long>() > 1000000) {
      Fail(why, "architecture: hidden_sizes: entries must be positive integers");
      return std::nullopt;
    }
    a.hidden_sizes.push_back(w.get<int>());
  }
  if (!a.IsValid(&inner)) {
    Fail(why, "architecture: " + inner);
    return std::nullopt;
  }
  return a;
}

nlohmann::json ArchitectureToJson(const Lstm::Architecture& a) {
  return nlohmann::json{{"input_size", a.input_size}, {"hidden_size", a.hidden_size}};
}

std::optional<Lstm::Architecture> LstmArchitectureFromJson(const nlohmann::json& j,
                                                           std::string* why) {
  Lstm::Architecture a;
  std::string inner;
  if (!ReadInt(j, "input_size", &a.input_size, &inner) ||
      !ReadInt(j, "hidden_size", &a.hidden_size, &inner) || !a.IsValid(&inner)) {
    Fail(why, "architecture: " + inner);
    return std::nullopt;
  }
  return a;
}

std::string Describe(const Mlp::Architecture& a) {
  std::string s = std::to_string(a.input_size) + "-[";
  for (std::size_t k = 0; k < a.hidden_sizes.size(); ++k) {
    if (k > 0) s += ",";
    s += std::to_string(a.hidden_sizes[k]);
  }
  return s + "]-" + std::to_string(a.output_size);
}

std::string Describe(const Lstm::Architecture& a) {
  return "lstm(" + std::to_string(a.input_size) + "->" + std::to_string(a.hidden_size) + ")";
}

// ---------------------------------------------------------------------------------------------
nlohmann::json MlpToJson(const Mlp& net) {
  nlohmann::json layers = nlohmann::json::array();
  for (const Dense& l : net.layers()) layers.push_back(DenseToJson(l));
  return nlohmann::json{{"format_version", kFormatVersion},
                        {"kind", "mlp"},
                        {"architecture", ArchitectureToJson(net.architecture())},
                        {"layers", std::move(layers)}};
}

std::optional<Mlp> MlpFromJson(const nlohmann::json& j, const Mlp::Architecture* expected,
                               std::string* why) {
  std::string inner;
  if (!CheckHeader(j, "mlp", why)) return std::nullopt;
  if (!j.contains("architecture")) {
    Fail(why, "mlp: architecture: missing");
    return std::nullopt;
  }
  std::optional<Mlp::Architecture> arch = MlpArchitectureFromJson(j.at("architecture"), &inner);
  if (!arch) {
    Fail(why, "mlp: " + inner);
    return std::nullopt;
  }
  if (expected != nullptr && !(*arch == *expected)) {
    Fail(why, "mlp: architecture mismatch: stored " + Describe(*arch) + ", expected " +
                  Describe(*expected));
    return std::nullopt;
  }
  Mlp net(*arch);
  if (!j.contains("layers") || !j.at("layers").is_array() ||
      j.at("layers").size() != net.layers().size()) {
    Fail(why,
         "mlp: layers: expected an array of " + std::to_string(net.layers().size()) + " layers");
    return std::nullopt;
  }
  for (std::size_t k = 0; k < net.layers().size(); ++k) {
    const Dense& shape = net.layers()[k];
    std::optional<Dense> layer =
        DenseFromJson(j.at("layers").at(k), shape.input_size(), shape.output_size(), &inner);
    if (!layer) {
      Fail(why, "mlp: layers[" + std::to_string(k) + "]." + inner);
      return std::nullopt;
    }
    net.mutable_layers()[k] = std::move(*layer);
  }
  return net;
}

nlohmann::json LstmToJson(const Lstm& lstm) {
  return nlohmann::json{{"format_version", kFormatVersion},
                        {"kind", "lstm"},
                        {"architecture", ArchitectureToJson(lstm.architecture())},
                        {"gate_order", "ifgo"},
                        {"input_weight", MatrixToJson(lstm.input_weight)},
                        {"recurrent_weight", MatrixToJson(lstm.recurrent_weight)},
                        {"bias", VectorToJson(lstm.bias)}};
}

std::optional<Lstm> LstmFromJson(const nlohmann::json& j, const Lstm::Architecture* expected,
                                 std::string* why) {
  std::string inner;
  if (!CheckHeader(j, "lstm", why)) return std::nullopt;
  if (!j.contains("architecture")) {
    Fail(why, "lstm: architecture: missing");
    return std::nullopt;
  }
  std::optional<Lstm::Architecture> arch = LstmArchitectureFromJson(j.at("architecture"), &inner);
  if (!arch) {
    Fail(why, "lstm: " + inner);
    return std::nullopt;
  }
  if (expected != nullptr && !(*arch == *expected)) {
    Fail(why, "lstm: architecture mismatch: stored " + Describe(*arch) + ", expected " +
                  Describe(*expected));
    return std::nullopt;
  }
  if (!j.contains("gate_order") || !j.at("gate_order").is_string() ||
      j.at("gate_order").get<std::string>() != "ifgo") {
    Fail(why, "lstm: gate_order: expected \"ifgo\"");
    return std::nullopt;
  }
  Lstm lstm(*arch);
  const Eigen::Index g = 4 * arch->hidden_size;
  if (!ReadMatrix(j, "input_weight", g, arch->input_size, &lstm.input_weight, &inner) ||
      !ReadMatrix(j, "recurrent_weight", g, arch->hidden_size, &lstm.recurrent_weight, &inner) ||
      !ReadVector(j, "bias", g, &lstm.bias, &inner)) {
    Fail(why, "lstm: " + inner);
    return std::nullopt;
  }
  return lstm;
}

}  // namespace safetune::nn
