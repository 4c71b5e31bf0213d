#pragma once
// A small, strict argument parser for the `lrft` subcommands: --name value and --flag forms,
// every option declared up front; unknown options, stray arguments and missing values are
// errors (a mistyped `--npy out.npy` must not be silently ignored).

#include <charconv>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

/// A usage error: printed with the subcommand's usage line, exit status 2.
class UsageError : public std::runtime_error {
 public:
  explicit UsageError(const std::string& message) : std::runtime_error(message) {}
};

/// Parsed options of one subcommand.
class Args {
 public:
  /// Parses `args` given the options that take a value and the flags that do not.
  Args(std::span<const std::string> args, std::set<std::string, std::less<>> valued,
       std::set<std::string, std::less<>> flags = {}) {
    for (std::size_t i = 0; i < args.size(); ++i) {
      std::string_view arg = args[i];
      if (arg.size() < 3 || arg.substr(0, 2) != "--") {
        throw UsageError("unexpected argument '" + std::string(arg) + "'");
      }
      std::string name(arg.substr(2));
      std::optional<std::string> inline_value;
      if (const auto eq = name.find('='); eq != std::string::npos) {
        inline_value = name.substr(eq + 1);
        name = name.substr(0, eq);
      }
      if (flags.count(name) != 0) {
        if (inline_value) throw UsageError("--" + name + " takes no value");
        flags_.insert(name);
      } else if (valued.count(name) != 0) {
        if (inline_value) {
          values_[name] = *inline_value;
        } else {
          if (i + 1 >= args.size()) throw UsageError("--" + name + " needs a value");
          values_[name] = args[++i];
        }
      } else {
        throw UsageError("unknown option --" + name);
      }
    }
  }

  /// Whether flag --name was given.
  [[nodiscard]] bool flag(std::string_view name) const {
    return flags_.count(std::string(name)) != 0;
  }
  /// Whether option --name was given.
  [[nodiscard]] bool has(std::string_view name) const {
    return values_.count(std::string(name)) != 0;
  }

  /// The value of a required option.
  [[nodiscard]] std::string required(std::string_view name) const {
    const auto it = values_.find(std::string(name));
    if (it == values_.end()) throw UsageError("missing --" + std::string(name));
    return it->second;
  }
  /// The value of an optional string option.
  [[nodiscard]] std::string get(std::string_view name, std::string fallback) const {
    const auto it = values_.find(std::string(name));
    return it == values_.end() ? fallback : it->second;
  }
  /// An optional integer option.
  [[nodiscard]] long long get_int(std::string_view name, long long fallback) const {
    return has(name) ? parse_int(name, required(name)) : fallback;
  }
  /// An optional finite floating-point option.
  [[nodiscard]] double get_double(std::string_view name, double fallback) const {
    return has(name) ? parse_double(name, required(name)) : fallback;
  }

  /// Parses an integer option value, naming the option on error.
  static long long parse_int(std::string_view name, std::string_view text) {
    long long value = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (ec != std::errc() || end != text.data() + text.size()) {
      throw UsageError("--" + std::string(name) + ": not an integer: '" + std::string(text) + "'");
    }
    return value;
  }
  /// Parses a finite floating-point option value, naming the option on error.
  static double parse_double(std::string_view name, std::string_view text) {
    double value = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (ec != std::errc() || end != text.data() + text.size() || !std::isfinite(value)) {
      throw UsageError("--" + std::string(name) + ": not a finite number: '" + std::string(text) +
                       "'");
    }
    return value;
  }
  /// Parses a comma-separated list of numbers ("0.01,0.02").
  static std::vector<double> parse_double_list(std::string_view name, std::string_view text) {
    std::vector<double> values;
    std::size_t start = 0;
    while (start <= text.size()) {
      const auto comma = text.find(',', start);
      const auto end = comma == std::string_view::npos ? text.size() : comma;
      values.push_back(parse_double(name, text.substr(start, end - start)));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    return values;
  }
  /// Parses a comma-separated list of integers ("5,6").
  static std::vector<long long> parse_int_list(std::string_view name, std::string_view text) {
    std::vector<long long> values;
    std::size_t start = 0;
    while (start <= text.size()) {
      const auto comma = text.find(',', start);
      const auto end = comma == std::string_view::npos ? text.size() : comma;
      values.push_back(parse_int(name, text.substr(start, end - start)));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    return values;
  }

 private:
  std::map<std::string, std::string, std::less<>> values_;
  std::set<std::string, std::less<>> flags_;
};

}  // namespace lrft::cli
