#include "engine/milp/milp_model.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include <unistd.h>

#include <gtest/gtest.h>

#include "engine/milp/cbc_solver.h"
#include "engine/milp/milp_bench.h"
#include "engine/milp/relu_encoding.h"
#include "engine/milp/safe_action_milp.h"

namespace safetune {
namespace {

TEST(MilpModel, ValidatesNamesAndBounds) {
  MilpModel m;
  m.AddVariable(0, 1, true, "x");
  std::string why;
  EXPECT_TRUE(m.IsValid(&why)) << why;
  m.AddVariable(0, 1, false, "x");
  EXPECT_FALSE(m.IsValid(&why));
  EXPECT_NE(why.find("duplicate"), std::string::npos);
  MilpModel n;
  n.AddVariable(2, 1, false, "y");
  EXPECT_FALSE(n.IsValid(&why));
  MilpModel o;
  o.AddVariable(0, 1, false, "1bad");
  EXPECT_FALSE(o.IsValid(&why));
  MilpModel q;
  int a = q.AddVariable(0, 1, false, "a");
  q.AddRow({{a, 1.0}, {a, 2.0}}, 0.0, 1.0, "r");
  EXPECT_EQ(q.row(0).index.size(), 1u);  // merged
  EXPECT_DOUBLE_EQ(q.row(0).value[0], 3.0);
}

TEST(MilpModel, ViolationAndObjective) {
  MilpModel m;
  int x = m.AddVariable(0, 4, false, "x", -1.0);
  int y = m.AddVariable(0, 1, true, "y", 0.5);
  m.AddRow({{x, 1.0}, {y, -4.0}}, -kMilpInfinity, 0.0, "link");
  m.set_objective_offset(2.0);
  Eigen::VectorXd p(2);
  p << 3.0, 1.0;
  EXPECT_DOUBLE_EQ(m.Objective(p), 2.0 - 3.0 + 0.5);
  EXPECT_DOUBLE_EQ(m.MaxViolation(p, nullptr), 0.0);
  p << 3.0, 0.0;
  std::string where;
  EXPECT_DOUBLE_EQ(m.MaxViolation(p, &where), 3.0);
  EXPECT_EQ(where, "row link (upper)");
}

TEST(MilpModel, LpAndMpsTextHaveEverySection) {
  MilpModel m;
  int x = m.AddVariable(-1, 4, false, "x", -1.0);
  int y = m.AddVariable(0, 1, true, "y", 0.5);
  int z = m.AddVariable(-kMilpInfinity, kMilpInfinity, false, "z");
  m.AddRow({{x, 1.0}, {y, -4.0}}, -kMilpInfinity, 0.0, "link");
  m.AddRow({{x, 1.0}, {z, 1.0}}, -1.0, 3.0, "range");
  m.AddRow({{z, 1.0}}, 0.5, 0.5, "fix");
  const std::string lp = ToLpString(m);
  for (const char* s : {"Minimize", "Subject To", "range_lo:", "range_hi:", "fix:", "Bounds",
                        "z free", "Generals", "End"})
    EXPECT_NE(lp.find(s), std::string::npos) << s;
  const std::string mps = ToMpsString(m);
  for (const char* s :
       {"ROWS", "COLUMNS", "'INTORG'", "'INTEND'", "RHS", "RANGES", "BOUNDS", "FR BND z", "ENDATA"})
    EXPECT_NE(mps.find(s), std::string::npos) << s;
}

// ---- cross-check with a second solver (glpsol), tests only ----

bool HaveGlpsol() { return std::system("glpsol --version > /dev/null 2>&1") == 0; }

// Runs glpsol on `text` (format "--lp" or "--freemps") and returns the objective it reports.
bool GlpsolObjective(const std::string& text, const std::string& format, double* objective,
                     std::string* log) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path();
  static int counter = 0;
  const std::string stem = (dir / ("safetune_milp_xcheck_" + std::to_string(::getpid()) + "_" +
                                   std::to_string(counter++)))
                               .string();
  const std::string model_path = stem + (format == "--lp" ? ".lp" : ".mps");
  const std::string out_path = stem + ".out";
  std::ofstream(model_path) << text;
  const std::string cmd = "glpsol " + format + " " + model_path + " -o " + out_path +
                          " --tmlim 60 > " + stem + ".log 2>&1";
  const int rc = std::system(cmd.c_str());
  std::ifstream in(out_path);
  std::stringstream ss;
  ss << in.rdbuf();
  *log = ss.str();
  std::filesystem::remove(model_path);
  std::filesystem::remove(out_path);
  std::filesystem::remove(stem + ".log");
  if (rc != 0) return false;
  const std::size_t pos = log->find("Objective:");
  if (pos == std::string::npos || log->find("INTEGER OPTIMAL") == std::string::npos) return false;
  const std::size_t eq = log->find('=', pos);
  *objective = std::stod(log->substr(eq + 1));
  return true;
}

TEST(MilpCrossCheck, GlpsolAgreesOnExportedReluModels) {
  if (!HaveGlpsol()) GTEST_SKIP() << "glpsol (glpk-utils) not installed";
  CbcMilpSolver cbc;
  for (int seed = 0; seed < 4; ++seed) {
    const ReluNetwork net = RandomQNetwork(3, {12, 12}, 8, 900 + seed);
    MilpModel m;
    std::vector<int> u;
    for (int j = 0; j < 3; ++j) u.push_back(m.AddVariable(-1, 1, false, "u" + std::to_string(j)));
    m.AddRow({{u[0], 1.0}, {u[1], 1.0}, {u[2], 1.0}}, -0.5, 1.0, "sum_u");
    ReluEncoding enc;
    ASSERT_TRUE(EncodeReluNetwork(net, u, ReluEncodingOptions{}, &m, &enc).IsUsable());
    for (const auto& [j, c] : enc.output_terms) m.AddCost(j, -c);
    m.set_objective_offset(-enc.output_constant);
    const MilpResult r = cbc.Solve(m, MilpSolver::Options{});
    ASSERT_EQ(r.model_status, MilpModelStatus::kOptimal) << r.BriefReport();
    for (const char* format : {"--lp", "--freemps"}) {
      double glpk = 0.0;
      std::string log;
      const std::string text = std::string(format) == "--lp" ? ToLpString(m) : ToMpsString(m);
      ASSERT_TRUE(GlpsolObjective(text, format, &glpk, &log)) << format << "\n" << log;
      EXPECT_NEAR(glpk, r.objective, 1e-6 * (1 + std::abs(r.objective))) << format;
    }
  }
}

TEST(MilpCrossCheck, GlpsolAgreesOnThePolicyModelsLpText) {
  if (!HaveGlpsol()) GTEST_SKIP() << "glpsol (glpk-utils) not installed";
  CbcMilpSolver cbc;
  SafeMilpOptions opt;
  opt.want_lp_text = true;
  // The grid policy model.
  GridSafetySpec s;
  const int G = 21;
  s.grid = Eigen::VectorXd::LinSpaced(G, 0.0, 2.0);
  s.mu = 1.0 - 0.3 * s.grid.array();
  s.sigma = Eigen::VectorXd::Constant(G, 0.1);
  s.threshold = 0.3;
  s.last_safe = 0.5;
  s.max_step = 0.8;
  const ReluNetwork net1 = RandomQNetwork(1, {10, 10}, 4, 77);
  const GridProposal g = ProposeGridSetting(net1, s, 1.0, cbc, opt);
  ASSERT_EQ(g.status, ProposalStatus::kOptimal) << g.BriefReport();
  double glpk = 0.0;
  std::string log;
  ASSERT_TRUE(GlpsolObjective(g.lp_text, "--lp", &glpk, &log)) << log;
  EXPECT_NEAR(-glpk, g.objective, 1e-6 * (1 + std::abs(g.objective)));
  // A sequence model with chance constraints and confidence levels.
  ActionLimits lim;
  lim.steps = 2;
  lim.lower = -Eigen::VectorXd::Ones(2);
  lim.upper = Eigen::VectorXd::Ones(2);
  lim.max_rate = Eigen::VectorXd::Constant(2, 0.5);
  LinearizedChanceSpec c;
  c.A_bar = Eigen::MatrixXd::Identity(2, 2);
  c.sigma_A = Eigen::MatrixXd::Constant(2, 2, 0.01);
  c.B_bar = Eigen::MatrixXd::Constant(2, 4, 0.3);
  c.B_bar(1, 0) = -0.4;
  c.sigma_B = Eigen::MatrixXd::Constant(2, 4, 0.05);
  c.x_t = Eigen::Vector2d(0.1, -0.2);
  c.x_ref = Eigen::Vector2d::Zero();
  c.radius = Eigen::Vector2d(0.6, 0.6);
  c.epsilon = Eigen::Vector2d(0.1, 0.1);
  c.lambda = 0.3;
  const ReluNetwork net4 = RandomQNetwork(4, {10, 10}, 4, 78);
  const SequenceProposal q = ProposeActionSequence(net4, lim, &c, 1.0, cbc, opt);
  ASSERT_EQ(q.status, ProposalStatus::kOptimal) << q.BriefReport();
  ASSERT_TRUE(GlpsolObjective(q.lp_text, "--lp", &glpk, &log)) << log;
  EXPECT_NEAR(-glpk, q.objective, 1e-6 * (1 + std::abs(q.objective)));
}

}  // namespace
}  // namespace safetune
