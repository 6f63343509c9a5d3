// Abuse limits of the API, both thread-safe, bounded in memory and driven by a caller-supplied
// clock (tests step a fake clock instead of sleeping).
//
// RateLimiter: a token bucket per key (the principal): `burst` requests at once, refilled at
// `requests_per_second`. A bucket idle long enough to be full again is indistinguishable from a
// new one, so idle buckets are dropped.
//
//   RateLimiter limiter({.requests_per_second = 200, .burst = 400});
//   int retry_after = 0;
//   if (!limiter.Admit(principal.id, now, &retry_after)) { /* 429, Retry-After: retry_after */ }
//
// AuthFailureLimiter: failed authentications per client address over a sliding window. An
// address with `max_failures` failures within `window` is refused (429) before any token is
// looked at, until its oldest failure leaves the window. Its log output is bounded whatever the
// flood: see RecordFailure.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <list>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include <nlohmann/json.hpp>

namespace safetune::api {

using SteadyTime = std::chrono::steady_clock::time_point;
// The clock the limits read; a null Clock means std::chrono::steady_clock::now.
using Clock = std::function<SteadyTime()>;

class RateLimiter {
 public:
  struct Options {
    // Sustained requests per second per key; 0 turns the limit off.
    double requests_per_second = 200.0;
    // Requests a key may send at once after being idle (the bucket's size).
    int burst = 400;
    // At most this many keys are tracked; beyond it the least recently refilled is dropped.
    std::size_t max_keys = 100000;
    bool IsValid(std::string* why) const;
    bool enabled() const { return requests_per_second > 0.0; }
  };

  explicit RateLimiter(Options options) : options_(options) {}

  // True (and one request taken from the key's bucket) when the request may proceed; false
  // with *retry_after_seconds (>= 1) when the bucket is empty. Always true when disabled.
  bool Admit(std::int64_t key, SteadyTime now, int* retry_after_seconds);
  std::size_t tracked_keys() const;
  const Options& options() const { return options_; }

 private:
  struct Bucket {
    double tokens = 0.0;
    SteadyTime updated;
  };
  void DropIdle(SteadyTime now);  // with mu_ held

  const Options options_;
  mutable std::mutex mu_;
  std::unordered_map<std::int64_t, Bucket> buckets_;
  SteadyTime next_sweep_{};
};

class AuthFailureLimiter {
 public:
  struct Options {
    // Per address within `window`; more are refused. 0 turns the limit and its logging off
    // (fuzzing harnesses; never a server).
    int max_failures = 20;
    std::chrono::seconds window{60};    // the sliding window, also the log window
    std::size_t max_addresses = 10000;  // tracked at once; the least recently failing is dropped
    int max_log_lines = 20;             // detail lines per window over all addresses
    bool IsValid(std::string* why) const;
  };
  // Writes one log line (LogWarn in the server). Fields never carry a token's secret.
  using LogSink = std::function<void(const std::string& message, const nlohmann::json& fields)>;

  AuthFailureLimiter(Options options, LogSink sink);

  // 0 when `address` may try to authenticate now; otherwise the seconds (>= 1) until it may.
  int RetryAfterSeconds(const std::string& address, SteadyTime now);

  // Counts a failed authentication from `address`. Logging, per window of `window` seconds:
  //   - the first failure of each address is logged with its reason and `context`, and so is
  //     the failure that makes an address refused, at most `max_log_lines` lines in all;
  //   - every other failure is only counted, and the first call after the window ends writes
  //     one summary line with the count of failures and addresses not logged.
  // So a flood from any number of addresses writes at most max_log_lines + 1 lines a window.
  void RecordFailure(const std::string& address, const std::string& reason,
                     const nlohmann::json& context, SteadyTime now);

  std::size_t tracked_addresses() const;
  const Options& options() const { return options_; }

 private:
  struct Entry {
    std::vector<SteadyTime> failures;  // a ring of the last max_failures failure times
    std::size_t next = 0;              // the slot the next failure overwrites (the oldest)
    std::uint64_t logged_window = 0;   // 1 + the log window in which a line named it
    std::uint64_t refusal_window = 0;  // 1 + the log window in which its refusal was logged
    std::uint64_t counted_window = 0;  // 1 + the log window in which it was counted unlogged
    std::list<std::string>::iterator lru;
  };
  struct Line {
    std::string message;
    nlohmann::json fields;
  };
  bool IsRefused(const Entry& e, SteadyTime now, SteadyTime* oldest) const;
  void RollWindow(SteadyTime now, std::vector<Line>* out);  // with mu_ held
  void Emit(std::vector<Line> lines) const;                 // without mu_

  const Options options_;
  const LogSink sink_;
  mutable std::mutex mu_;
  std::unordered_map<std::string, Entry> entries_;
  std::list<std::string> lru_;  // most recently failing first
  // The log window: its number, start, lines written and failures / addresses not logged.
  std::uint64_t window_id_ = 0;
  SteadyTime window_start_{};
  bool window_started_ = false;
  int lines_in_window_ = 0;
  std::uint64_t unlogged_failures_ = 0;
  std::uint64_t unlogged_addresses_ = 0;
};

}  // namespace safetune::api
