// The SAFE-OPT GP on the six-rat dataset reproduces the thresholds and safe optima quoted in
// algorithm.md §5 (ARN082: threshold ≈ 1.45 V, optimum ≈ 0.8 V; ARN083: threshold above 5 V,
// optimum ≈ 3.7 V). Reads ../shared/data/rats (test-only I/O); skips when it is absent.
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "engine/gp/gaussian_process.h"
#include "tests/shared_data.h"

namespace safetune::gp {
namespace {

struct RatData {
  std::vector<double> amplitude, ds;
};

std::map<std::string, RatData> ParseRats(const std::string& csv) {
  std::map<std::string, RatData> rats;
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);  // header rat_id,amplitude_v,ds
  while (std::getline(in, line)) {
    std::stringstream row(line);
    std::string id, a, d;
    if (!std::getline(row, id, ',') || !std::getline(row, a, ',') || !std::getline(row, d, ',')) {
      continue;
    }
    rats[id].amplitude.push_back(std::stod(a));
    rats[id].ds.push_back(std::stod(d));
  }
  return rats;
}

struct Landmarks {
  double threshold = -1.0;  // first grid amplitude with posterior mean DS < 0; −1 if none ≤ 7 V
  double optimum = 0.0;     // argmax a·mean(a) below the threshold
};

Landmarks FitRat(const RatData& rat, FitSummary* fit) {
  const Eigen::Index n = static_cast<Eigen::Index>(rat.ds.size());
  const Eigen::MatrixXd x = Eigen::Map<const Eigen::VectorXd>(rat.amplitude.data(), n);
  const Eigen::VectorXd y = Eigen::Map<const Eigen::VectorXd>(rat.ds.data(), n);
  GaussianProcess gp(AdmetsGpOptions());
  EXPECT_TRUE(gp.SetData(x, y).IsUsable());
  FitOptions options;
  options.num_starts = 3;
  *fit = gp.Fit(options);
  const Eigen::MatrixXd grid = Eigen::VectorXd::LinSpaced(701, 0.0, 7.0);
  const Posterior p = gp.Predict(grid);
  Landmarks out;
  double best = -1e300;
  for (Eigen::Index g = 0; g < grid.rows(); ++g) {
    if (p.mean[g] < 0.0) {
      out.threshold = grid(g, 0);
      break;
    }
    if (grid(g, 0) * p.mean[g] > best) {
      best = grid(g, 0) * p.mean[g];
      out.optimum = grid(g, 0);
    }
  }
  return out;
}

TEST(GpRats, SafeOptGpReproducesPublishedLandmarks) {
  const std::optional<std::string> csv = shared_data::SixRatsCsv();
  if (!csv) GTEST_SKIP() << shared_data::Absent(shared_data::SixRatsCsvPath());
  const std::map<std::string, RatData> rats = ParseRats(*csv);
  ASSERT_EQ(rats.size(), 6u) << "expected six rats in " << shared_data::SixRatsCsvPath();
  for (const auto& [id, rat] : rats) {
    FitSummary fit;
    const Landmarks l = FitRat(rat, &fit);
    EXPECT_EQ(fit.status, FitStatus::kConverged) << id << ": " << fit.BriefReport();
    if (id == "ARN082") {
      EXPECT_NEAR(l.threshold, 1.45, 0.15);
      EXPECT_NEAR(l.optimum, 0.8, 0.2);
    }
    if (id == "ARN083") {
      EXPECT_TRUE(l.threshold < 0.0 || l.threshold > 5.0) << l.threshold;
      EXPECT_NEAR(l.optimum, 3.7, 0.2);
    }
  }
}

}  // namespace
}  // namespace safetune::gp
