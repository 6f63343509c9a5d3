// ConnectionLimiter: caps the open connections, in total and per client address.
//
// Without caps, 1,100 idle sockets from one client exhausted the process's descriptors and
// nobody else got in (issue 14). The total cap keeps the server under its open-file limit (the
// database needs descriptors too); the per-address cap keeps one client from taking all of the
// total. The HTTP server asks TryAdmit() for every accepted socket and closes the socket at once
// when it is refused; the Slot it gets back is held by the connection and frees its place when
// destroyed. Thread-safe.
//
//   ConnectionLimiter limiter({.max_total = 512, .max_per_address = 64});
//   ConnectionLimiter::Admission a = limiter.TryAdmit("203.0.113.7");
//   if (a.verdict != ConnectionLimiter::Verdict::kAdmitted) { close(); }
//   else { session.hold(std::move(a.slot)); }
#pragma once

#include <cstddef>
#include <mutex>
#include <string>
#include <unordered_map>
#include <utility>

namespace safetune::http {

class ConnectionLimiter {
 public:
  struct Options {
    int max_total = 512;
    int max_per_address = 64;
    bool IsValid(std::string* why) const {
      if (max_total < 1 || max_total > 1000000) {
        *why = "max-connections must be in [1, 1000000]";
        return false;
      }
      if (max_per_address < 1 || max_per_address > max_total) {
        *why = "max-connections-per-client must be in [1, max-connections]";
        return false;
      }
      return true;
    }
  };

  enum class Verdict { kAdmitted, kOverTotal, kOverPerAddress };

  // A connection's place; frees it when destroyed. Movable, not copyable; empty when refused.
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& o) noexcept
        : owner_(std::exchange(o.owner_, nullptr)), address_(std::move(o.address_)) {}
    Slot& operator=(Slot&& o) noexcept {
      if (this != &o) {
        Release();
        owner_ = std::exchange(o.owner_, nullptr);
        address_ = std::move(o.address_);
      }
      return *this;
    }
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    ~Slot() { Release(); }
    bool held() const { return owner_ != nullptr; }

   private:
    friend class ConnectionLimiter;
    Slot(ConnectionLimiter* owner, std::string address)
        : owner_(owner), address_(std::move(address)) {}
    void Release() {
      if (owner_ != nullptr) owner_->Free(address_);
      owner_ = nullptr;
    }
    ConnectionLimiter* owner_ = nullptr;
    std::string address_;
  };

  struct Admission {
    Verdict verdict = Verdict::kAdmitted;
    Slot slot;  // held only when admitted
  };

  explicit ConnectionLimiter(Options options) : options_(options) {}
  ConnectionLimiter(const ConnectionLimiter&) = delete;
  ConnectionLimiter& operator=(const ConnectionLimiter&) = delete;

  // `address` is the client's IP address without the port.
  Admission TryAdmit(const std::string& address) {
    std::lock_guard<std::mutex> lock(mu_);
    if (total_ >= static_cast<std::size_t>(options_.max_total)) return {Verdict::kOverTotal, {}};
    int& n = per_address_[address];
    if (n >= options_.max_per_address) return {Verdict::kOverPerAddress, {}};
    ++n;
    ++total_;
    return {Verdict::kAdmitted, Slot(this, address)};
  }

  std::size_t open() const {
    std::lock_guard<std::mutex> lock(mu_);
    return total_;
  }
  // The number of addresses with an open connection (the map never outgrows the live set).
  std::size_t addresses() const {
    std::lock_guard<std::mutex> lock(mu_);
    return per_address_.size();
  }
  const Options& options() const { return options_; }

 private:
  void Free(const std::string& address) {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = per_address_.find(address);
    if (it == per_address_.end()) return;
    --total_;
    if (--it->second == 0) per_address_.erase(it);
  }

  const Options options_;
  mutable std::mutex mu_;
  std::size_t total_ = 0;
  std::unordered_map<std::string, int> per_address_;
};

}  // namespace safetune::http
