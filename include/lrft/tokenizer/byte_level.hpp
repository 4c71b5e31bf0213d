#pragma once
/// \file
/// Hugging Face tokenizers' ByteLevel pre-tokenizer and decoder: the GPT-2 split regex over
/// Unicode classes, and GPT-2's bytes_to_unicode map between bytes and printable characters.
///
/// Reproduces tokenizers/src/pre_tokenizers/byte_level.rs (tokenizers 0.23): the text is split
/// by the regex
///     's|'t|'re|'ve|'m|'ll|'d| ?\p{L}+| ?\p{N}+| ?[^\s\p{L}\p{N}]+|\s+(?!\S)|\s+
/// (Oniguruma, leftmost-first alternation, Unicode 16.0 classes), every piece is mapped byte
/// by byte to printable characters, and the decoder maps them back.

#include "lrft/tokenizer/detail/unicode_tables.hpp"
#include "lrft/tokenizer/detail/utf8.hpp"

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::tokenizer {

/// Options of Hugging Face's ByteLevel pre-tokenizer / decoder.
struct ByteLevelOptions {
  bool add_prefix_space = false;  ///< Prepend a space when the text does not start with one.
  bool trim_offsets = true;       ///< Offsets only (ids unaffected); kept for tokenizer.json.
  bool use_regex = true;          ///< Split with the GPT-2 regex; false keeps the text whole.

  friend bool operator==(const ByteLevelOptions&, const ByteLevelOptions&) = default;
};

/// The class of a code point in the GPT-2 regex.
enum class CharClass : std::uint8_t {
  other = 0,   ///< Neither of the three below ([^\s\p{L}\p{N}]).
  letter = 1,  ///< \p{L}.
  number = 2,  ///< \p{N}.
  space = 3,   ///< \s (White_Space).
};

namespace detail {

/// GPT-2's bytes_to_unicode: printable bytes ('!'..'~', U+00A1..U+00AC, U+00AE..U+00FF) map to
/// themselves, the other 68 bytes in increasing order to U+0100, U+0101, ...
inline constexpr std::array<char32_t, 256> make_byte_to_char() {
  std::array<char32_t, 256> table{};
  char32_t next = 0x100;
  for (int b = 0; b < 256; ++b) {
    const bool printable = (b >= 0x21 && b <= 0x7E) || (b >= 0xA1 && b <= 0xAC) || (b >= 0xAE);
    table[static_cast<std::size_t>(b)] = printable ? static_cast<char32_t>(b) : next++;
  }
  return table;
}

/// The byte-level characters: byte -> printable character.
inline constexpr std::array<char32_t, 256> kByteToChar = make_byte_to_char();

/// The inverse map over U+0000..U+0143: character -> byte, or -1.
inline constexpr std::array<std::int16_t, 0x144> make_char_to_byte() {
  std::array<std::int16_t, 0x144> table{};
  for (auto& v : table) v = -1;
  for (int b = 0; b < 256; ++b)
    table[kByteToChar[static_cast<std::size_t>(b)]] = static_cast<std::int16_t>(b);
  return table;
}

/// Character -> byte over U+0000..U+0143 (-1: not a byte-level character).
inline constexpr std::array<std::int16_t, 0x144> kCharToByte = make_char_to_byte();

/// The size of the direct class table (the FAST alphabet lives below it).
inline constexpr char32_t kDirectClassLimit = 0x3000;

/// Classes of U+0000..U+2FFF, one byte each, built at compile time from kClassRanges.
inline constexpr std::array<std::uint8_t, kDirectClassLimit> make_direct_classes() {
  std::array<std::uint8_t, kDirectClassLimit> table{};
  for (const ClassRange& r : kClassRanges) {
    if (r.first >= kDirectClassLimit) break;
    const char32_t last = r.last < kDirectClassLimit ? r.last : kDirectClassLimit - 1;
    for (char32_t c = r.first; c <= last; ++c) table[c] = r.klass;
  }
  return table;
}

/// The direct class table.
inline constexpr std::array<std::uint8_t, kDirectClassLimit> kDirectClasses = make_direct_classes();

}  // namespace detail

/// GPT-2's bytes_to_unicode: the printable character standing for byte `b`.
[[nodiscard]] constexpr char32_t byte_to_char(std::uint8_t b) noexcept {
  return detail::kByteToChar[b];
}

/// The byte a byte-level character stands for, or nullopt when `c` is not one of the 256.
[[nodiscard]] constexpr std::optional<std::uint8_t> char_to_byte(char32_t c) noexcept {
  if (c >= detail::kCharToByte.size() || detail::kCharToByte[c] < 0) return std::nullopt;
  return static_cast<std::uint8_t>(detail::kCharToByte[c]);
}

/// The GPT-2 regex class of `c` (Unicode 16.0, as Hugging Face tokenizers' Oniguruma sees it);
/// surrogates and values above U+10FFFF are `other`.
[[nodiscard]] inline CharClass char_class(char32_t c) noexcept {
  if (c < detail::kDirectClassLimit) return static_cast<CharClass>(detail::kDirectClasses[c]);
  const auto* begin = std::begin(detail::kClassRanges);
  const auto* end = std::end(detail::kClassRanges);
  const auto* it = std::upper_bound(
      begin, end, c, [](char32_t v, const detail::ClassRange& r) { return v < r.first; });
  if (it == begin) return CharClass::other;
  --it;
  return c <= it->last ? static_cast<CharClass>(it->klass) : CharClass::other;
}

/// Splits code points with the GPT-2 regex, calling `piece(begin, end)` with the half-open
/// index range of every piece in order; the pieces tile [0, size). With `use_regex` false the
/// whole input is one piece (none when empty).
///
/// The regex is matched by hand: at each position the first alternative that matches wins;
/// `\s+(?!\S)` takes a whitespace run but its last character when a non-space follows (that
/// character then starts the next piece, e.g. " word"), and the whole run at the end.
template <typename OnPiece>
void split_gpt2(std::span<const char32_t> cps, bool use_regex, OnPiece&& piece) {
  const std::size_t n = cps.size();
  if (n == 0) return;
  if (!use_regex) {
    piece(std::size_t{0}, n);
    return;
  }
  const auto run_of = [&](std::size_t from, CharClass cls) {
    while (from < n && char_class(cps[from]) == cls) ++from;
    return from;
  };
  std::size_t i = 0;
  while (i < n) {
    const char32_t c = cps[i];
    std::size_t end = i + 1;
    if (c == U'\'' && i + 1 < n) {
      const char32_t c1 = cps[i + 1];
      const char32_t c2 = i + 2 < n ? cps[i + 2] : 0;
      if (c1 == U's' || c1 == U't' || c1 == U'm' || c1 == U'd') {
        piece(i, i + 2);
        i += 2;
        continue;
      }
      if ((c1 == U'r' && c2 == U'e') || (c1 == U'v' && c2 == U'e') || (c1 == U'l' && c2 == U'l')) {
        piece(i, i + 3);
        i += 3;
        continue;
      }
    }
    CharClass cls = char_class(c);
    if (c == U' ' && i + 1 < n) {
      const CharClass next = char_class(cps[i + 1]);
      if (next != CharClass::space) {
        end = run_of(i + 1, next);
        piece(i, end);
        i = end;
        continue;
      }
    }
    if (cls != CharClass::space) {
      end = run_of(i, cls);
    } else {
      const std::size_t run_end = run_of(i, CharClass::space);
      end = (run_end == n || run_end - i == 1) ? run_end : run_end - 1;
    }
    piece(i, end);
    i = end;
  }
}

/// Appends the byte-level characters of code points `cps` (their UTF-8 bytes, each mapped by
/// byte_to_char) to `out` as UTF-8.
inline void append_byte_level(std::span<const char32_t> cps, std::string& out) {
  char buf[4];
  for (char32_t cp : cps) {
    const std::size_t len = detail::encode_utf8(cp, buf);
    for (std::size_t k = 0; k < len; ++k) {
      detail::append_utf8(byte_to_char(static_cast<std::uint8_t>(buf[k])), out);
    }
  }
}

/// Runs the ByteLevel pre-tokenizer on UTF-8 text and returns its pieces in byte-level
/// characters, as Hugging Face's PreTokenizer.pre_tokenize_str gives them (invalid UTF-8 is
/// read as U+FFFD, as JavaScript and Python strings reaching Hugging Face would be).
[[nodiscard]] inline std::vector<std::string> pre_tokenize(std::string_view utf8_text,
                                                           const ByteLevelOptions& options = {}) {
  std::vector<char32_t> cps;
  if (options.add_prefix_space && !utf8_text.empty() && utf8_text.front() != ' ')
    cps.push_back(U' ');
  detail::decode_utf8(utf8_text, cps);
  std::vector<std::string> pieces;
  split_gpt2(cps, options.use_regex, [&](std::size_t begin, std::size_t end) {
    pieces.emplace_back();
    append_byte_level(std::span<const char32_t>(cps).subspan(begin, end - begin), pieces.back());
  });
  return pieces;
}

/// The ByteLevel decoder for one token: appends the bytes its characters stand for to `bytes`;
/// a token with any character outside the 256 byte-level characters contributes its own UTF-8
/// bytes instead (as decode_chain in byte_level.rs does).
inline void append_byte_level_decoded(std::string_view token, std::string& bytes) {
  const std::size_t start = bytes.size();
  std::size_t pos = 0;
  while (pos < token.size()) {
    const auto b = char_to_byte(detail::decode_utf8_at(token, pos));
    if (!b) {
      bytes.resize(start);
      bytes.append(token);
      return;
    }
    bytes.push_back(static_cast<char>(*b));
  }
}

}  // namespace lrft::tokenizer
