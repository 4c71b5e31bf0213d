#pragma once
/// \file
/// LRFT_ASSERT: checks of internal invariants (programmer errors), redefinable by users.

#include <cstdio>
#include <cstdlib>

namespace lrft::core::detail {

/// Prints the failed assertion and aborts; the default action of LRFT_ASSERT.
[[noreturn]] inline void assert_fail(const char* file, int line, const char* message) noexcept {
  std::fprintf(stderr, "%s:%d: lrft assertion failed: %s\n", file, line, message);
  std::abort();
}

}  // namespace lrft::core::detail

/// Checks an invariant that only a bug in lrft (or a broken contract of a user-supplied type)
/// can break. Bad data never reaches it: data errors are reported as lrft::core::Result values
/// or exceptions. Define LRFT_ASSERT before including lrft to route failures elsewhere, as
/// FMT_ASSERT allows; define it to nothing to remove the checks.
#ifndef LRFT_ASSERT
#define LRFT_ASSERT(condition, message) \
  ((condition) ? static_cast<void>(0)   \
               : ::lrft::core::detail::assert_fail(__FILE__, __LINE__, (message)))
#endif
