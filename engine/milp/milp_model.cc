#include "engine/milp/milp_model.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <unordered_set>

namespace safetune {

namespace {

bool IsInf(double v) { return std::abs(v) >= kMilpInfinity; }

bool WellFormedName(const std::string& s) {
  if (s.empty() || s.size() > 200) return false;
  auto alpha = [](char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_'; };
  if (!alpha(s[0])) return false;
  for (char c : s)
    if (!alpha(c) && !(c >= '0' && c <= '9') && c != '.') return false;
  return true;
}

std::string Num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

constexpr const char* kOffsetName = "obj_offset_one";

}  // namespace

int MilpModel::AddVariable(double lower, double upper, bool is_integer, std::string name,
                           double cost) {
  MilpVariable v;
  v.lower = lower;
  v.upper = upper;
  v.is_integer = is_integer;
  v.cost = cost;
  v.name = std::move(name);
  variables_.push_back(std::move(v));
  return num_variables() - 1;
}

int MilpModel::AddRow(const std::vector<std::pair<int, double>>& terms, double lower, double upper,
                      std::string name) {
  std::map<int, double> merged;
  for (const auto& [j, a] : terms) merged[j] += a;
  MilpRow r;
  for (const auto& [j, a] : merged) {
    if (a == 0.0) continue;
    r.index.push_back(j);
    r.value.push_back(a);
  }
  r.lower = lower;
  r.upper = upper;
  r.name = std::move(name);
  rows_.push_back(std::move(r));
  return num_rows() - 1;
}

void MilpModel::SetCoefficient(int i, int j, double value) {
  MilpRow& r = rows_[i];
  for (std::size_t k = 0; k < r.index.size(); ++k) {
    if (r.index[k] == j) {
      r.value[k] = value;
      return;
    }
  }
  r.index.push_back(j);
  r.value.push_back(value);
}

int MilpModel::num_integer_variables() const {
  return static_cast<int>(std::count_if(variables_.begin(), variables_.end(),
                                        [](const MilpVariable& v) { return v.is_integer; }));
}

bool MilpModel::IsValid(std::string* why) const {
  auto fail = [&](std::string msg) {
    if (why) *why = std::move(msg);
    return false;
  };
  std::unordered_set<std::string> names;
  for (int j = 0; j < num_variables(); ++j) {
    const MilpVariable& v = variables_[j];
    if (!WellFormedName(v.name)) return fail("variable " + std::to_string(j) + ": bad name");
    if (v.name == kOffsetName) return fail("variable name " + v.name + " is reserved");
    if (!names.insert(v.name).second) return fail("duplicate variable name " + v.name);
    if (std::isnan(v.lower) || std::isnan(v.upper) || !std::isfinite(v.cost))
      return fail("variable " + v.name + ": non-finite data");
    if (v.lower > v.upper) return fail("variable " + v.name + ": lower > upper");
  }
  names.clear();
  for (int i = 0; i < num_rows(); ++i) {
    const MilpRow& r = rows_[i];
    if (!WellFormedName(r.name)) return fail("row " + std::to_string(i) + ": bad name");
    if (!names.insert(r.name).second) return fail("duplicate row name " + r.name);
    if (r.index.size() != r.value.size()) return fail("row " + r.name + ": index/value sizes");
    if (std::isnan(r.lower) || std::isnan(r.upper)) return fail("row " + r.name + ": NaN bound");
    if (r.lower > r.upper) return fail("row " + r.name + ": lower > upper");
    for (std::size_t k = 0; k < r.index.size(); ++k) {
      if (r.index[k] < 0 || r.index[k] >= num_variables())
        return fail("row " + r.name + ": column index out of range");
      if (!std::isfinite(r.value[k])) return fail("row " + r.name + ": non-finite coefficient");
    }
  }
  if (!std::isfinite(objective_offset_)) return fail("non-finite objective offset");
  return true;
}

double MilpModel::Objective(const Eigen::VectorXd& x) const {
  double s = objective_offset_;
  for (int j = 0; j < num_variables(); ++j) s += variables_[j].cost * x(j);
  return s;
}

double MilpModel::MaxViolation(const Eigen::VectorXd& x, std::string* where) const {
  double worst = 0.0;
  auto note = [&](double v, const std::string& what) {
    if (v > worst) {
      worst = v;
      if (where) *where = what;
    }
  };
  for (int j = 0; j < num_variables(); ++j) {
    const MilpVariable& v = variables_[j];
    note(v.lower - x(j), "lower bound of " + v.name);
    note(x(j) - v.upper, "upper bound of " + v.name);
    if (v.is_integer) note(std::abs(x(j) - std::round(x(j))), "integrality of " + v.name);
  }
  for (const MilpRow& r : rows_) {
    double a = 0.0;
    for (std::size_t k = 0; k < r.index.size(); ++k) a += r.value[k] * x(r.index[k]);
    note(r.lower - a, "row " + r.name + " (lower)");
    note(a - r.upper, "row " + r.name + " (upper)");
  }
  return worst;
}

namespace {

void AppendTerms(std::string* out, const std::vector<int>& index, const std::vector<double>& value,
                 const MilpModel& m) {
  int on_line = 0;
  for (std::size_t k = 0; k < index.size(); ++k) {
    double a = value[k];
    *out += a < 0 ? " - " : " + ";
    *out += Num(std::abs(a)) + " " + m.variable(index[k]).name;
    if (++on_line == 6 && k + 1 < index.size()) {
      *out += "\n  ";
      on_line = 0;
    }
  }
  if (index.empty()) *out += " 0 " + std::string(kOffsetName);
}

}  // namespace

std::string ToLpString(const MilpModel& m) {
  std::string out = "\\ safetune MILP: " + std::to_string(m.num_variables()) + " columns, " +
                    std::to_string(m.num_rows()) + " rows, " +
                    std::to_string(m.num_integer_variables()) + " integer\nMinimize\n obj:";
  std::vector<int> idx;
  std::vector<double> val;
  for (int j = 0; j < m.num_variables(); ++j) {
    if (m.variable(j).cost != 0.0) {
      idx.push_back(j);
      val.push_back(m.variable(j).cost);
    }
  }
  AppendTerms(&out, idx, val, m);
  out += (m.objective_offset() < 0 ? " - " : " + ") + Num(std::abs(m.objective_offset())) + " " +
         kOffsetName + "\nSubject To\n";
  for (const MilpRow& r : m.rows()) {
    const bool lo = !IsInf(r.lower), hi = !IsInf(r.upper);
    auto emit = [&](const std::string& name, const char* op, double rhs) {
      out += " " + name + ":";
      AppendTerms(&out, r.index, r.value, m);
      out += std::string(" ") + op + " " + Num(rhs) + "\n";
    };
    if (lo && hi && r.lower == r.upper) {
      emit(r.name, "=", r.lower);
    } else if (lo && hi) {
      emit(r.name + "_lo", ">=", r.lower);
      emit(r.name + "_hi", "<=", r.upper);
    } else if (lo) {
      emit(r.name, ">=", r.lower);
    } else if (hi) {
      emit(r.name, "<=", r.upper);
    } else {
      emit(r.name, ">=", -1e30);
    }
  }
  out += "Bounds\n";
  for (const MilpVariable& v : m.variables()) {
    const bool lo = !IsInf(v.lower), hi = !IsInf(v.upper);
    if (lo && hi && v.lower == v.upper) {
      out += " " + v.name + " = " + Num(v.lower) + "\n";
    } else if (lo && hi) {
      out += " " + Num(v.lower) + " <= " + v.name + " <= " + Num(v.upper) + "\n";
    } else if (lo) {
      out += " " + v.name + " >= " + Num(v.lower) + "\n";
    } else if (hi) {
      out += " -inf <= " + v.name + " <= " + Num(v.upper) + "\n";
    } else {
      out += " " + v.name + " free\n";
    }
  }
  out += " " + std::string(kOffsetName) + " = 1\n";
  if (m.num_integer_variables() > 0) {
    out += "Generals\n";
    for (const MilpVariable& v : m.variables())
      if (v.is_integer) out += " " + v.name + "\n";
  }
  out += "End\n";
  return out;
}

std::string ToMpsString(const MilpModel& m) {
  // Column-wise coefficient lists.
  std::vector<std::vector<std::pair<int, double>>> cols(m.num_variables());
  for (int i = 0; i < m.num_rows(); ++i) {
    const MilpRow& r = m.row(i);
    for (std::size_t k = 0; k < r.index.size(); ++k) cols[r.index[k]].push_back({i, r.value[k]});
  }
  std::string out = "NAME safetune\nROWS\n N obj\n";
  auto row_name = [&](int i) { return "R_" + m.row(i).name; };
  for (int i = 0; i < m.num_rows(); ++i) {
    const MilpRow& r = m.row(i);
    const bool lo = !IsInf(r.lower), hi = !IsInf(r.upper);
    const char* t = (lo && hi && r.lower == r.upper) ? "E" : hi ? "L" : lo ? "G" : "N";
    out += std::string(" ") + t + " " + row_name(i) + "\n";
  }
  out += "COLUMNS\n";
  bool in_int = false;
  int marker = 0;
  for (int j = 0; j < m.num_variables(); ++j) {
    const MilpVariable& v = m.variable(j);
    if (v.is_integer != in_int) {
      out += std::string(" M") + std::to_string(marker++) + " 'MARKER' " +
             (v.is_integer ? "'INTORG'\n" : "'INTEND'\n");
      in_int = v.is_integer;
    }
    if (v.cost != 0.0) out += " " + v.name + " obj " + Num(v.cost) + "\n";
    for (const auto& [i, a] : cols[j])
      out += " " + v.name + " " + row_name(i) + " " + Num(a) + "\n";
    if (v.cost == 0.0 && cols[j].empty()) out += " " + v.name + " obj 0\n";
  }
  if (in_int) out += std::string(" M") + std::to_string(marker++) + " 'MARKER' 'INTEND'\n";
  out += std::string(" ") + kOffsetName + " obj " + Num(m.objective_offset()) + "\n";
  out += "RHS\n";
  for (int i = 0; i < m.num_rows(); ++i) {
    const MilpRow& r = m.row(i);
    const bool lo = !IsInf(r.lower), hi = !IsInf(r.upper);
    double rhs = hi ? r.upper : lo ? r.lower : 0.0;
    if (rhs != 0.0) out += " RHS " + row_name(i) + " " + Num(rhs) + "\n";
  }
  out += "RANGES\n";
  for (int i = 0; i < m.num_rows(); ++i) {
    const MilpRow& r = m.row(i);
    if (!IsInf(r.lower) && !IsInf(r.upper) && r.lower != r.upper)
      out += " RNG " + row_name(i) + " " + Num(r.upper - r.lower) + "\n";
  }
  out += "BOUNDS\n";
  for (const MilpVariable& v : m.variables()) {
    const bool lo = !IsInf(v.lower), hi = !IsInf(v.upper);
    if (lo && hi && v.lower == v.upper) {
      out += " FX BND " + v.name + " " + Num(v.lower) + "\n";
      continue;
    }
    if (!lo && !hi) {
      out += " FR BND " + v.name + "\n";
      continue;
    }
    out += lo ? " LO BND " + v.name + " " + Num(v.lower) + "\n" : " MI BND " + v.name + "\n";
    if (hi) out += " UP BND " + v.name + " " + Num(v.upper) + "\n";
  }
  out += std::string(" FX BND ") + kOffsetName + " 1\nENDATA\n";
  return out;
}

}  // namespace safetune
