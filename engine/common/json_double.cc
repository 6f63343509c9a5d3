#include "engine/common/json_double.h"

#include <cassert>
#include <cmath>

namespace safetune {

nlohmann::json VectorToJson(const Eigen::VectorXd& v) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    assert(std::isfinite(v[i]));
    out.push_back(v[i]);
  }
  return out;
}

nlohmann::json MatrixToJson(const Eigen::MatrixXd& m) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    out.push_back(VectorToJson(m.row(r).transpose()));
  }
  return out;
}

std::optional<Eigen::VectorXd> VectorFromJson(const nlohmann::json& j, std::string* why) {
  if (!j.is_array()) {
    if (why) *why = "expected an array of numbers";
    return std::nullopt;
  }
  Eigen::VectorXd v(static_cast<Eigen::Index>(j.size()));
  for (std::size_t i = 0; i < j.size(); ++i) {
    if (!j[i].is_number()) {
      if (why) *why = "entry " + std::to_string(i) + " is not a number";
      return std::nullopt;
    }
    const double x = j[i].get<double>();
    if (!std::isfinite(x)) {
      if (why) *why = "entry " + std::to_string(i) + " is not finite";
      return std::nullopt;
    }
    v[static_cast<Eigen::Index>(i)] = x;
  }
  return v;
}

std::optional<Eigen::MatrixXd> MatrixFromJson(const nlohmann::json& j, std::string* why) {
  if (!j.is_array()) {
    if (why) *why = "expected an array of rows";
    return std::nullopt;
  }
  const auto rows = static_cast<Eigen::Index>(j.size());
  Eigen::MatrixXd m;
  for (Eigen::Index r = 0; r < rows; ++r) {
    std::string row_why;
    std::optional<Eigen::VectorXd> row = VectorFromJson(j[static_cast<std::size_t>(r)], &row_why);
    if (!row) {
      if (why) *why = "row " + std::to_string(r) + ": " + row_why;
      return std::nullopt;
    }
    if (r == 0) m.resize(rows, row->size());
    if (row->size() != m.cols()) {
      if (why)
        *why = "row " + std::to_string(r) + " has " + std::to_string(row->size()) +
               " entries, expected " + std::to_string(m.cols());
      return std::nullopt;
    }
    m.row(r) = row->transpose();
  }
  if (rows == 0) m.resize(0, 0);
  return m;
}

}  // namespace safetune
