#include "engine/common/json_double.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

namespace safetune {
namespace {

TEST(JsonDouble, VectorRoundTripsBitExactly) {
  Eigen::VectorXd v(5);
  v << 0.1, -1.0 / 3.0, 1e-300, std::numeric_limits<double>::max(), 123456789.123456789;
  const std::string text = VectorToJson(v).dump();
  std::string why;
  auto back = VectorFromJson(nlohmann::json::parse(text), &why);
  ASSERT_TRUE(back) << why;
  for (int i = 0; i < 5; ++i) EXPECT_EQ((*back)[i], v[i]);
}

TEST(JsonDouble, MatrixRoundTripsAndRejectsRaggedRows) {
  Eigen::MatrixXd m(2, 3);
  m << 1, 2, 3, 4.5, -6.25, 1e-17;
  std::string why;
  auto back = MatrixFromJson(nlohmann::json::parse(MatrixToJson(m).dump()), &why);
  ASSERT_TRUE(back) << why;
  EXPECT_EQ(*back, m);
  EXPECT_FALSE(MatrixFromJson(nlohmann::json::parse("[[1,2],[3]]"), &why));
  EXPECT_NE(why.find("row 1"), std::string::npos);
}

TEST(JsonDouble, RejectsNullAndStrings) {
  std::string why;
  EXPECT_FALSE(VectorFromJson(nlohmann::json::parse("[1, null]"), &why));
  EXPECT_FALSE(VectorFromJson(nlohmann::json::parse("[\"1\"]"), &why));
  EXPECT_FALSE(VectorFromJson(nlohmann::json::parse("{}"), &why));
}

}  // namespace
}  // namespace safetune
