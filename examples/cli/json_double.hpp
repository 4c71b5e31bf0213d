#pragma once
// A double as the `lrft` subcommands print it in JSON: the fewest decimal digits that read back
// to the same double (the shortest round trip, and of those the closest to the double, as
// Dragonbox finds them: fmt's dragonbox::to_decimal), laid out as nlohmann::json::dump lays out
// its numbers ("1.0", "0.001", "1e-05", "1.5e+16", "-0.0"). dump's own digits (Grisu2) are the
// same but for about one action value in 1,700, where they have a digit more than needed (and
// some doubles, where they have as many but not the closest); both read back to the same
// double. A decoded chunk's reply is mostly its doubles, and this writes one in 29 ns where
// dump's formatter takes 59 (Zen 5, -O2).

#ifndef FMT_HEADER_ONLY
#define FMT_HEADER_ONLY  // fmt's functions inline: the programs link no libfmt
#endif
#include <fmt/format.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>

namespace lrft::cli::json_double {

/// The most characters write() writes: a sign, 17 digits, a point and "e-308" (24), or a sign,
/// "0.000" and 17 digits (23).
inline constexpr int kMaxChars = 24;
/// The room write() needs after where it starts: it copies digits in blocks past the text's end.
inline constexpr int kBufferChars = 48;

namespace detail {

/// "00" to "99", two characters each.
inline constexpr std::array<char, 200> kDigitPairs = [] {
  std::array<char, 200> pairs{};
  for (int i = 0; i < 100; ++i) {
    pairs[static_cast<std::size_t>(2 * i)] = static_cast<char>('0' + i / 10);
    pairs[static_cast<std::size_t>(2 * i + 1)] = static_cast<char>('0' + i % 10);
  }
  return pairs;
}();

/// 10^0 to 10^19.
inline constexpr std::array<std::uint64_t, 20> kPowersOfTen = [] {
  std::array<std::uint64_t, 20> powers{};
  std::uint64_t p = 1;
  for (auto& power : powers) {
    power = p;
    p *= 10;
  }
  return powers;
}();

/// The number of decimal digits of `v` > 0.
inline int digit_count(std::uint64_t v) {
  // bit_width * log10(2) (1233 / 4096) is the count or one less.
  const int guess = (static_cast<int>(std::bit_width(v | 1)) * 1233) >> 12;
  return guess + 1 - static_cast<int>(v < kPowersOfTen[static_cast<std::size_t>(guess)]);
}

/// Writes `v` (< 10^8) as eight digits, leading zeros included, to [out, out + 8): two pairs
/// of pairs, so that no digit waits for more than two divisions.
inline void write_eight_digits(char* out, std::uint32_t v) {
  const std::uint32_t high = v / 10000, low = v % 10000;
  std::memcpy(out, &kDigitPairs[2 * (high / 100)], 2);
  std::memcpy(out + 2, &kDigitPairs[2 * (high % 100)], 2);
  std::memcpy(out + 4, &kDigitPairs[2 * (low / 100)], 2);
  std::memcpy(out + 6, &kDigitPairs[2 * (low % 100)], 2);
}

/// Writes `v` (< 10^24) as 24 digits, leading zeros included, to [out, out + 24); its
/// digit_count(v) digits are the last.
inline void write_24_digits(char* out, std::uint64_t v) {
  constexpr std::uint64_t kEight = 100000000;
  write_eight_digits(out, static_cast<std::uint32_t>(v / kEight / kEight));
  write_eight_digits(out + 8, static_cast<std::uint32_t>(v / kEight % kEight));
  write_eight_digits(out + 16, static_cast<std::uint32_t>(v % kEight));
}

}  // namespace detail

/// Writes a finite double's text to `first` and returns its end (no terminating zero): at most
/// kMaxChars characters, but the writes run on past them with the text's digits copied in
/// fixed blocks, so [first, first + kBufferChars) must be writable. A value that is not finite
/// is the caller's: JSON has no text for it.
inline char* write(char* first, double value) {
  *first = '-';
  first += std::signbit(value) ? 1 : 0;
  value = std::fabs(value);
  if (value == 0) {
    std::memcpy(first, "0.0", 3);
    return first + 3;
  }
  const auto decimal = fmt::detail::dragonbox::to_decimal(value);  // significand x 10^exponent
  // The k digits end at padded[24]; zeros after them, so that 24 bytes copied from any digit
  // stay in the array.
  std::array<char, 48> padded;
  detail::write_24_digits(padded.data(), decimal.significand);  // < 10^17: 17 digits at most
  std::memset(padded.data() + 24, '0', 24);
  const int k = detail::digit_count(decimal.significand);
  const char* digits = padded.data() + 24 - k;
  // nlohmann's layout: n is where the point falls after the first digit; fixed point for
  // 10^-4 <= value < 10^15, else a digit, the rest after a point and the exponent.
  constexpr int kMinExp = -4, kMaxExp = 15;
  const int n = k + decimal.exponent;
  if (k <= n && n <= kMaxExp) {  // digits, zeros, ".0"
    std::memcpy(first, digits, 24);
    std::memset(first + k, '0', 16);  // n - k < 16 of them
    std::memcpy(first + n, ".0", 2);
    return first + n + 2;
  }
  if (0 < n && n <= kMaxExp) {  // dig.its (n < k)
    std::memcpy(first, digits, 16);
    first[n] = '.';
    std::memcpy(first + n + 1, digits + n, 24);
    return first + k + 1;
  }
  if (kMinExp < n && n <= 0) {  // 0.[000]digits
    std::memcpy(first, "0.000", 5);
    std::memcpy(first + 2 - n, digits, 24);
    return first + 2 - n + k;
  }
  // d[.igits]e+XX, the exponent of at least two digits
  first[0] = digits[0];
  first[1] = '.';
  std::memcpy(first + 2, digits + 1, 24);
  char* p = first + (k > 1 ? k + 1 : 1);
  *p++ = 'e';
  int e = n - 1;
  *p++ = e < 0 ? '-' : '+';
  if (e < 0) e = -e;
  if (e >= 100) {
    *p++ = static_cast<char>('0' + e / 100);
    e %= 100;
  }
  std::memcpy(p, &detail::kDigitPairs[static_cast<std::size_t>(2 * e)], 2);
  return p + 2;
}

}  // namespace lrft::cli::json_double
