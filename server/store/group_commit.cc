#include "server/store/group_commit.h"

#include <algorithm>
#include <vector>

namespace safetune::store {

bool GroupCommitter::Options::IsValid(std::string* why) const {
  if (max_batch < 1 || max_batch > 10000) {
    *why = "max_batch must be in [1, 10000]";
    return false;
  }
  return true;
}

GroupCommitter::GroupCommitter(Database& db, Options options)
    : db_(db), options_(options), thread_([this] { Loop(); }) {}

GroupCommitter::~GroupCommitter() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

GroupCommitter::Stats GroupCommitter::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
}

std::size_t GroupCommitter::queued() const {
  std::lock_guard<std::mutex> lock(mu_);
  return queue_.size();
}

void GroupCommitter::Submit(std::function<void(Connection&)> work) {
  std::future<void> done;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) throw StoreError(21 /* SQLITE_MISUSE */, "the database is shutting down");
    queue_.push_back(Job{std::move(work), {}});
    done = queue_.back().done.get_future();
  }
  cv_.notify_one();
  done.get();  // rethrows
}

void GroupCommitter::Loop() {
  for (;;) {
    std::deque<Job> batch;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping and drained
      const std::size_t n =
          std::min<std::size_t>(queue_.size(), static_cast<std::size_t>(options_.max_batch));
      for (std::size_t i = 0; i < n; ++i) {
        batch.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      ++stats_.batches;
      stats_.jobs += static_cast<std::int64_t>(n);
      stats_.largest_batch = std::max(stats_.largest_batch, static_cast<int>(n));
    }
    RunBatch(batch);
  }
}

void GroupCommitter::RunBatch(std::deque<Job>& batch) {
  // Each job's own outcome: null (it succeeded; it waits for the commit) or what it threw.
  std::vector<std::exception_ptr> failed(batch.size());
  try {
    Database::Lease conn = db_.Acquire();
    WriteTransaction tx(conn);
    for (std::size_t i = 0; i < batch.size(); ++i) {
      conn->Exec("SAVEPOINT job");
      try {
        batch[i].work(*conn);
        conn->Exec("RELEASE job");
      } catch (...) {
        failed[i] = std::current_exception();
        // SQLite rolls the whole transaction back by itself on some errors (SQLITE_FULL,
        // SQLITE_IOERR, SQLITE_NOMEM, SQLITE_BUSY), and a lost PostgreSQL connection takes it
        // with it: then the jobs before this one are undone too, and all of them get this job's
        // error. (A PostgreSQL error inside the savepoint leaves the transaction aborted but
        // open; ROLLBACK TO below recovers it.)
        if (!conn->InTransaction()) std::rethrow_exception(failed[i]);
        // Otherwise undo this job alone; the transaction and the jobs before it stay.
        conn->Exec("ROLLBACK TO job");
        conn->Exec("RELEASE job");
      }
    }
    tx.Commit();
  } catch (...) {
    // BEGIN, a savepoint or COMMIT failed (disk full, I/O error, busy): nothing of this batch is
    // durable, so no job may answer success.
    const std::exception_ptr batch_error = std::current_exception();
    for (std::size_t i = 0; i < batch.size(); ++i) batch[i].done.set_exception(batch_error);
    return;
  }
  for (std::size_t i = 0; i < batch.size(); ++i) {
    if (failed[i]) {
      batch[i].done.set_exception(failed[i]);
    } else {
      batch[i].done.set_value();
    }
  }
}

}  // namespace safetune::store
