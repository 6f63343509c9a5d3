// Expected<T, E>: a value or the error that prevented it (std::expected is C++23; this is the
// part the services need).
//
// Services return Expected<T, DomainError> (domain_error.h) for anything a request can cause;
// only the route layer turns the error into HTTP. An Expected is never empty.
//
//   Expected<SessionRow> Get(...) {
//     if (!row) return Unexpected(DomainError::NotFound("no session 'x'"));
//     return *row;
//   }
//   Expected<SessionRow> r = service.Get(...);
//   if (!r) render(r.error()); else use(*r);
#pragma once

#include <cassert>
#include <utility>
#include <variant>

#include "server/service/domain_error.h"

namespace safetune::service {

template <typename E>
struct UnexpectedValue {
  E error;
};

template <typename E>
UnexpectedValue<E> Unexpected(E error) {
  return {std::move(error)};
}

template <typename T, typename E = DomainError>
class [[nodiscard]] Expected {
 public:
  Expected(T value) : v_(std::in_place_index<0>, std::move(value)) {}  // NOLINT: implicit
  Expected(UnexpectedValue<E> u) : v_(std::in_place_index<1>, std::move(u.error)) {}  // NOLINT

  bool has_value() const { return v_.index() == 0; }
  explicit operator bool() const { return has_value(); }

  T& operator*() & {
    assert(has_value());
    return std::get<0>(v_);
  }
  const T& operator*() const& {
    assert(has_value());
    return std::get<0>(v_);
  }
  // *std::move(e) moves the value out (a snapshot of a long history is not copied).
  T&& operator*() && {
    assert(has_value());
    return std::get<0>(std::move(v_));
  }
  T* operator->() { return &**this; }
  const T* operator->() const { return &**this; }
  const E& error() const {
    assert(!has_value());
    return std::get<1>(v_);
  }

 private:
  std::variant<T, E> v_;
};

// Success without a value, or the error.
template <typename E>
class [[nodiscard]] Expected<void, E> {
 public:
  Expected() = default;
  Expected(UnexpectedValue<E> u) : error_(std::move(u.error)), ok_(false) {}  // NOLINT

  bool has_value() const { return ok_; }
  explicit operator bool() const { return ok_; }
  const E& error() const {
    assert(!ok_);
    return error_;
  }

 private:
  E error_{};
  bool ok_ = true;
};

}  // namespace safetune::service
