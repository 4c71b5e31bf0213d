#pragma once
// The fast path of the `lrft` subcommands' JSON Lines: a reader for the common shapes of a line
// ({"actions": [[numbers] x H]}, {"ids": [integers]}, the fields of a `score` line) that builds
// no JSON document, and writers of the replies that allocate nothing once their buffer is warm.
//
// The reader accepts a line only when nlohmann::json would read it to the same values: the JSON
// grammar exactly (no leading zeros, no "+1", ".5", "1.", NaN or Infinity), keys without
// escapes, numbers that std::from_chars reads without a range error (libstdc++'s from_chars is
// correctly rounded, as glibc's strtod, which nlohmann uses; it reads first, and the few places
// where its grammar is wider than JSON's are checked after it), integers read in one pass, "-0"
// read as the integer 0 (as nlohmann reads it), no key twice. Anything else makes it answer false,
// and the caller then reads the line with nlohmann::json as before, so that what is accepted and
// every error message stay those of the full reader. The writers print what nlohmann::json::dump
// prints for the same values but for the digits of some doubles: integers in decimal, doubles
// with the fewest digits that read back to them in dump's layout (cli/json_double.hpp: "1.0",
// "1e-05", "-0.0"; dump's Grisu2 has a digit more for about one double in 1,700), non-finite
// doubles as null, objects with their keys sorted.

#include "cli/json_double.hpp"

#include <lrft/core/types.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace lrft::cli::json_fast {

/// A position in one line of JSON.
class Cursor {
 public:
  explicit Cursor(std::string_view text) : p_(text.data()), end_(text.data() + text.size()) {}

  /// Skips JSON whitespace.
  void skip_space() {
    while (p_ < end_ && (*p_ == ' ' || *p_ == '\t' || *p_ == '\n' || *p_ == '\r')) ++p_;
  }
  /// Consumes `c` after whitespace; false (nothing consumed but the whitespace) if it is not next.
  bool eat(char c) {
    skip_space();
    if (p_ < end_ && *p_ == c) {
      ++p_;
      return true;
    }
    return false;
  }
  /// Whether only whitespace is left.
  bool at_end() {
    skip_space();
    return p_ == end_;
  }
  /// Reads a key without escapes and the colon after it into `key`.
  bool key(std::string_view& key) {
    if (!eat('"')) return false;
    const char* start = p_;
    while (p_ < end_ && *p_ != '"' && *p_ != '\\' && static_cast<unsigned char>(*p_) >= 0x20) ++p_;
    if (p_ == end_ || *p_ != '"') return false;
    key = std::string_view(start, static_cast<std::size_t>(p_ - start));
    ++p_;
    return eat(':');
  }

  /// Reads a JSON number as nlohmann::json::get<double>() would give it; false for a number
  /// from_chars cannot read exactly (out of range), one that is not finite, or text that is not
  /// a JSON number. from_chars reads first, as far as it reads a number (it takes more than
  /// JSON's numbers, never fewer), and where the two grammars differ is checked after it, for
  /// a second look at a few characters instead of a lexer's pass over all of them: a digit
  /// first (after the sign: no "inf", "nan", ".5", "+1"), no leading zero ("01"), a digit
  /// after the point ("1.", "1.e5").
  bool number(double& value) {
    skip_space();
    const char* start = p_;
    const char* digits = start != end_ && *start == '-' ? start + 1 : start;
    if (digits == end_ || !is_digit(*digits)) return false;
    if (*digits == '0' && digits + 1 != end_ && is_digit(digits[1])) return false;
    const auto [end, ec] = std::from_chars(start, end_, value);
    if (ec != std::errc() || !std::isfinite(value)) return false;
    const char* point = digits;
    while (point < end && is_digit(*point)) ++point;
    if (point < end && *point == '.' && (point + 1 == end || !is_digit(point[1]))) return false;
    p_ = end;
    // "-0" is the integer 0 to nlohmann, not -0.0 ("-0.0" and "-0e0" are -0.0).
    if (value == 0 && std::find_first_of(start, end, kFloatMarks.begin(), kFloatMarks.end()) == end)
      value = 0;
    return true;
  }

  /// Reads a JSON integer (no fraction, no exponent) that fits in 32 bits, in one pass over
  /// its digits; anything else (a fraction, an exponent, a leading zero, too many digits) is
  /// false and left to the full reader.
  bool int32(std::int32_t& value) {
    skip_space();
    const char* p = p_;
    const bool negative = p < end_ && *p == '-';
    if (negative) ++p;
    const char* digits = p;
    std::int64_t v = 0;
    for (; p < end_ && is_digit(*p) && p - digits <= 10; ++p) v = v * 10 + (*p - '0');
    const auto count = p - digits;
    if (count == 0 || count > 10 || (*digits == '0' && count > 1)) return false;
    if (p < end_ && (*p == '.' || *p == 'e' || *p == 'E')) return false;  // not an integer
    if (negative) v = -v;
    if (v < std::numeric_limits<std::int32_t>::min() ||
        v > std::numeric_limits<std::int32_t>::max())
      return false;
    value = static_cast<std::int32_t>(v);
    p_ = p;
    return true;
  }

  /// Reads an array of 32-bit integers into `ids` (cleared first).
  bool int32_array(core::TokenIds& ids) {
    ids.clear();
    if (!eat('[')) return false;
    if (eat(']')) return true;
    do {
      std::int32_t v = 0;
      if (!int32(v)) return false;
      ids.push_back(v);
    } while (eat(','));
    return eat(']');
  }

  /// Reads a non-empty array of non-empty rows of equally many finite numbers into `values`
  /// (row after row, cleared first), their count into `rows` and `cols`.
  bool number_rows(std::vector<double>& values, core::Index& rows, core::Index& cols) {
    values.clear();
    rows = 0;
    cols = -1;
    if (!eat('[')) return false;
    do {
      if (!eat('[')) return false;
      core::Index count = 0;
      do {
        double v = 0;
        if (!number(v)) return false;
        values.push_back(v);
        ++count;
      } while (eat(','));
      if (!eat(']')) return false;
      if (cols >= 0 && count != cols) return false;
      cols = count;
      ++rows;
    } while (eat(','));
    return eat(']');
  }

 private:
  static constexpr std::string_view kFloatMarks = ".eE";  // what makes a JSON number a float
  static bool is_digit(char c) { return c >= '0' && c <= '9'; }

  const char* p_;
  const char* end_;
};

/// A line {"actions": [[D numbers] x H]} and nothing else: its numbers row after row.
inline bool read_actions_line(std::string_view text, std::vector<double>& values, core::Index& rows,
                              core::Index& cols) {
  Cursor c(text);
  std::string_view key;
  return c.eat('{') && c.key(key) && key == "actions" && c.number_rows(values, rows, cols) &&
         c.eat('}') && c.at_end();
}

/// A line {"ids": [32-bit integers]} and nothing else.
inline bool read_ids_line(std::string_view text, core::TokenIds& ids) {
  Cursor c(text);
  std::string_view key;
  return c.eat('{') && c.key(key) && key == "ids" && c.int32_array(ids) && c.eat('}') && c.at_end();
}

/// Copies `values` (row after row) into `chunk`, resized to rows x cols.
inline void fill_chunk(const std::vector<double>& values, core::Index rows, core::Index cols,
                       core::ActionChunk& chunk) {
  chunk.resize(rows, cols);
  for (core::Index t = 0; t < rows; ++t) {
    for (core::Index k = 0; k < cols; ++k)
      chunk(t, k) = values[static_cast<std::size_t>(t * cols + k)];
  }
}

/// Appends an integer as nlohmann::json::dump prints it.
template <typename Int>
void append_int(std::string& out, Int value) {
  std::array<char, 24> buffer{};
  const auto [end, ec] = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
  out.append(buffer.data(), static_cast<std::size_t>(end - buffer.data()));
}

/// Writes a double as a JSON value to `p` and returns the end: the fewest digits that read back
/// to it, in nlohmann::json::dump's layout (cli/json_double.hpp), or null when it is not
/// finite, as dump prints it. [p, p + json_double::kBufferChars) must be writable.
inline char* write_double(char* p, double value) {
  if (std::isfinite(value)) return json_double::write(p, value);
  std::memcpy(p, "null", 4);
  return p + 4;
}

/// Appends a double as write_double writes it.
inline void append_double(std::string& out, double value) {
  std::array<char, json_double::kBufferChars> buffer;
  const char* end = write_double(buffer.data(), value);
  out.append(buffer.data(), static_cast<std::size_t>(end - buffer.data()));
}

/// Appends ids as a JSON array.
inline void append_ids(std::string& out, core::TokenSpan ids) {
  out += '[';
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (i != 0) out += ',';
    append_int(out, ids[i]);
  }
  out += ']';
}

/// Appends a chunk as a JSON array of rows (chunk_to_json(chunk).dump()'s layout, its doubles
/// as append_double writes them), written in place in `out` grown to what the longest text
/// would take, then cut to what it took.
inline void append_chunk(std::string& out, const core::ActionChunk& chunk) {
  const std::size_t start = out.size();
  const auto count = static_cast<std::size_t>(chunk.size());
  // each double, its comma or bracket; two brackets a row; the slack of the last write
  out.resize(start + count * (json_double::kMaxChars + 1) +
             2 * static_cast<std::size_t>(chunk.rows()) + 2 + json_double::kBufferChars);
  char* p = out.data() + start;
  *p++ = '[';
  for (core::Index t = 0; t < chunk.rows(); ++t) {
    if (t != 0) *p++ = ',';
    *p++ = '[';
    for (core::Index k = 0; k < chunk.cols(); ++k) {
      if (k != 0) *p++ = ',';
      p = write_double(p, chunk(t, k));
    }
    *p++ = ']';
  }
  *p++ = ']';
  out.resize(static_cast<std::size_t>(p - out.data()));
}

}  // namespace lrft::cli::json_fast
