#include "server/http/worker_pool.h"

#include <atomic>
#include <future>
#include <stdexcept>
#include <thread>

#include <gtest/gtest.h>

#include "server/log.h"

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

// A task that throws (a bug) must neither terminate the process nor leak its slot.
TEST(WorkerPool, ATaskThatThrowsKeepsThePoolAndItsSlot) {
  SetQuietLogging(true);
  std::atomic<int> ran{0};
  {
    WorkerPool pool({.threads = 1, .queue_limit = 1});
    for (int i = 0; i < 20; ++i) {
      while (!pool.TrySubmit([&, i] {
        ++ran;
        if (i % 2 == 0) throw std::runtime_error("bug");
        throw 42;  // not even a std::exception
      })) {
        std::this_thread::yield();
      }
    }
    pool.Shutdown();
    EXPECT_EQ(pool.in_flight(), 0u);
  }
  EXPECT_EQ(ran, 20);
}

TEST(WorkerPool, OptionsValidate) {
  std::string why;
  EXPECT_FALSE((WorkerPool::Options{.threads = 0, .queue_limit = 4}).IsValid(&why));
  EXPECT_FALSE((WorkerPool::Options{.threads = 4, .queue_limit = 2}).IsValid(&why));
  EXPECT_TRUE((WorkerPool::Options{.threads = 2, .queue_limit = 8}).IsValid(&why));
}

}  // namespace
}  // namespace safetune::http
