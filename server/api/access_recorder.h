// AccessRecorder: the writes that reads cause, kept off the reads' path.
//
// Every read of a session's data leaves an audit_log row, and a token's last use is recorded.
// Written inside the request, either would turn each GET into a durable write transaction
// behind the process write mutex: GET /v1/sessions/{id} fell from ~7000/s to ~700/s on the
// project's 2 vCPUs (docs/decisions/server.md). Instead a request queues them and one writer
// thread commits what has gathered as one batch: one BEGIN IMMEDIATE ... COMMIT (one fsync)
// per batch instead of one per read.
//
// - Order: entries are committed in the order they were queued.
// - Bounded: at most `queue_limit` entries wait (plus the batch being written). RecordAudit()
//   waits up to `enqueue_timeout` for room and then returns false, so the caller can refuse to
//   hand out data it cannot audit (the database is not writable, or the writer cannot keep up).
//   TouchToken() never waits: a last-used time is dropped when the queue is full (and retried on
//   the token's next use).
// - Durability: what is queued but not yet committed when the process is killed (at most about
//   `flush_interval` worth, plus one batch being written) is lost. Flush() and Stop() (and the
//   destructor) write everything queued before they return.
// - last_used_at has a granularity: a token is recorded at most once per
//   `last_used_granularity` per process, so a busy token costs one UPDATE a minute, not one a
//   request, and last_used_at may be up to that much older than the true last use.
//
//   AccessRecorder recorder(db, {});
//   recorder.RecordAudit({principal, "session.read", id, request_id, std::nullopt}, NowUtc());
//   recorder.TouchToken(token_id, NowUtc(), steady_now);
#pragma once

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>

#include "server/store/database.h"
#include "server/store/repository.h"

namespace safetune::api {

class AccessRecorder {
 public:
  struct Options {
    std::size_t queue_limit = 8192;
    std::size_t max_batch = 1024;
    // How long the writer gathers entries after the first one before it commits them.
    std::chrono::milliseconds flush_interval{20};
    // How long RecordAudit waits for room in a full queue before it gives up.
    std::chrono::milliseconds enqueue_timeout{2000};
    std::chrono::seconds last_used_granularity{60};
    bool IsValid(std::string* why) const;
  };

  // Does NOT take ownership of `db`, which must outlive the recorder (or its Stop()).
  AccessRecorder(store::Database& db, Options options);
  ~AccessRecorder();
  AccessRecorder(const AccessRecorder&) = delete;
  AccessRecorder& operator=(const AccessRecorder&) = delete;

  // Queues one audit row stamped `at`; false when there was no room within enqueue_timeout or
  // the recorder is stopped.
  bool RecordAudit(store::AuditEntry entry, std::string at);
  // Queues "token `token_id` was used at `at`" unless this token was recorded less than
  // last_used_granularity before `now`. Never blocks.
  void TouchToken(const std::string& token_id, const std::string& at,
                  std::chrono::steady_clock::time_point now);
  // Blocks until everything queued before the call is committed (or abandoned and logged after
  // the writer gave up on it); false after `timeout`.
  bool Flush(std::chrono::milliseconds timeout = std::chrono::milliseconds(10000));
  // Writes what is queued and stops the writer. Idempotent; RecordAudit fails afterwards.
  void Stop();

  struct Stats {
    std::uint64_t committed = 0;  // entries written
    std::uint64_t batches = 0;    // transactions committed
    std::uint64_t abandoned = 0;  // entries given up on at Stop() after write failures
    std::uint64_t dropped_touches = 0;
  };
  Stats stats() const;

 private:
  struct Item {
    std::optional<store::AuditEntry> audit;  // an audit row, or else a token's last use
    std::string token_id;
    std::string at;
  };
  void Run();
  bool Write(const std::deque<Item>& batch);
  // The writer stops gathering at a full batch, or a full queue (producers are waiting).
  std::size_t BatchTrigger() const { return std::min(options_.max_batch, options_.queue_limit); }

  store::Database& db_;
  const Options options_;
  mutable std::mutex mu_;
  std::condition_variable work_cv_;  // the writer waits for entries
  std::condition_variable done_cv_;  // producers wait for room, Flush for progress
  std::deque<Item> queue_;
  std::uint64_t queued_seq_ = 0;  // entries ever queued
  std::uint64_t done_seq_ = 0;    // entries committed or abandoned (a prefix, in order)
  bool flush_requested_ = false;
  bool stopping_ = false;
  bool failing_ = false;  // the last write failed (logged once per streak)
  Stats stats_;
  std::unordered_map<std::string, std::chrono::steady_clock::time_point> touched_;
  std::chrono::steady_clock::time_point next_touch_sweep_{};
  std::thread writer_;
};

}  // namespace safetune::api
