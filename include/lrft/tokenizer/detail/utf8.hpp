#pragma once
/// \file
/// UTF-8 decoding and encoding for the byte-level tokenizer.

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::tokenizer::detail {

/// U+FFFD, what invalid UTF-8 decodes to.
inline constexpr char32_t kReplacementChar = 0xFFFD;

/// Whether `b` leads a two-byte UTF-8 sequence (U+0080..U+07FF).
constexpr bool is_two_byte_lead(std::uint8_t b) noexcept {
  return b >= 0xC2 && b <= 0xDF;
}

/// Decodes the code point at `text[pos]`, advancing `pos`. An ill-formed sequence decodes to
/// U+FFFD and consumes its maximal valid prefix, at least one byte (the "maximal subpart"
/// practice of Unicode chapter 3 that Rust's String::from_utf8_lossy follows).
inline char32_t decode_utf8_at(std::string_view text, std::size_t& pos) noexcept {
  const auto byte = [&](std::size_t i) { return static_cast<std::uint8_t>(text[i]); };
  const std::uint8_t b0 = byte(pos);
  if (b0 < 0x80) {
    ++pos;
    return b0;
  }
  std::size_t need = 0;
  char32_t cp = 0;
  std::uint8_t lo = 0x80;
  std::uint8_t hi = 0xBF;
  if (is_two_byte_lead(b0)) {
    need = 1;
    cp = b0 & 0x1Fu;
  } else if (b0 >= 0xE0 && b0 <= 0xEF) {
    need = 2;
    cp = b0 & 0x0Fu;
    if (b0 == 0xE0) lo = 0xA0;
    if (b0 == 0xED) hi = 0x9F;
  } else if (b0 >= 0xF0 && b0 <= 0xF4) {
    need = 3;
    cp = b0 & 0x07u;
    if (b0 == 0xF0) lo = 0x90;
    if (b0 == 0xF4) hi = 0x8F;
  } else {
    ++pos;
    return kReplacementChar;
  }
  std::size_t i = pos + 1;
  for (std::size_t k = 0; k < need; ++k, ++i) {
    if (i >= text.size()) {
      pos = i;
      return kReplacementChar;
    }
    const std::uint8_t b = byte(i);
    if (b < lo || b > hi) {
      pos = i;
      return kReplacementChar;
    }
    lo = 0x80;
    hi = 0xBF;
    cp = (cp << 6) | (b & 0x3Fu);
  }
  pos = i;
  return cp;
}

/// Decodes UTF-8 into code points (appending to `out`), invalid sequences as U+FFFD.
inline void decode_utf8(std::string_view text, std::vector<char32_t>& out) {
  std::size_t pos = 0;
  while (pos < text.size()) out.push_back(decode_utf8_at(text, pos));
}

/// Whether `text` is well-formed UTF-8.
inline bool is_valid_utf8(std::string_view text) noexcept {
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t start = pos;
    if (decode_utf8_at(text, pos) == kReplacementChar &&
        text.substr(start, pos - start) != "\xEF\xBF\xBD") {
      return false;
    }
  }
  return true;
}

/// The number of UTF-8 bytes of `cp` (a Unicode scalar value).
constexpr std::size_t utf8_length(char32_t cp) noexcept {
  return cp < 0x80 ? 1 : cp < 0x800 ? 2 : cp < 0x10000 ? 3 : 4;
}

/// The last UTF-8 byte of `cp` (a Unicode scalar value).
constexpr std::uint8_t last_utf8_byte(char32_t cp) noexcept {
  return static_cast<std::uint8_t>(cp < 0x80 ? cp : 0x80 | (cp & 0x3F));
}

/// Writes the UTF-8 bytes of `cp` (a Unicode scalar value) into `buf`; returns how many.
inline std::size_t encode_utf8(char32_t cp, char* buf) noexcept {
  if (cp < 0x80) {
    buf[0] = static_cast<char>(cp);
    return 1;
  }
  if (cp < 0x800) {
    buf[0] = static_cast<char>(0xC0 | (cp >> 6));
    buf[1] = static_cast<char>(0x80 | (cp & 0x3F));
    return 2;
  }
  if (cp < 0x10000) {
    buf[0] = static_cast<char>(0xE0 | (cp >> 12));
    buf[1] = static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    buf[2] = static_cast<char>(0x80 | (cp & 0x3F));
    return 3;
  }
  buf[0] = static_cast<char>(0xF0 | (cp >> 18));
  buf[1] = static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
  buf[2] = static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
  buf[3] = static_cast<char>(0x80 | (cp & 0x3F));
  return 4;
}

/// Appends the UTF-8 bytes of `cp` to `out`.
inline void append_utf8(char32_t cp, std::string& out) {
  char buf[4];
  out.append(buf, encode_utf8(cp, buf));
}

}  // namespace lrft::tokenizer::detail
