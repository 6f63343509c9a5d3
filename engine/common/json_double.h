// Bit-exact doubles in JSON.
//
// nlohmann-json prints doubles with 17 significant digits, which round-trips every finite double,
// but it turns NaN and infinities into `null` (nlohmann/json#70). Engine state that must serialize
// bit-exactly (GP state, network weights) goes through these helpers: finite values are written as
// numbers, and reading anything that is not a finite number is an error the caller reports.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace safetune {

// Writes a vector as a JSON array of numbers. Precondition: every entry is finite.
nlohmann::json VectorToJson(const Eigen::VectorXd& v);
// Writes a matrix as an array of rows. Precondition: every entry is finite.
nlohmann::json MatrixToJson(const Eigen::MatrixXd& m);

// Reads an array of finite numbers; std::nullopt (and *why set) when the value has another shape.
std::optional<Eigen::VectorXd> VectorFromJson(const nlohmann::json& j, std::string* why);
// Reads an array of equal-length rows of finite numbers.
std::optional<Eigen::MatrixXd> MatrixFromJson(const nlohmann::json& j, std::string* why);

}  // namespace safetune
