// Element-wise summary of equally shaped matrices (ensemble members, their linearizations).
#pragma once

#include <cassert>
#include <vector>

#include <Eigen/Core>

namespace safetune {

// *mean and *std_dev get the element-wise mean and sample standard deviation (K - 1
// denominator; 0 for a single item) of `items`. Precondition: `items` is not empty and every item
// has the shape of the first.
inline void MeanAndStd(const std::vector<Eigen::MatrixXd>& items, Eigen::MatrixXd* mean,
                       Eigen::MatrixXd* std_dev) {
  assert(!items.empty());
  *mean = Eigen::MatrixXd::Zero(items[0].rows(), items[0].cols());
  for (const Eigen::MatrixXd& m : items) *mean += m;
  *mean /= static_cast<double>(items.size());
  Eigen::MatrixXd var = Eigen::MatrixXd::Zero(items[0].rows(), items[0].cols());
  for (const Eigen::MatrixXd& m : items) var += (m - *mean).array().square().matrix();
  const double denominator = items.size() > 1 ? static_cast<double>(items.size() - 1) : 1.0;
  *std_dev = (var / denominator).array().sqrt().matrix();
}

}  // namespace safetune
