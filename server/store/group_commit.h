// GroupCommitter: many writers' transactions committed as one, so one fsync acknowledges a batch.
//
// With WAL and synchronous=FULL every COMMIT waits for an fsync; writers serialized one commit
// each are bounded by the disk's fsync rate, and under 32 concurrent clients the queue in front
// of the write lock is the latency (issue 14: observation POST p99 45 ms). A committer thread
// takes every write job waiting, runs them in one BEGIN IMMEDIATE transaction, each inside its
// own SAVEPOINT (a job that throws is rolled back alone and gets its exception back), then
// COMMITs once. Run() returns only after the COMMIT that holds its job succeeded, so an answer
// still means "durable"; if the COMMIT fails, every job of the batch gets that StoreError.
//
// Jobs run in order on one connection and see the effects of the jobs before them in the batch
// (exactly as if each had committed alone, in that order). A job must not block on anything but
// the database, and must not call Run() itself.
//
//   store::GroupCommitter committer(db, {});
//   ObservationRow row = committer.Run<ObservationRow>([&](Connection& c) { ...; return row; });
#pragma once

#include <condition_variable>
#include <deque>
#include <exception>
#include <functional>
#include <future>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "server/store/database.h"

namespace safetune::store {

class GroupCommitter {
 public:
  struct Options {
    int max_batch = 64;  // jobs in one transaction, at most
    bool IsValid(std::string* why) const;
  };

  // Does not take ownership; `db` must outlive the committer.
  GroupCommitter(Database& db, Options options);
  GroupCommitter(const GroupCommitter&) = delete;
  GroupCommitter& operator=(const GroupCommitter&) = delete;
  // Finishes the jobs already submitted, then stops the thread.
  ~GroupCommitter();

  // Runs `work` in the next batch and returns its result once that batch has committed.
  // Rethrows what `work` threw (its savepoint rolled back), or the batch's StoreError.
  template <typename T>
  T Run(const std::function<T(Connection&)>& work) {
    std::optional<T> result;
    Submit([&](Connection& c) { result.emplace(work(c)); });
    return std::move(*result);
  }

  struct Stats {
    std::int64_t jobs = 0;
    std::int64_t batches = 0;
    int largest_batch = 0;
  };
  Stats stats() const;
  // Jobs submitted and not yet taken into a batch.
  std::size_t queued() const;

 private:
  struct Job {
    std::function<void(Connection&)> work;
    std::promise<void> done;
  };
  // Blocks until the job's batch has committed; rethrows the job's or the commit's exception.
  void Submit(std::function<void(Connection&)> work);
  void Loop();
  void RunBatch(std::deque<Job>& batch);

  Database& db_;
  const Options options_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Job> queue_;
  bool stopping_ = false;
  Stats stats_;
  std::thread thread_;
};

}  // namespace safetune::store
