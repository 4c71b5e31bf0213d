#pragma once
// The fast path of the `lrft` subcommands' JSON Lines: a reader for the common shapes of a line
// ({"actions": [[numbers] x H]}, {"ids": [integers]}, the fields of a `score` line) that builds
// no JSON document, and writers of the replies that allocate nothing once their buffer is warm.
//
// The reader accepts a line only when nlohmann::json would read it to the same values: the JSON
// grammar exactly (no leading zeros, no "+1", ".5", "1.", NaN or Infinity), keys without
// escapes, numbers that std::from_chars reads without a range error (libstdc++'s from_chars is
// correctly rounded, as glibc's strtod, which nlohmann uses), "-0" read as the integer 0 (as
// nlohmann reads it), no key twice. Anything else makes it answer false, and the caller then
// reads the line with nlohmann::json as before, so that what is accepted and every error
// message stay those of the full reader. The writers print what nlohmann::json::dump prints for
// the same values, byte for byte: integers in decimal, doubles with nlohmann's own to_chars
// (Grisu2, "1.0", "1e-05", "-0.0"), non-finite doubles as null, objects with their keys sorted.

#include <lrft/core/types.hpp>

#include <nlohmann/json.hpp>

#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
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
  /// from_chars cannot read exactly (out of range) or one that is not finite.
  bool number(double& value) {
    skip_space();
    const char* start = p_;
    bool integer = true;
    if (!lex_number(integer)) return false;
    const auto [end, ec] = std::from_chars(start, p_, value);
    if (ec != std::errc() || end != p_ || !std::isfinite(value)) return false;
    if (integer && value == 0) value = 0;  // "-0" is the integer 0 to nlohmann, not -0.0
    return true;
  }

  /// Reads a JSON integer (no fraction, no exponent) that fits in 32 bits.
  bool int32(std::int32_t& value) {
    skip_space();
    const char* start = p_;
    bool integer = true;
    if (!lex_number(integer) || !integer) return false;
    const auto [end, ec] = std::from_chars(start, p_, value);
    return ec == std::errc() && end == p_;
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
  // -?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?, clearing `integer` on a fraction or exponent.
  bool lex_number(bool& integer) {
    if (p_ < end_ && *p_ == '-') ++p_;
    if (p_ == end_) return false;
    if (*p_ == '0') {
      ++p_;
    } else if (*p_ >= '1' && *p_ <= '9') {
      skip_digits();
    } else {
      return false;
    }
    if (p_ < end_ && *p_ == '.') {
      ++p_;
      integer = false;
      if (!skip_digits()) return false;
    }
    if (p_ < end_ && (*p_ == 'e' || *p_ == 'E')) {
      ++p_;
      integer = false;
      if (p_ < end_ && (*p_ == '+' || *p_ == '-')) ++p_;
      if (!skip_digits()) return false;
    }
    return true;
  }
  bool skip_digits() {
    const char* start = p_;
    while (p_ < end_ && *p_ >= '0' && *p_ <= '9') ++p_;
    return p_ != start;
  }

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

/// Appends a double as nlohmann::json::dump prints it (its own to_chars; null when not finite).
inline void append_double(std::string& out, double value) {
  if (!std::isfinite(value)) {
    out += "null";
    return;
  }
  std::array<char, 64> buffer{};  // the size of nlohmann's serializer's number buffer
  const char* end = nlohmann::detail::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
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

/// Appends a chunk as a JSON array of rows (what chunk_to_json(chunk).dump() prints).
inline void append_chunk(std::string& out, const core::ActionChunk& chunk) {
  out += '[';
  for (core::Index t = 0; t < chunk.rows(); ++t) {
    if (t != 0) out += ',';
    out += '[';
    for (core::Index k = 0; k < chunk.cols(); ++k) {
      if (k != 0) out += ',';
      append_double(out, chunk(t, k));
    }
    out += ']';
  }
  out += ']';
}

}  // namespace lrft::cli::json_fast
