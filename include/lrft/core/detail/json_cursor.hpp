#pragma once
/// \file
/// A cursor over JSON text for fast paths: readers of a file's or a line's common shape that
/// build no JSON document. Each read answers false (and may have consumed input) for anything
/// it does not read exactly as nlohmann::json reads it; the caller then reads the whole text
/// with nlohmann::json, so that what is accepted and every error message stay the full
/// reader's. Used by tokenizer.json's scan (tokenizer/hf_tokenizer_json.hpp) and the `lrft`
/// command line's JSON Lines (examples/cli/json_fast.hpp).

#include "lrft/core/types.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace lrft::core::detail {

/// A position in JSON text.
class JsonCursor {
 public:
  explicit JsonCursor(std::string_view text) : p_(text.data()), end_(text.data() + text.size()) {}

  /// Where the cursor is.
  [[nodiscard]] const char* position() const noexcept { return p_; }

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

  /// Reads a JSON string into `out` (replaced), its bytes as nlohmann::json gives them: the
  /// escapes decoded (\uXXXX as UTF-8, a surrogate pair as one code point; a lone surrogate is
  /// false), every other byte well-formed UTF-8 of at least U+0020 (RFC 3629: no overlong
  /// forms, no surrogates, nothing past U+10FFFF), as nlohmann's lexer requires.
  bool string(std::string& out) {
    out.clear();
    if (!eat('"')) return false;
    while (true) {
      const char* start = p_;
      while (p_ < end_ && static_cast<unsigned char>(*p_) >= 0x20 &&
             static_cast<unsigned char>(*p_) < 0x80 && *p_ != '"' && *p_ != '\\')
        ++p_;
      out.append(start, static_cast<std::size_t>(p_ - start));
      if (p_ == end_) return false;
      const auto c = static_cast<unsigned char>(*p_);
      if (c == '"') {
        ++p_;
        return true;
      }
      if (c == '\\') {
        if (end_ - p_ < 2) return false;
        if (p_[1] == 'u') {
          if (!unicode_escape(out)) return false;
          continue;
        }
        const char e = p_[1];
        const char decoded = e == '"' || e == '\\' || e == '/' ? e
                             : e == 'b'                        ? '\b'
                             : e == 'f'                        ? '\f'
                             : e == 'n'                        ? '\n'
                             : e == 'r'                        ? '\r'
                             : e == 't'                        ? '\t'
                                                               : '\0';
        if (decoded == '\0') return false;  // not an escape
        out += decoded;
        p_ += 2;
        continue;
      }
      if (c < 0x20) return false;  // a control character must be escaped
      const std::size_t n = utf8_length(p_, end_);
      if (n == 0) return false;
      out.append(p_, n);
      p_ += n;
    }
  }

  /// Skips one value of any kind without reading it: a string to its closing quote (an
  /// escape's next character skipped), an object or array to its closing bracket (brackets
  /// inside strings not counted), anything else to the next comma, bracket or whitespace. It
  /// checks only enough to find the value's end: what it skips must be read by a full reader.
  bool skip_value() {
    skip_space();
    if (p_ == end_) return false;
    if (*p_ == '"') return skip_string();
    if (*p_ == '{' || *p_ == '[') {
      std::size_t depth = 0;
      while (p_ < end_) {
        const char c = *p_;
        if (c == '"') {
          if (!skip_string()) return false;
          continue;
        }
        ++p_;
        if (c == '{' || c == '[') {
          ++depth;
        } else if (c == '}' || c == ']') {
          if (--depth == 0) return true;
        }
      }
      return false;
    }
    const char* start = p_;
    while (p_ < end_ && *p_ != ',' && *p_ != '}' && *p_ != ']' && *p_ != ' ' && *p_ != '\t' &&
           *p_ != '\n' && *p_ != '\r')
      ++p_;
    return p_ != start;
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
  bool int32_array(TokenIds& ids) {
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
  bool number_rows(std::vector<double>& values, Index& rows, Index& cols) {
    values.clear();
    rows = 0;
    cols = -1;
    if (!eat('[')) return false;
    do {
      if (!eat('[')) return false;
      Index count = 0;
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

  // The length of the well-formed UTF-8 sequence of two to four bytes at `p`, or 0.
  static std::size_t utf8_length(const char* p, const char* end) {
    const auto b = [&](std::ptrdiff_t i) { return static_cast<unsigned char>(p[i]); };
    const auto continuation = [&](std::ptrdiff_t i, unsigned char lo = 0x80,
                                  unsigned char hi = 0xBF) {
      return end - p > i && b(i) >= lo && b(i) <= hi;
    };
    const unsigned char c = b(0);
    if (c >= 0xC2 && c <= 0xDF) return continuation(1) ? 2 : 0;
    if (c == 0xE0) return continuation(1, 0xA0) && continuation(2) ? 3 : 0;
    if ((c >= 0xE1 && c <= 0xEC) || c == 0xEE || c == 0xEF)
      return continuation(1) && continuation(2) ? 3 : 0;
    if (c == 0xED) return continuation(1, 0x80, 0x9F) && continuation(2) ? 3 : 0;
    if (c == 0xF0) return continuation(1, 0x90) && continuation(2) && continuation(3) ? 4 : 0;
    if (c >= 0xF1 && c <= 0xF3)
      return continuation(1) && continuation(2) && continuation(3) ? 4 : 0;
    if (c == 0xF4) return continuation(1, 0x80, 0x8F) && continuation(2) && continuation(3) ? 4 : 0;
    return 0;
  }

  // The value of the four hex digits at p_ + 2 (after "\\u"), or -1.
  [[nodiscard]] std::int32_t hex4() const {
    if (end_ - p_ < 6) return -1;
    std::int32_t v = 0;
    for (int k = 2; k < 6; ++k) {
      const char h = p_[k];
      const int d = h >= '0' && h <= '9'   ? h - '0'
                    : h >= 'a' && h <= 'f' ? h - 'a' + 10
                    : h >= 'A' && h <= 'F' ? h - 'A' + 10
                                           : -1;
      if (d < 0) return -1;
      v = v * 16 + d;
    }
    return v;
  }

  // Decodes the \uXXXX escape at p_ (and the low surrogate's escape after a high one) into
  // `out` as UTF-8.
  bool unicode_escape(std::string& out) {
    std::int32_t cp = hex4();
    if (cp < 0 || (cp >= 0xDC00 && cp <= 0xDFFF)) return false;
    p_ += 6;
    if (cp >= 0xD800 && cp <= 0xDBFF) {
      if (end_ - p_ < 2 || p_[0] != '\\' || p_[1] != 'u') return false;
      const std::int32_t low = hex4();
      if (low < 0xDC00 || low > 0xDFFF) return false;
      p_ += 6;
      cp = 0x10000 + ((cp - 0xD800) << 10) + (low - 0xDC00);
    }
    const auto byte = [&](std::int32_t v) { out += static_cast<char>(v); };
    if (cp < 0x80) {
      byte(cp);
    } else if (cp < 0x800) {
      byte(0xC0 | (cp >> 6));
      byte(0x80 | (cp & 0x3F));
    } else if (cp < 0x10000) {
      byte(0xE0 | (cp >> 12));
      byte(0x80 | ((cp >> 6) & 0x3F));
      byte(0x80 | (cp & 0x3F));
    } else {
      byte(0xF0 | (cp >> 18));
      byte(0x80 | ((cp >> 12) & 0x3F));
      byte(0x80 | ((cp >> 6) & 0x3F));
      byte(0x80 | (cp & 0x3F));
    }
    return true;
  }

  // Skips a string from its opening quote to past its closing one.
  bool skip_string() {
    ++p_;
    while (p_ < end_) {
      const char c = *p_++;
      if (c == '"') return true;
      if (c == '\\') {
        if (p_ == end_) return false;
        ++p_;
      }
    }
    return false;
  }

  const char* p_;
  const char* end_;
};

}  // namespace lrft::core::detail
