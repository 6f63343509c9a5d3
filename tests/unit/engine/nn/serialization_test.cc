#include "engine/nn/serialization.h"

#include <cstring>
#include <random>

#include <gtest/gtest.h>

#include "engine/common/json_double.h"
#include "engine/nn/random.h"

namespace safetune::nn {
namespace {

bool BitEqual(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}

Mlp RandomMlp(std::uint64_t seed) {
  Mlp net({.input_size = 3, .hidden_sizes = {7, 5}, .output_size = 2});
  std::mt19937_64 rng(seed);
  net.Initialize(InitScheme::kHe, &rng);
  // Awkward doubles: subnormal, huge, negative zero, values needing all 17 digits.
  Eigen::VectorXd p = net.GetParameters();
  p(0) = 4.9406564584124654e-324;
  p(1) = -1.7976931348623157e308;
  p(2) = -0.0;
  p(3) = 0.1 + 0.2;
  for (Eigen::Index i = 4; i < p.size(); ++i) p(i) = std::ldexp(StandardNormal(&rng), -20);
  net.SetParameters(p);
  return net;
}

TEST(Serialization, MlpRoundTripIsBitExactThroughText) {
  const Mlp net = RandomMlp(1);
  const std::string text = MlpToJson(net).dump();
  std::string why;
  const Mlp::Architecture expected = net.architecture();
  std::optional<Mlp> back = MlpFromJson(nlohmann::json::parse(text), &expected, &why);
  ASSERT_TRUE(back) << why;
  EXPECT_TRUE(BitEqual(back->GetParameters(), net.GetParameters()));
  EXPECT_TRUE(std::signbit(back->GetParameters()(2)));
  EXPECT_EQ(back->architecture(), net.architecture());
  // Writing again gives the identical text.
  EXPECT_EQ(MlpToJson(*back).dump(), text);
}

TEST(Serialization, LstmRoundTripIsBitExactThroughText) {
  Lstm lstm({.input_size = 4, .hidden_size = 6});
  std::mt19937_64 rng(2);
  lstm.Initialize(&rng);
  lstm.bias(0) = 1.0 / 3.0;
  const std::string text = LstmToJson(lstm).dump();
  std::string why;
  std::optional<Lstm> back = LstmFromJson(nlohmann::json::parse(text), nullptr, &why);
  ASSERT_TRUE(back) << why;
  EXPECT_TRUE(BitEqual(back->GetParameters(), lstm.GetParameters()));
  EXPECT_EQ(back->architecture(), lstm.architecture());
}

TEST(Serialization, RejectsAnotherFormatVersion) {
  nlohmann::json j = MlpToJson(RandomMlp(3));
  j["format_version"] = 2;
  std::string why;
  EXPECT_FALSE(MlpFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("format_version 2 is not supported"), std::string::npos) << why;
  j.erase("format_version");
  EXPECT_FALSE(MlpFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("format_version: missing"), std::string::npos) << why;
  j["format_version"] = "1";
  EXPECT_FALSE(MlpFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("integer"), std::string::npos) << why;
}

TEST(Serialization, RejectsAnotherKind) {
  Lstm lstm({.input_size = 2, .hidden_size = 3});
  std::string why;
  EXPECT_FALSE(MlpFromJson(LstmToJson(lstm), nullptr, &why));
  EXPECT_NE(why.find("expected kind \"mlp\", got \"lstm\""), std::string::npos) << why;
}

TEST(Serialization, RejectsArchitectureMismatch) {
  const nlohmann::json j = MlpToJson(RandomMlp(4));
  const Mlp::Architecture other{.input_size = 3, .hidden_sizes = {7, 6}, .output_size = 2};
  std::string why;
  EXPECT_FALSE(MlpFromJson(j, &other, &why));
  EXPECT_NE(why.find("architecture mismatch: stored 3-[7,5]-2, expected 3-[7,6]-2"),
            std::string::npos)
      << why;
  Lstm lstm({.input_size = 2, .hidden_size = 3});
  const Lstm::Architecture wider{.input_size = 2, .hidden_size = 4};
  EXPECT_FALSE(LstmFromJson(LstmToJson(lstm), &wider, &why));
  EXPECT_NE(why.find("lstm: architecture mismatch"), std::string::npos) << why;
}

TEST(Serialization, RejectsWeightsThatDisagreeWithTheArchitecture) {
  nlohmann::json j = MlpToJson(RandomMlp(5));
  j["layers"][1]["bias"].push_back(0.5);
  std::string why;
  EXPECT_FALSE(MlpFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("layers[1].bias: size 6, architecture says 5"), std::string::npos) << why;

  j = MlpToJson(RandomMlp(5));
  j["layers"][0]["weight"][2][1] = nullptr;  // how nlohmann writes a NaN
  EXPECT_FALSE(MlpFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("layers[0].weight: row 2: entry 1 is not a number"), std::string::npos) << why;

  j = MlpToJson(RandomMlp(5));
  j["layers"].erase(2);
  EXPECT_FALSE(MlpFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("expected an array of 3 layers"), std::string::npos) << why;

  j = MlpToJson(RandomMlp(5));
  j["architecture"]["hidden_sizes"] = {7, 0};
  EXPECT_FALSE(MlpFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("hidden_sizes"), std::string::npos) << why;

  nlohmann::json l = LstmToJson(Lstm({.input_size = 2, .hidden_size = 3}));
  l["recurrent_weight"] = MatrixToJson(Eigen::MatrixXd::Ones(12, 2));
  EXPECT_FALSE(LstmFromJson(l, nullptr, &why));
  EXPECT_NE(why.find("recurrent_weight: shape 12x2, architecture says 12x3"), std::string::npos)
      << why;
  l = LstmToJson(Lstm({.input_size = 2, .hidden_size = 3}));
  l["gate_order"] = "iofg";
  EXPECT_FALSE(LstmFromJson(l, nullptr, &why));
  EXPECT_NE(why.find("gate_order"), std::string::npos) << why;
}

TEST(Serialization, RejectsNonObjects) {
  std::string why;
  EXPECT_FALSE(MlpFromJson(nlohmann::json::array(), nullptr, &why));
  EXPECT_NE(why.find("expected a JSON object"), std::string::npos) << why;
  EXPECT_FALSE(LstmFromJson(nlohmann::json(3), nullptr, &why));
}

}  // namespace
}  // namespace safetune::nn
