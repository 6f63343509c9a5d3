// WorkerPool: a fixed set of threads with a bounded queue, for everything that must not run on
// the I/O threads (database transactions, model fits, MILP solves). TrySubmit() refuses work
// when `queue_limit` tasks are already waiting or running, so the server answers 503 instead of
// stalling every connection (beast#1077, #2362).
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "server/log.h"

namespace safetune::http {

class WorkerPool {
 public:
  struct Options {
    int threads = 2;
    int queue_limit = 64;  // tasks waiting or running
    bool IsValid(std::string* why) const {
      if (threads < 1 || threads > 256) {
        *why = "workers must be in [1, 256]";
        return false;
      }
      if (queue_limit < threads) {
        *why = "queue_limit must be >= workers";
        return false;
      }
      return true;
    }
  };

  explicit WorkerPool(const Options& options)
      : limit_(static_cast<std::size_t>(options.queue_limit)) {
    for (int i = 0; i < options.threads; ++i) threads_.emplace_back([this] { Run(); });
  }
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  ~WorkerPool() { Shutdown(); }

  // False (and the task is dropped) when the pool is saturated or shut down.
  bool TrySubmit(std::function<void()> task) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stopping_ || queue_.size() + running_ >= limit_) return false;
      queue_.push_back(std::move(task));
    }
    cv_.notify_one();
    return true;
  }

  // Runs every queued task, then joins the threads. Idempotent.
  void Shutdown() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stopping_ = true;
    }
    cv_.notify_all();
    for (std::thread& t : threads_) {
      if (t.joinable()) t.join();
    }
  }

  std::size_t in_flight() const {
    std::lock_guard<std::mutex> lock(mu_);
    return queue_.size() + running_;
  }

 private:
  void Run() {
    for (;;) {
      std::function<void()> task;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
        if (queue_.empty()) return;  // stopping and drained
        task = std::move(queue_.front());
        queue_.pop_front();
        ++running_;
      }
      // Last resort: a task that throws is a bug, but it must not take the process down with it
      // (std::terminate) nor leave running_ counted forever.
      try {
        task();
      } catch (const std::exception& e) {
        LogError("worker task threw", {{"error", e.what()}});
      } catch (...) {
        LogError("worker task threw a non-standard exception");
      }
      std::lock_guard<std::mutex> lock(mu_);
      --running_;
    }
  }

  const std::size_t limit_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  std::size_t running_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace safetune::http
