// MilpModel: a solver-neutral mixed-integer linear program, as plain data.
//
// Every MILP the engine builds (the ReLU encoding of the Q-network, the chance constraints, the
// clinician's hard limits) is written into one MilpModel, which a MilpSolver backend (CBC today)
// solves and which can be exported as CPLEX-LP or free-MPS text for audit and for cross-checks
// with a second solver. The sense is fixed: the model always MINIMISES
//
//     objective_offset + sum_j cost_j x_j
//     subject to  row_lower_i <= sum_j a_ij x_j <= row_upper_i,   lower_j <= x_j <= upper_j,
//                 x_j integer for every variable marked integer.
//
// A maximisation (e.g. "maximise Q") is formulated as minimising −Q: CBC 2.10.8 mishandles
// incumbents on maximisation models (Cbc #296), see docs/decisions/milp.md.
//
// Usage:
//   MilpModel m;
//   int x = m.AddVariable(0.0, 4.0, /*is_integer=*/false, "x", /*cost=*/-1.0);
//   int y = m.AddVariable(0.0, 1.0, /*is_integer=*/true, "y");
//   m.AddRow({{x, 1.0}, {y, -4.0}}, -kMilpInfinity, 0.0, "x_le_4y");
//   std::string lp = ToLpString(m);
//
// Infinite bounds are ±kMilpInfinity (≥ 1e30 in magnitude counts as infinite).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace safetune {

inline constexpr double kMilpInfinity = 1e30;

struct MilpVariable {
  double lower = 0.0;
  double upper = kMilpInfinity;
  bool is_integer = false;
  double cost = 0.0;
  std::string name;  // unique, [A-Za-z_][A-Za-z0-9_.]* (exporters rely on it)
};

struct MilpRow {
  std::vector<int> index;     // column indices, distinct
  std::vector<double> value;  // same size as index
  double lower = -kMilpInfinity;
  double upper = kMilpInfinity;
  std::string name;  // unique among rows, same alphabet as variable names
};

class MilpModel {
 public:
  // Appends a variable and returns its column index. Names must be unique (IsValid checks).
  int AddVariable(double lower, double upper, bool is_integer, std::string name, double cost = 0.0);
  // Appends a row lower <= sum value*x[index] <= upper; returns its row index. Terms with the
  // same column are merged.
  int AddRow(const std::vector<std::pair<int, double>>& terms, double lower, double upper,
             std::string name);

  int num_variables() const { return static_cast<int>(variables_.size()); }
  int num_rows() const { return static_cast<int>(rows_.size()); }
  int num_integer_variables() const;
  const MilpVariable& variable(int j) const { return variables_[j]; }
  MilpVariable& mutable_variable(int j) { return variables_[j]; }
  const MilpRow& row(int i) const { return rows_[i]; }
  MilpRow& mutable_row(int i) { return rows_[i]; }
  // Sets the coefficient of column j in row i (adds the term if absent).
  void SetCoefficient(int i, int j, double value);
  const std::vector<MilpVariable>& variables() const { return variables_; }
  const std::vector<MilpRow>& rows() const { return rows_; }

  double objective_offset() const { return objective_offset_; }
  void set_objective_offset(double c) { objective_offset_ = c; }
  void AddCost(int j, double c) { variables_[j].cost += c; }

  // Finite data, indices in range, lower <= upper, unique well-formed names.
  bool IsValid(std::string* why) const;

  // Objective value at x (size num_variables()).
  double Objective(const Eigen::VectorXd& x) const;
  // Largest violation of any bound, row or integrality at x; *where names it (may be null).
  double MaxViolation(const Eigen::VectorXd& x, std::string* where) const;

 private:
  std::vector<MilpVariable> variables_;
  std::vector<MilpRow> rows_;
  double objective_offset_ = 0.0;
};

// CPLEX LP text ("Minimize / Subject To / Bounds / Generals / End"), readable by glpsol --lp
// and cbc. Ranged rows become two rows named <name>_lo and <name>_hi. The objective offset is
// written as the coefficient of a variable `obj_offset_one` fixed to 1, so that every reader
// reports the same objective value.
std::string ToLpString(const MilpModel& model);
// Free-format MPS text (glpsol --freemps, cbc). Same offset convention as ToLpString.
std::string ToMpsString(const MilpModel& model);

}  // namespace safetune
