// ReplayBuffer (engine/meta/replay_buffer.h): the ring's order and overwrite, Restore from a
// checkpoint, and the seeded, library-independent sampling.
#include "engine/meta/replay_buffer.h"

#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace safetune::meta {
namespace {

Transition WithReward(double r) {
  Transition t;
  t.reward = r;
  return t;
}

std::vector<double> Rewards(const std::vector<Transition>& ts) {
  std::vector<double> out;
  for (const Transition& t : ts) out.push_back(t.reward);
  return out;
}

TEST(ReplayBufferTest, RingOverwritesTheOldestAndKeepsInsertionOrder) {
  ReplayBuffer buffer(3);
  for (int k = 0; k < 5; ++k) {
    Transition t;
    t.reward = k;
    buffer.Add(t);
  }
  EXPECT_EQ(buffer.size(), 3);
  EXPECT_EQ(buffer.added(), 5);
  const std::vector<Transition> order = buffer.InInsertionOrder();
  ASSERT_EQ(order.size(), 3u);
  EXPECT_EQ(order[0].reward, 2);
  EXPECT_EQ(order[1].reward, 3);
  EXPECT_EQ(order[2].reward, 4);
  // Restore then Add overwrites the oldest again.
  ReplayBuffer copy(3);
  copy.Restore(order, buffer.added());
  Transition t;
  t.reward = 5;
  copy.Add(t);
  const std::vector<Transition> after = copy.InInsertionOrder();
  EXPECT_EQ(after[0].reward, 3);
  EXPECT_EQ(after[2].reward, 5);
}

TEST(ReplayBufferTest, SamplingIsSeededUniformAndInRange) {
  ReplayBuffer buffer(10);
  for (int k = 0; k < 10; ++k) buffer.Add(Transition{});
  std::mt19937_64 a(3), b(3);
  const std::vector<int> x = buffer.SampleIndices(2000, &a);
  EXPECT_EQ(x, buffer.SampleIndices(2000, &b));
  std::vector<int> counts(10, 0);
  for (int i : x) {
    ASSERT_GE(i, 0);
    ASSERT_LT(i, 10);
    ++counts[static_cast<std::size_t>(i)];
  }
  for (int c : counts) EXPECT_NEAR(c, 200, 60);  // ~4.5 sigma of a binomial(2000, 0.1)
}

TEST(ReplayBufferTest, BeforeTheRingWrapsTheStorageOrderIsTheInsertionOrder) {
  ReplayBuffer buffer(4);
  for (int k = 0; k < 3; ++k) buffer.Add(WithReward(k));
  EXPECT_EQ(buffer.capacity(), 4);
  EXPECT_EQ(buffer.size(), 3);
  EXPECT_EQ(buffer.added(), 3);
  EXPECT_EQ(Rewards(buffer.InInsertionOrder()), (std::vector<double>{0, 1, 2}));
  for (int i = 0; i < 3; ++i) EXPECT_EQ(buffer.at(i).reward, i);
  // The fourth fills it, the fifth overwrites slot 0 (the oldest).
  buffer.Add(WithReward(3));
  buffer.Add(WithReward(4));
  EXPECT_EQ(buffer.at(0).reward, 4);
  EXPECT_EQ(Rewards(buffer.InInsertionOrder()), (std::vector<double>{1, 2, 3, 4}));
}

TEST(ReplayBufferTest, RestoringAPartialBufferAppendsUntilFullThenOverwritesTheOldest) {
  ReplayBuffer buffer(3);
  buffer.Restore({WithReward(7), WithReward(8)}, /*added=*/10);
  EXPECT_EQ(buffer.size(), 2);
  EXPECT_EQ(buffer.added(), 10);
  buffer.Add(WithReward(9));
  EXPECT_EQ(Rewards(buffer.InInsertionOrder()), (std::vector<double>{7, 8, 9}));
  buffer.Add(WithReward(10));
  EXPECT_EQ(Rewards(buffer.InInsertionOrder()), (std::vector<double>{8, 9, 10}));
  EXPECT_EQ(buffer.added(), 12);
  // A round trip through InInsertionOrder / Restore keeps the order and what comes next.
  ReplayBuffer copy(3);
  copy.Restore(buffer.InInsertionOrder(), buffer.added());
  buffer.Add(WithReward(11));
  copy.Add(WithReward(11));
  EXPECT_EQ(Rewards(copy.InInsertionOrder()), Rewards(buffer.InInsertionOrder()));
}

TEST(ReplayBufferTest, SamplingUsesTheTop53BitsOfEachDraw) {
  // The documented draw: index = floor(u * size) with u = (x >> 11) * 2^-53 for each 64-bit x
  // of the generator, so a checkpoint resumed on another standard library draws the same batch
  // (std::uniform_int_distribution is implementation-defined).
  ReplayBuffer buffer(7);
  for (int k = 0; k < 7; ++k) buffer.Add(WithReward(k));
  std::mt19937_64 rng(11), reference(11);
  const std::vector<int> batch = buffer.SampleIndices(50, &rng);
  ASSERT_EQ(batch.size(), 50u);
  for (int i : batch) {
    const double u = static_cast<double>(reference() >> 11) * 0x1.0p-53;
    EXPECT_EQ(i, static_cast<int>(u * 7.0));
  }
  EXPECT_EQ(rng(), reference());  // one generator step per index, no more
  ReplayBuffer one(5);
  one.Add(WithReward(1));
  for (int i : one.SampleIndices(20, &rng)) EXPECT_EQ(i, 0);
  EXPECT_TRUE(buffer.SampleIndices(0, &rng).empty());
}

}  // namespace
}  // namespace safetune::meta
