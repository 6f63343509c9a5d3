#include "server/api/rate_limits.h"

#include <algorithm>
#include <cmath>

namespace safetune::api {

namespace {

double Seconds(SteadyTime::duration d) { return std::chrono::duration<double>(d).count(); }

// Whole seconds to wait, at least 1 (Retry-After is an integer).
int CeilSeconds(double seconds) {
  if (!(seconds > 1.0)) return 1;
  return static_cast<int>(std::min(std::ceil(seconds), 86400.0));
}

}  // namespace

// ---- RateLimiter ------------------------------------------------------------------------------

bool RateLimiter::Options::IsValid(std::string* why) const {
  if (!std::isfinite(requests_per_second) || requests_per_second < 0.0 ||
      requests_per_second > 1e6) {
    *why = "rate limit must be in [0, 1e6] requests per second (0: no limit)";
    return false;
  }
  if (burst < 1 || burst > 1000000) {
    *why = "rate burst must be in [1, 1000000] requests";
    return false;
  }
  if (max_keys < 1) {
    *why = "rate limiter max_keys must be >= 1";
    return false;
  }
  return true;
}

bool RateLimiter::Admit(std::int64_t key, SteadyTime now, int* retry_after_seconds) {
  if (!options_.enabled()) return true;
  std::lock_guard<std::mutex> lock(mu_);
  if (now >= next_sweep_) DropIdle(now);
  auto [it, inserted] = buckets_.try_emplace(key);
  Bucket& b = it->second;
  if (inserted) {
    b.tokens = options_.burst;
    b.updated = now;
    if (buckets_.size() > options_.max_keys) {
      // Only when more principals are active at once than max_keys: forget the one refilled
      // longest ago (it is the closest to full).
      auto oldest = buckets_.end();
      for (auto i = buckets_.begin(); i != buckets_.end(); ++i) {
        if (i->first != key &&
            (oldest == buckets_.end() || i->second.updated < oldest->second.updated)) {
          oldest = i;
        }
      }
      if (oldest != buckets_.end()) buckets_.erase(oldest);
      it = buckets_.find(key);
    }
  } else if (now > b.updated) {
    b.tokens = std::min<double>(options_.burst,
                                b.tokens + Seconds(now - b.updated) * options_.requests_per_second);
    b.updated = now;
  }
  Bucket& bucket = it->second;
  if (bucket.tokens >= 1.0) {
    bucket.tokens -= 1.0;
    return true;
  }
  *retry_after_seconds = CeilSeconds((1.0 - bucket.tokens) / options_.requests_per_second);
  return false;
}

void RateLimiter::DropIdle(SteadyTime now) {
  // A bucket untouched for burst / rate seconds has refilled completely: dropping it changes
  // nothing (a new bucket starts full).
  const double full_after = options_.burst / options_.requests_per_second;
  for (auto it = buckets_.begin(); it != buckets_.end();) {
    it = Seconds(now - it->second.updated) >= full_after ? buckets_.erase(it) : std::next(it);
  }
  const double every = std::clamp(full_after, 1.0, 60.0);
  next_sweep_ =
      now + std::chrono::duration_cast<SteadyTime::duration>(std::chrono::duration<double>(every));
}

std::size_t RateLimiter::tracked_keys() const {
  std::lock_guard<std::mutex> lock(mu_);
  return buckets_.size();
}

// ---- AuthFailureLimiter -----------------------------------------------------------------------

bool AuthFailureLimiter::Options::IsValid(std::string* why) const {
  if (max_failures < 0 || max_failures > 10000) {
    *why = "auth failure limit must be in [0, 10000] (0: off)";
    return false;
  }
  if (window.count() < 1 || window.count() > 86400) {
    *why = "auth failure window must be in [1, 86400] seconds";
    return false;
  }
  if (max_addresses < 1) {
    *why = "auth failure max_addresses must be >= 1";
    return false;
  }
  if (max_log_lines < 0) {
    *why = "auth failure max_log_lines must be >= 0";
    return false;
  }
  return true;
}

AuthFailureLimiter::AuthFailureLimiter(Options options, LogSink sink)
    : options_(options), sink_(std::move(sink)) {}

bool AuthFailureLimiter::IsRefused(const Entry& e, SteadyTime now, SteadyTime* oldest) const {
  if (e.failures.size() < static_cast<std::size_t>(options_.max_failures)) return false;
  *oldest = e.failures[e.next];
  return *oldest > now - options_.window;
}

void AuthFailureLimiter::RollWindow(SteadyTime now, std::vector<Line>* out) {
  if (!window_started_) {
    window_started_ = true;
    window_start_ = now;
    return;
  }
  if (now - window_start_ < options_.window) return;
  if (unlogged_failures_ > 0) {
    out->push_back({"authentication failures not logged individually",
                    {{"failures", unlogged_failures_},
                     {"addresses", unlogged_addresses_},
                     {"window_seconds", options_.window.count()}}});
  }
  ++window_id_;
  window_start_ = now;
  lines_in_window_ = 0;
  unlogged_failures_ = 0;
  unlogged_addresses_ = 0;
}

void AuthFailureLimiter::Emit(std::vector<Line> lines) const {
  if (!sink_) return;
  for (Line& l : lines) sink_(l.message, l.fields);
}

int AuthFailureLimiter::RetryAfterSeconds(const std::string& address, SteadyTime now) {
  if (options_.max_failures == 0) return 0;
  std::vector<Line> lines;
  int retry_after = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    RollWindow(now, &lines);
    if (auto it = entries_.find(address); it != entries_.end()) {
      SteadyTime oldest;
      if (IsRefused(it->second, now, &oldest)) {
        retry_after = CeilSeconds(Seconds(oldest + options_.window - now));
      }
    }
  }
  Emit(std::move(lines));
  return retry_after;
}

void AuthFailureLimiter::RecordFailure(const std::string& address, const std::string& reason,
                                       const nlohmann::json& context, SteadyTime now) {
  if (options_.max_failures == 0) return;
  std::vector<Line> lines;
  {
    std::lock_guard<std::mutex> lock(mu_);
    RollWindow(now, &lines);
    const auto newest = [](const Entry& e) {
      return e.next == 0 ? e.failures.back() : e.failures[e.next - 1];
    };
    // Forget addresses whose last failure has left the window (oldest first, amortized O(1)).
    while (!lru_.empty()) {
      auto back = entries_.find(lru_.back());
      if (newest(back->second) > now - options_.window) break;
      entries_.erase(back);
      lru_.pop_back();
    }
    auto [it, inserted] = entries_.try_emplace(address);
    Entry& e = it->second;
    if (inserted) {
      lru_.push_front(address);
      e.lru = lru_.begin();
      if (entries_.size() > options_.max_addresses) {
        entries_.erase(lru_.back());
        lru_.pop_back();
      }
    } else {
      lru_.splice(lru_.begin(), lru_, e.lru);
    }
    const std::size_t ring = static_cast<std::size_t>(options_.max_failures);
    if (e.failures.size() < ring) {
      e.failures.push_back(now);
      e.next = e.failures.size() % ring;
    } else {
      e.failures[e.next] = now;
      e.next = (e.next + 1) % e.failures.size();
    }
    int in_window = 0;
    for (SteadyTime t : e.failures) in_window += t > now - options_.window ? 1 : 0;
    SteadyTime oldest;
    const bool refused = IsRefused(e, now, &oldest);
    const std::uint64_t window = window_id_ + 1;
    const bool first = e.logged_window != window;
    const bool newly_refused = refused && e.refusal_window != window;
    if ((first || newly_refused) && lines_in_window_ < options_.max_log_lines) {
      ++lines_in_window_;
      e.logged_window = window;
      if (refused) e.refusal_window = window;
      nlohmann::json fields = {{"address", address},
                               {"reason", reason},
                               {"failures_in_window", in_window},
                               {"window_seconds", options_.window.count()}};
      if (context.is_object()) {
        for (auto c = context.begin(); c != context.end(); ++c) fields[c.key()] = c.value();
      }
      if (refused) {
        fields["retry_after_seconds"] = CeilSeconds(Seconds(oldest + options_.window - now));
        lines.push_back(
            {"authentication refused for this address: too many failures", std::move(fields)});
      } else {
        lines.push_back({"authentication failed", std::move(fields)});
      }
    } else {
      ++unlogged_failures_;
      if (e.counted_window != window) {
        e.counted_window = window;
        ++unlogged_addresses_;
      }
    }
  }
  Emit(std::move(lines));
}

std::size_t AuthFailureLimiter::tracked_addresses() const {
  std::lock_guard<std::mutex> lock(mu_);
  return entries_.size();
}

}  // namespace safetune::api
