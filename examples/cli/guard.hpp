#pragma once
// The one place where the `lrft` subcommands and lrft_trainer turn what they throw into a
// message and an exit status. Included by both programs.

#include "cli/args.hpp"

#include <exception>
#include <ostream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

namespace lrft::cli {

/// An error that ends a program with its own exit status (for statuses other than 1 and 2);
/// its message is followed by `hint` ("; rerun the same command to continue").
class ExitStatusError : public std::runtime_error {
 public:
  ExitStatusError(const std::string& message, int status, std::string hint)
      : std::runtime_error(message), status_(status), hint_(std::move(hint)) {}

  /// The program's exit status.
  [[nodiscard]] int status() const noexcept { return status_; }
  /// What follows the message.
  [[nodiscard]] const std::string& hint() const noexcept { return hint_; }

 private:
  int status_;
  std::string hint_;
};

/// How a program reports the error it stops on.
struct ErrorReport {
  std::string_view program;                  ///< Opens every message: "lrft fit", "lrft_trainer".
  std::string_view usage_tail;               ///< Follows a usage error's line: usage, a pointer.
  std::string_view error_label = "error: ";  ///< Precedes any other error's message.
};

/// Runs `body`, which returns the exit status, and maps what it throws to one line on `err`
/// and an exit status: a UsageError "<program>: <message>\n<usage_tail>", 2; an
/// ExitStatusError "<program>: <message><hint>\n", its status; any other std::exception
/// "<program>: <error_label><message>\n", 1.
template <typename Body>
int guarded(std::ostream& err, const ErrorReport& report, Body&& body) {
  try {
    return std::forward<Body>(body)();
  } catch (const UsageError& e) {
    err << report.program << ": " << e.what() << "\n" << report.usage_tail;
    return 2;
  } catch (const ExitStatusError& e) {
    err << report.program << ": " << e.what() << e.hint() << "\n";
    return e.status();
  } catch (const std::exception& e) {
    err << report.program << ": " << report.error_label << e.what() << "\n";
    return 1;
  }
}

}  // namespace lrft::cli
