#include "server/http/worker_pool.h"

#include <atomic>
#include <future>

#include <gtest/gtest.h>

namespace safetune::http {
namespace {

TEST(WorkerPool, RefusesWorkBeyondItsQueueLimit) {
  WorkerPool pool({.threads = 1, .queue_limit = 2});
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  std::atomic<int> ran{0};
  auto blocked = [&] {
    gate.wait();
    ++ran;
  };
  EXPECT_TRUE(pool.TrySubmit(blocked));
  EXPECT_TRUE(pool.TrySubmit(blocked));
  EXPECT_FALSE(pool.TrySubmit(blocked)) << "third task exceeds queue_limit = 2";
  release.set_value();
  pool.Shutdown();
  EXPECT_EQ(ran, 2);
  EXPECT_FALSE(pool.TrySubmit([] {})) << "a shut-down pool accepts nothing";
}

TEST(WorkerPool, ShutdownRunsEveryAcceptedTask) {
  std::atomic<int> ran{0};
  {
    WorkerPool pool({.threads = 2, .queue_limit = 100});
    for (int i = 0; i < 50; ++i) ASSERT_TRUE(pool.TrySubmit([&] { ++ran; }));
  }
  EXPECT_EQ(ran, 50);
}

TEST(WorkerPool, OptionsValidate) {
  std::string why;
  EXPECT_FALSE((WorkerPool::Options{.threads = 0, .queue_limit = 4}).IsValid(&why));
  EXPECT_FALSE((WorkerPool::Options{.threads = 4, .queue_limit = 2}).IsValid(&why));
  EXPECT_TRUE((WorkerPool::Options{.threads = 2, .queue_limit = 8}).IsValid(&why));
}

}  // namespace
}  // namespace safetune::http
