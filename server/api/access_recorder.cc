#include "server/api/access_recorder.h"

#include <algorithm>

#include "server/log.h"

namespace safetune::api {

bool AccessRecorder::Options::IsValid(std::string* why) const {
  if (queue_limit < 1 || max_batch < 1) {
    *why = "access recorder queue_limit and max_batch must be >= 1";
    return false;
  }
  if (flush_interval.count() < 0 || enqueue_timeout.count() < 0 ||
      last_used_granularity.count() < 0) {
    *why = "access recorder intervals must be >= 0";
    return false;
  }
  return true;
}

AccessRecorder::AccessRecorder(store::Database& db, Options options) : db_(db), options_(options) {
  writer_ = std::thread([this] { Run(); });
}

AccessRecorder::~AccessRecorder() { Stop(); }

bool AccessRecorder::RecordAudit(store::AuditEntry entry, std::string at) {
  std::unique_lock<std::mutex> lock(mu_);
  if (stopping_) return false;
  if (queue_.size() >= options_.queue_limit) {
    const bool room = done_cv_.wait_for(lock, options_.enqueue_timeout, [&] {
      return stopping_ || queue_.size() < options_.queue_limit;
    });
    if (!room || stopping_) return false;
  }
  queue_.push_back({std::move(entry), std::string(), std::move(at)});
  ++queued_seq_;
  // The writer waits either for a first entry or, while gathering, for a full batch.
  if (queue_.size() == 1 || queue_.size() == BatchTrigger()) work_cv_.notify_one();
  return true;
}

void AccessRecorder::TouchToken(const std::string& token_id, const std::string& at,
                                std::chrono::steady_clock::time_point now) {
  std::lock_guard<std::mutex> lock(mu_);
  if (stopping_) return;
  if (now >= next_touch_sweep_) {
    // Forget tokens not seen for a whole granularity (their next use is recorded anyway).
    for (auto it = touched_.begin(); it != touched_.end();) {
      it = now - it->second >= options_.last_used_granularity ? touched_.erase(it) : std::next(it);
    }
    next_touch_sweep_ = now + options_.last_used_granularity;
  }
  if (auto it = touched_.find(token_id);
      it != touched_.end() && now - it->second < options_.last_used_granularity) {
    return;
  }
  if (queue_.size() >= options_.queue_limit) {
    ++stats_.dropped_touches;
    return;  // not marked: the token's next use tries again
  }
  touched_[token_id] = now;
  queue_.push_back({std::nullopt, token_id, at});
  ++queued_seq_;
  if (queue_.size() == 1 || queue_.size() == BatchTrigger()) work_cv_.notify_one();
}

bool AccessRecorder::Flush(std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mu_);
  const std::uint64_t target = queued_seq_;
  if (done_seq_ >= target) return true;
  flush_requested_ = true;
  work_cv_.notify_one();
  return done_cv_.wait_for(lock, timeout, [&] { return done_seq_ >= target; });
}

void AccessRecorder::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  work_cv_.notify_all();
  done_cv_.notify_all();
  if (writer_.joinable()) writer_.join();
}

AccessRecorder::Stats AccessRecorder::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
}

bool AccessRecorder::Write(const std::deque<Item>& batch) {
  const auto write_one = [](store::Connection& conn, store::AuditAppender& audit,
                            const Item& item) {
    if (item.audit) {
      audit.Append(*item.audit, item.at);
    } else {
      store::RecordTokenUse(conn, item.token_id, item.at);
    }
  };
  try {
    store::Database::Lease conn = db_.Acquire();
    store::WriteTransaction tx(conn);
    store::AuditAppender audit(*conn);
    for (const Item& item : batch) write_one(*conn, audit, item);
    tx.Commit();
    return true;
  } catch (const store::StoreError& e) {
    if (!e.IsConstraint()) {
      std::lock_guard<std::mutex> lock(mu_);
      if (!failing_) {
        LogError("cannot write read-audit rows; retrying (reads answer 503 when the queue is full)",
                 {{"error", e.what()}, {"queued", queue_.size()}});
      }
      failing_ = true;
      return false;
    }
  }
  // A constraint failure is about one row, not the database: write the rows one by one so a
  // single bad row cannot hold the queue up, and log the rows that cannot be stored.
  for (const Item& item : batch) {
    try {
      store::Database::Lease conn = db_.Acquire();
      store::WriteTransaction tx(conn);
      store::AuditAppender audit(*conn);
      write_one(*conn, audit, item);
      tx.Commit();
    } catch (const store::StoreError& e) {
      if (!e.IsConstraint()) return false;
      LogError("an access record was rejected by the database and is not stored",
               {{"error", e.what()},
                {"action", item.audit ? item.audit->action : std::string("token.used")},
                {"resource", item.audit ? item.audit->resource.value_or("") : item.token_id},
                {"request_id", item.audit ? item.audit->request_id.value_or("") : ""},
                {"at", item.at}});
    }
  }
  return true;
}

void AccessRecorder::Run() {
  std::unique_lock<std::mutex> lock(mu_);
  int failures = 0;
  while (true) {
    work_cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
    if (queue_.empty()) break;  // stopping, and everything is written
    if (!stopping_ && !flush_requested_ && queue_.size() < BatchTrigger()) {
      work_cv_.wait_for(lock, options_.flush_interval, [&] {
        return stopping_ || flush_requested_ || queue_.size() >= BatchTrigger();
      });
    }
    // The batch leaves the queue while it is written (so the queue holds at most queue_limit
    // more) and goes back to its front if the write fails.
    const std::size_t n = std::min(queue_.size(), options_.max_batch);
    const auto end = queue_.begin() + static_cast<std::ptrdiff_t>(n);
    std::deque<Item> batch(std::make_move_iterator(queue_.begin()), std::make_move_iterator(end));
    queue_.erase(queue_.begin(), end);
    lock.unlock();
    const bool ok = Write(batch);
    lock.lock();
    if (ok) {
      done_seq_ += n;
      stats_.committed += n;
      ++stats_.batches;
      if (queue_.empty()) flush_requested_ = false;
      if (failing_) LogInfo("read-audit rows are written again", {{"batch", n}});
      failing_ = false;
      failures = 0;
      done_cv_.notify_all();
      continue;
    }
    queue_.insert(queue_.begin(), std::make_move_iterator(batch.begin()),
                  std::make_move_iterator(batch.end()));
    ++failures;
    if (stopping_ && failures >= 3) {
      LogError("stopping with read-audit rows that could not be written; they are lost",
               {{"entries", queue_.size()}});
      done_seq_ += queue_.size();
      stats_.abandoned += queue_.size();
      queue_.clear();
      done_cv_.notify_all();
      break;
    }
    const auto backoff = std::chrono::milliseconds(std::min(2000, 50 << std::min(failures, 5)));
    work_cv_.wait_for(lock, backoff, [&] { return stopping_ && failures >= 3; });
  }
}

}  // namespace safetune::api
