#pragma once
/// \file
/// Result<T>: a value or an Error, for failures that are data rather than bugs (a model's
/// malformed token ids, an unreachable pose). It is C++23's std::expected cut to what lrft needs.

#include "lrft/core/assert.hpp"

#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <variant>

namespace lrft::core {

/// What went wrong, coarse enough to branch on; Error::message says the details.
enum class Errc {
  invalid_argument,  ///< An argument out of its documented domain.
  non_finite,        ///< A NaN or infinity where a finite number is required.
  shape_mismatch,    ///< Sizes that disagree (wrong H, D, group size, mask length).
  empty_input,       ///< Nothing to work on (no ids, no chunks, an empty batch).
  id_out_of_range,   ///< A token id outside the vocabulary or the action-token range.
  invalid_utf8,      ///< Decoded bytes that are not valid UTF-8.
  not_scalar_value,  ///< A code point that is a surrogate or above U+10FFFF.
  out_of_alphabet,   ///< A decoded coefficient outside the tokenizer's alphabet.
  wrong_count,       ///< A number of decoded coefficients other than H * D.
  unreachable,       ///< A target no solution reaches (inverse kinematics, a tuning target).
};

/// A short, stable name of an error code ("invalid_utf8"), for logs and JSON output.
[[nodiscard]] constexpr std::string_view to_string(Errc code) noexcept {
  switch (code) {
    case Errc::invalid_argument:
      return "invalid_argument";
    case Errc::non_finite:
      return "non_finite";
    case Errc::shape_mismatch:
      return "shape_mismatch";
    case Errc::empty_input:
      return "empty_input";
    case Errc::id_out_of_range:
      return "id_out_of_range";
    case Errc::invalid_utf8:
      return "invalid_utf8";
    case Errc::not_scalar_value:
      return "not_scalar_value";
    case Errc::out_of_alphabet:
      return "out_of_alphabet";
    case Errc::wrong_count:
      return "wrong_count";
    case Errc::unreachable:
      return "unreachable";
  }
  return "unknown";
}

/// An expected failure: a code to branch on and a message for people.
struct Error {
  Errc code = Errc::invalid_argument;  ///< What kind of failure.
  std::string message;                 ///< What exactly, naming the offending position or value.

  friend bool operator==(const Error&, const Error&) = default;
};

/// A failed Result of any value type: `return fail(Errc::wrong_count, "...")`.
struct Failure {
  Error error;  ///< The failure carried into the Result.
};

/// Makes a Failure that converts to any Result<T>.
[[nodiscard]] inline Failure fail(Errc code, std::string message) {
  return Failure{Error{code, std::move(message)}};
}

/// Either a T or an Error. Reading the value of a failed Result is a programmer error
/// (LRFT_ASSERT); check has_value() or use value_or() first.
template <typename T>
class [[nodiscard]] Result {
  static_assert(!std::is_reference_v<T>, "Result<T> holds values, not references");
  static_assert(!std::is_same_v<std::remove_cv_t<T>, Error>, "Result<Error> is ambiguous");

 public:
  /// A successful result holding `value`.
  Result(T value) : state_(std::in_place_index<0>, std::move(value)) {}  // NOLINT(implicit)
  /// A failed result.
  Result(Failure failure) : state_(std::in_place_index<1>, std::move(failure.error)) {}  // NOLINT

  /// Whether the result holds a value.
  [[nodiscard]] bool has_value() const noexcept { return state_.index() == 0; }
  /// Same as has_value().
  explicit operator bool() const noexcept { return has_value(); }

  /// The value; the result must hold one.
  [[nodiscard]] T& value() & {
    LRFT_ASSERT(has_value(), "Result::value() on a failed result");
    return std::get<0>(state_);
  }
  /// The value; the result must hold one.
  [[nodiscard]] const T& value() const& {
    LRFT_ASSERT(has_value(), "Result::value() on a failed result");
    return std::get<0>(state_);
  }
  /// The value, moved out; the result must hold one.
  [[nodiscard]] T&& value() && {
    LRFT_ASSERT(has_value(), "Result::value() on a failed result");
    return std::get<0>(std::move(state_));
  }
  /// The value, or `fallback` when the result failed.
  template <typename U>
  [[nodiscard]] T value_or(U&& fallback) const& {
    return has_value() ? std::get<0>(state_) : static_cast<T>(std::forward<U>(fallback));
  }
  /// The error; the result must have failed.
  [[nodiscard]] const Error& error() const& {
    LRFT_ASSERT(!has_value(), "Result::error() on a successful result");
    return std::get<1>(state_);
  }

  /// Access to the value; the result must hold one.
  T& operator*() & { return value(); }
  /// Access to the value; the result must hold one.
  const T& operator*() const& { return value(); }
  /// Member access to the value; the result must hold one.
  T* operator->() { return &value(); }
  /// Member access to the value; the result must hold one.
  const T* operator->() const { return &value(); }

 private:
  std::variant<T, Error> state_;
};

/// A result with no value: success, or an Error.
template <>
class [[nodiscard]] Result<void> {
 public:
  /// A successful result.
  Result() = default;
  /// A failed result.
  Result(Failure failure) : error_(std::move(failure.error)), ok_(false) {}  // NOLINT(implicit)

  /// Whether the operation succeeded.
  [[nodiscard]] bool has_value() const noexcept { return ok_; }
  /// Same as has_value().
  explicit operator bool() const noexcept { return ok_; }
  /// The error; the result must have failed.
  [[nodiscard]] const Error& error() const& {
    LRFT_ASSERT(!ok_, "Result::error() on a successful result");
    return error_;
  }

 private:
  Error error_;
  bool ok_ = true;
};

/// A successful Result<void>.
[[nodiscard]] inline Result<void> ok() {
  return {};
}

}  // namespace lrft::core
