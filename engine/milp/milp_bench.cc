#include "engine/milp/milp_bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include <time.h>

#include "engine/milp/cbc_solver.h"
#include "engine/milp/safe_action_milp.h"
#include "engine/safety/normal.h"

namespace safetune {

ReluNetwork RandomQNetwork(int inputs, const std::vector<int>& hidden, int context_dims,
                           std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  ReluNetwork net;
  int fan_in = inputs + context_dims;
  std::vector<int> widths = hidden;
  widths.push_back(1);
  for (std::size_t k = 0; k < widths.size(); ++k) {
    const double sd = std::sqrt(2.0 / fan_in);
    Eigen::MatrixXd W(widths[k], fan_in);
    for (Eigen::Index i = 0; i < W.size(); ++i) W.data()[i] = sd * n01(rng);
    Eigen::VectorXd b(widths[k]);
    for (Eigen::Index i = 0; i < b.size(); ++i) b(i) = 0.1 * n01(rng);
    if (k == 0 && context_dims > 0) {
      Eigen::VectorXd z(context_dims);
      for (Eigen::Index i = 0; i < z.size(); ++i) z(i) = n01(rng);
      b += W.rightCols(context_dims) * z;
      W = Eigen::MatrixXd(W.leftCols(inputs));
    }
    net.layers.push_back({W, b});
    fan_in = widths[k];
  }
  return net;
}

bool MilpBenchOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (solves_small < 1 || solves_large < 1) return fail("solves must be >= 1");
  if (samples < 1) return fail("samples must be >= 1");
  if (!(time_limit_seconds > 0.0)) return fail("time_limit_seconds must be > 0");
  return true;
}

namespace {

// CPU time of the calling thread, ms: stable when other processes share the cores.
double ThreadCpuMs() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
}

struct CaseStats {
  std::vector<double> ms, cpu_ms;
  int optimal = 0, agree = 0, usable = 0;
  std::vector<int> binaries;
};

double Percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const double pos = p * (static_cast<double>(v.size()) - 1.0);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

nlohmann::json Summarize(const std::string& name, int dims, const std::string& hidden,
                         const CaseStats& s) {
  nlohmann::json j;
  const double n = static_cast<double>(s.ms.size());
  j["name"] = name;
  j["action_dims"] = dims;
  j["hidden"] = hidden;
  j["solves"] = static_cast<int>(s.ms.size());
  j["median_ms"] = Percentile(s.ms, 0.5);
  j["p95_ms"] = Percentile(s.ms, 0.95);
  j["max_ms"] = *std::max_element(s.ms.begin(), s.ms.end());
  j["median_cpu_ms"] = Percentile(s.cpu_ms, 0.5);
  j["p95_cpu_ms"] = Percentile(s.cpu_ms, 0.95);
  j["optimal_rate"] = s.optimal / n;
  j["agree_rate"] = s.agree / n;
  std::vector<double> b(s.binaries.begin(), s.binaries.end());
  j["median_binaries"] = Percentile(b, 0.5);
  return j;
}

// ADMETS-like safety data on the grid: a smooth mean that decreases with amplitude, a std that
// grows away from the observed region.
GridSafetySpec MakeGridSpec(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  GridSafetySpec s;
  const int G = 81;
  s.grid.resize(G);
  s.mu.resize(G);
  s.sigma.resize(G);
  const double c = 1.5 + 2.0 * U(*rng), w = 0.5 + U(*rng), seen = 1.0 + 2.0 * U(*rng);
  for (int g = 0; g < G; ++g) {
    const double a = 0.05 * g;  // 0 .. 4 V
    s.grid(g) = a;
    s.mu(g) = 1.0 / (1.0 + std::exp((a - c) / w));
    s.sigma(g) = 0.05 + 0.1 * std::abs(a - seen);
  }
  s.threshold = 0.3;
  s.epsilon = 0.05;
  s.last_safe = seen;
  s.max_step = 1.0;
  s.hard_max = 3.8;
  return s;
}

LinearizedChanceSpec MakeChanceSpec(int nu, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const int nx = 4;
  LinearizedChanceSpec s;
  s.A_bar = Eigen::MatrixXd::Identity(nx, nx);
  s.sigma_A = Eigen::MatrixXd::Constant(nx, nx, 0.01);
  s.B_bar.resize(nx, nu);
  s.sigma_B.resize(nx, nu);
  for (Eigen::Index i = 0; i < s.B_bar.size(); ++i) {
    s.B_bar.data()[i] = 0.3 * n01(*rng);
    s.sigma_B.data()[i] = 0.02 + 0.02 * std::abs(n01(*rng));
  }
  s.x_t = Eigen::VectorXd::Zero(nx);
  for (int d = 0; d < nx; ++d) s.x_t(d) = 0.2 * n01(*rng);
  s.x_ref = Eigen::VectorXd::Zero(nx);
  s.radius = Eigen::VectorXd::Constant(nx, std::numeric_limits<double>::infinity());
  s.radius(0) = 0.8;
  s.radius(1) = 0.8;
  s.epsilon = Eigen::VectorXd::Constant(nx, 0.2);
  s.lambda = 0.2;
  return s;
}

}  // namespace

nlohmann::json RunMilpBenchmark(const MilpBenchOptions& o) {
  CbcMilpSolver cbc;
  SafeMilpOptions opt;
  opt.solver.time_limit_seconds = o.time_limit_seconds;
  nlohmann::json cases = nlohmann::json::array();
  auto wanted = [&](const std::string& n) {
    return o.only.empty() || std::find(o.only.begin(), o.only.end(), n) != o.only.end();
  };

  if (wanted("grid_1d_2x32")) {
    CaseStats st;
    for (int i = 0; i < o.solves_small; ++i) {
      std::mt19937_64 rng(o.seed * 1000003 + i);
      const ReluNetwork net = RandomQNetwork(1, {32, 32}, 16, o.seed * 7919 + i);
      GridSafetySpec spec = MakeGridSpec(&rng);
      // The case measures solves: redraw the safety data until some grid point is allowed.
      while (EvaluateGridSafety(spec).allowed.empty()) spec = MakeGridSpec(&rng);
      const double cpu0 = ThreadCpuMs();
      GridProposal p = ProposeGridSetting(net, spec, 1.0, cbc, opt);
      st.cpu_ms.push_back(ThreadCpuMs() - cpu0);
      st.ms.push_back(p.seconds * 1e3);
      st.binaries.push_back(p.num_binaries);
      if (p.status == ProposalStatus::kOptimal) ++st.optimal;
      // Exact enumeration over the allowed grid points.
      const GridSafetyTable t = EvaluateGridSafety(spec);
      double best = -std::numeric_limits<double>::infinity();
      Eigen::VectorXd u(1);
      for (int g : t.allowed) {
        u(0) = spec.grid(g);
        best = std::max(best, (net.Evaluate(u) - p.q_bar) + t.prob_safe(g));
      }
      if (p.IsUsable() && std::abs(p.objective - best) <= 1e-6 * (1.0 + std::abs(best))) ++st.agree;
    }
    cases.push_back(Summarize("grid_1d_2x32", 1, "2x32", st));
  }

  struct Cont {
    std::string name;
    int steps, controls;
    std::vector<int> hidden;
    bool chance;
    int solves;
  };
  const std::vector<Cont> conts = {
      {"box_4d_2x32", 1, 4, {32, 32}, false, o.solves_small},
      {"seq_8d_2x32", 2, 4, {32, 32}, true, o.solves_large},
      {"box_4d_2x64", 1, 4, {64, 64}, false, o.solves_large},
  };
  for (const Cont& c : conts) {
    if (!wanted(c.name)) continue;
    CaseStats st;
    for (int i = 0; i < c.solves; ++i) {
      std::mt19937_64 rng(o.seed * 2000003 + i);
      const int dim = c.steps * c.controls;
      const ReluNetwork net = RandomQNetwork(dim, c.hidden, 16, o.seed * 104729 + i);
      ActionLimits lim;
      lim.steps = c.steps;
      lim.lower = -Eigen::VectorXd::Ones(c.controls);
      lim.upper = Eigen::VectorXd::Ones(c.controls);
      if (c.steps > 1) lim.max_rate = Eigen::VectorXd::Constant(c.controls, 0.5);
      LinearizedChanceSpec cs;
      if (c.chance) cs = MakeChanceSpec(dim, &rng);
      const double cpu0 = ThreadCpuMs();
      SequenceProposal p = ProposeActionSequence(net, lim, c.chance ? &cs : nullptr, 1.0, cbc, opt);
      st.cpu_ms.push_back(ThreadCpuMs() - cpu0);
      st.ms.push_back(p.seconds * 1e3);
      st.binaries.push_back(p.num_binaries);
      if (p.status == ProposalStatus::kOptimal) ++st.optimal;
      // Sampling bound: best objective over random feasible actions.
      std::mt19937_64 srng(o.seed * 3000017 + i);
      double best = -std::numeric_limits<double>::infinity();
      Eigen::VectorXd U;
      for (int t = 0; t < o.samples; ++t) {
        if (!SampleWithinLimits(lim, &srng, &U)) break;
        double reward = 0.0;
        if (c.chance) {
          bool any = false;
          for (double lv : cs.confidence_levels) {
            if (cs.Margin(U, lv, nullptr) >= 0.0) {
              reward = std::max(any ? reward : -1e300, cs.lambda * NormalQuantile(lv));
              any = true;
            }
          }
          if (!any) continue;
        }
        best = std::max(best, (net.Evaluate(U) - p.q_bar) + reward);
      }
      if (p.IsUsable() && p.objective >= best - 1e-6 * (1.0 + std::abs(best))) ++st.agree;
    }
    cases.push_back(Summarize(c.name, c.steps * c.controls,
                              std::to_string(c.hidden.size()) + "x" + std::to_string(c.hidden[0]),
                              st));
  }
  nlohmann::json out;
  out["cases"] = cases;
  return out;
}

}  // namespace safetune
