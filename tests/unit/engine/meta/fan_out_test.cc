// engine/meta/fan_out.h: MapIndexed gives every part all results in index order while each part
// runs only its own tasks; the episode wire form (meta_trainer.h) round-trips exactly.
#include "engine/meta/fan_out.h"

#include <atomic>
#include <cmath>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "engine/meta/meta_trainer.h"
#include "tests/testing/simulated_fan_out.h"

namespace safetune::meta {
namespace {

std::string Encode(const double& x) { return std::string(reinterpret_cast<const char*>(&x), 8); }
double Decode(const std::string& s) {
  double x = 0.0;
  s.copy(reinterpret_cast<char*>(&x), 8);
  return x;
}

TEST(FanOutTest, WithoutPartsEveryTaskRunsHereInIndexOrder) {
  const std::vector<double> r = MapIndexed<double>(
      nullptr, ThreadedFor(3), 7, [](int i) { return std::sqrt(i + 0.5); }, Encode, Decode);
  ASSERT_EQ(r.size(), 7u);
  for (int i = 0; i < 7; ++i) EXPECT_EQ(r[static_cast<std::size_t>(i)], std::sqrt(i + 0.5));
}

TEST(FanOutTest, ThreePartsEachRunTheirOwnTasksAndAllGetEveryResult) {
  constexpr int kParts = 3, kTasks = 10;
  SimulatedFanOut fan(kParts);
  std::vector<std::vector<double>> got(kParts);
  std::vector<std::vector<int>> ran(kParts);
  auto run = [&](int p) {
    got[static_cast<std::size_t>(p)] = MapIndexed<double>(
        fan.part(p), SequentialFor, kTasks,
        [&](int i) {
          ran[static_cast<std::size_t>(p)].push_back(i);
          return std::sqrt(i + 0.25);
        },
        Encode, Decode);
  };
  std::vector<std::thread> others;
  for (int p = 1; p < kParts; ++p) others.emplace_back(run, p);
  run(0);
  for (std::thread& t : others) t.join();
  for (int p = 0; p < kParts; ++p) {
    for (int i : ran[static_cast<std::size_t>(p)]) EXPECT_EQ(OwnerOf(i, kParts), p);
    ASSERT_EQ(got[static_cast<std::size_t>(p)].size(), static_cast<std::size_t>(kTasks));
    for (int i = 0; i < kTasks; ++i)
      EXPECT_EQ(got[static_cast<std::size_t>(p)][static_cast<std::size_t>(i)], std::sqrt(i + 0.25));
  }
  EXPECT_EQ(ran[0].size() + ran[1].size() + ran[2].size(), static_cast<std::size_t>(kTasks));
}

TEST(FanOutTest, EpisodeWireFormRoundTripsExactlyAndRefusesATruncatedOne) {
  Episode e;
  e.info_gain = 1.0 / 3.0;
  e.message = "fine";
  Transition t;
  t.state = Eigen::MatrixXd::Random(4, 3);
  t.action = Eigen::VectorXd::Random(5);
  t.reward = -0.1;
  t.terminal = true;
  t.next_state = Eigen::MatrixXd::Random(4, 4);
  t.next_candidates = Eigen::MatrixXd::Random(5, 7);
  t.next_bonus = Eigen::VectorXd::Random(7);
  e.transitions = {t, t};
  const std::string bytes = EncodeEpisode(e);
  const Episode d = DecodeEpisode(bytes);
  EXPECT_TRUE(d.ok);
  EXPECT_EQ(d.info_gain, e.info_gain);
  EXPECT_EQ(d.message, e.message);
  ASSERT_EQ(d.transitions.size(), 2u);
  EXPECT_EQ(d.transitions[1].state, t.state);
  EXPECT_EQ(d.transitions[1].action, t.action);
  EXPECT_EQ(d.transitions[1].reward, t.reward);
  EXPECT_TRUE(d.transitions[1].terminal);
  EXPECT_EQ(d.transitions[1].next_state, t.next_state);
  EXPECT_EQ(d.transitions[1].next_candidates, t.next_candidates);
  EXPECT_EQ(d.transitions[1].next_bonus, t.next_bonus);
  const Episode cut = DecodeEpisode(bytes.substr(0, bytes.size() - 3));
  EXPECT_FALSE(cut.ok);
}

}  // namespace
}  // namespace safetune::meta
