#pragma once
// Returned errors for bad input: a function that can be handed bad data
// returns Status or Result<T>; the message names the field and the value
// ("sources[2].level_db: expected a number, got \"loud\"").
// Programmer errors are assert()s, not Statuses.

#include <cassert>
#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace sonomap {

class [[nodiscard]] Status {
 public:
  Status() = default;
  static Status Error(std::string message) { return Status(std::move(message)); }

  bool ok() const { return !message_.has_value(); }
  const std::string& message() const {
    assert(!ok());
    return *message_;
  }
  // Prefixes the message with where the error happened ("map.yaml: ...").
  Status WithContext(const std::string& context) && {
    if (!ok()) *message_ = context + ": " + *message_;
    return std::move(*this);
  }

 private:
  explicit Status(std::string message) : message_(std::move(message)) {}
  std::optional<std::string> message_;
};

inline Status OkStatus() { return Status(); }

// A number as an error message shows it: up to 12 significant digits, so
// 100000000 reads as 100000000 and 0.025 as 0.025.
std::string NumberText(double value);

template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status error) : value_(std::move(error)) { assert(!std::get<Status>(value_).ok()); }

  bool ok() const { return std::holds_alternative<T>(value_); }
  const T& value() const& {
    assert(ok());
    return std::get<T>(value_);
  }
  T& value() & {
    assert(ok());
    return std::get<T>(value_);
  }
  T&& value() && {
    assert(ok());
    return std::get<T>(std::move(value_));
  }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

  Status status() const { return ok() ? OkStatus() : std::get<Status>(value_); }
  const std::string& message() const { return std::get<Status>(value_).message(); }

 private:
  std::variant<T, Status> value_;
};

}  // namespace sonomap

// Returns the Status of `expr` from the enclosing function when it is an error.
#define SONOMAP_RETURN_IF_ERROR(expr)          \
  do {                                         \
    ::sonomap::Status sonomap_status_ = (expr); \
    if (!sonomap_status_.ok()) return sonomap_status_; \
  } while (0)
