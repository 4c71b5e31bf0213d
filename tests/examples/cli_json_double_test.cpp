// The doubles of the `lrft` replies (cli/json_double.hpp): the text reads back to the same
// double, its digits are the shortest and closest (those of libstdc++'s std::to_chars, a Ryu,
// an implementation of its own), laid out as nlohmann::json::dump lays out its numbers, and
// equal to dump's text wherever dump's digits (Grisu2) are the same.
#include "cli/json_double.hpp"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace lrft::cli {
namespace {

/// What write() writes, from a heap block of exactly the room it may use (AddressSanitizer's
/// check that it writes nothing past it).
std::string text_of(double v) {
  std::vector<char> buffer(json_double::kBufferChars);
  return std::string(buffer.data(), json_double::write(buffer.data(), v));
}

/// A decimal's digits without leading or trailing zeros and the exponent of its first digit
/// (1.25e3 -> "125", 3), from any of the layouts: "-0.00125", "1250.0", "1.25e+03".
struct Decimal {
  std::string digits;
  int exponent = 0;
  bool operator==(const Decimal&) const = default;
};

Decimal decimal_of(std::string_view text) {
  if (!text.empty() && text[0] == '-') text.remove_prefix(1);
  Decimal d;
  int point = -1;
  std::size_t i = 0;
  for (; i < text.size() && text[i] != 'e'; ++i) {
    if (text[i] == '.') {
      point = static_cast<int>(d.digits.size());
    } else {
      d.digits += text[i];
    }
  }
  if (point < 0) point = static_cast<int>(d.digits.size());
  int exponent = 0;
  if (i < text.size()) {
    const char* p = text.data() + i + 1;
    if (*p == '+') ++p;
    EXPECT_EQ(std::from_chars(p, text.data() + text.size(), exponent).ec, std::errc()) << text;
  }
  const std::size_t lead = d.digits.find_first_not_of('0');
  if (lead == std::string::npos) return {"", 0};
  d.digits.erase(0, lead);
  point -= static_cast<int>(lead);
  d.digits.erase(d.digits.find_last_not_of('0') + 1);
  d.exponent = point - 1 + exponent;
  return d;
}

/// Doubles of every kind: the edges of each layout, subnormals, the extremes, integers, powers
/// of ten and their neighbours, decoded-trajectory-like values, random bit patterns.
std::vector<double> sample_doubles(std::size_t random_count) {
  std::vector<double> values = {0.0,
                                1.0,
                                0.5,
                                0.1,
                                100.0,
                                123.456,
                                1e-5,
                                1e-4,
                                9.999999999999999e-5,
                                0.001,
                                1e14,
                                123456789012345.0,
                                999999999999999.9,
                                1e15,
                                1234567890123456.0,
                                1e16,
                                9007199254740992.0,
                                1e21,
                                1e22,
                                1e23,
                                1e100,
                                1e-100,
                                5e-324,
                                2.2250738585072009e-308,
                                std::numeric_limits<double>::min(),
                                std::numeric_limits<double>::max(),
                                std::numeric_limits<double>::epsilon()};
  for (int e = -325; e <= 308; ++e) {
    const double p = std::pow(10.0, e);
    values.insert(values.end(),
                  {p, std::nextafter(p, 0.0),
                   std::nextafter(p, std::numeric_limits<double>::infinity()), 3 * p});
  }
  for (int e = -1074; e <= 1023; ++e) values.push_back(std::ldexp(1.0, e));
  std::mt19937_64 rng(20261221);
  std::normal_distribution<double> action(0.0, 0.3);
  for (std::size_t i = 0; i < random_count; ++i) {
    values.push_back(std::bit_cast<double>(rng()));  // every exponent, NaNs left out below
    values.push_back(action(rng));
    values.push_back(static_cast<double>(rng() >> (rng() % 64)));
    values.push_back(static_cast<double>(rng() % 100000) / 1024.0);
  }
  std::vector<double> finite;
  for (const double v : values) {
    if (!std::isfinite(v)) continue;
    finite.push_back(v);
    finite.push_back(-v);
  }
  return finite;
}

TEST(CliJsonDouble, EveryDoubleReadsBackWithTheShortestClosestDigits) {
  std::size_t shorter_than_dump = 0;
  std::size_t closer_than_dump = 0;
  for (const double v : sample_doubles(250000)) {
    const std::string text = text_of(v);
    ASSERT_LE(text.size(), static_cast<std::size_t>(json_double::kMaxChars));
    double back = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), back);
    ASSERT_EQ(ec, std::errc()) << text;
    ASSERT_EQ(end, text.data() + text.size()) << text;
    ASSERT_EQ(std::bit_cast<std::uint64_t>(back), std::bit_cast<std::uint64_t>(v)) << text;

    // The digits: std::to_chars in scientific form gives the shortest digits that read back,
    // the closest to v of those (ties to even).
    char ryu[64];
    const auto shortest = std::to_chars(ryu, ryu + sizeof ryu, v, std::chars_format::scientific);
    ASSERT_EQ(decimal_of(text), decimal_of(std::string_view(ryu, shortest.ptr))) << text;

    // The layout: dump's wherever dump has the same digits; where it has others, more of them
    // or as many but farther from v.
    const std::string dumped = nlohmann::json(v).dump();
    const Decimal ours = decimal_of(text), theirs = decimal_of(dumped);
    if (ours == theirs) {
      ASSERT_EQ(text, dumped);
    } else if (theirs.digits.size() > ours.digits.size()) {
      ++shorter_than_dump;
    } else {
      ASSERT_EQ(theirs.digits.size(), ours.digits.size()) << text << " " << dumped;
      ++closer_than_dump;
    }
    ASSERT_TRUE(nlohmann::json::parse(text).is_number_float()) << text;  // "1.0", never "1"
  }
  // The sample reaches the doubles where Grisu2 is not the shortest or not the closest.
  EXPECT_GT(shorter_than_dump, 0U);
  EXPECT_GT(closer_than_dump, 0U);
}

TEST(CliJsonDouble, LaysOutNumbersAsDumpDoes) {
  EXPECT_EQ(text_of(0.0), "0.0");
  EXPECT_EQ(text_of(-0.0), "-0.0");
  EXPECT_EQ(text_of(1.0), "1.0");
  EXPECT_EQ(text_of(-2.5), "-2.5");
  EXPECT_EQ(text_of(0.0001), "0.0001");
  EXPECT_EQ(text_of(0.00012), "0.00012");
  EXPECT_EQ(text_of(1e-5), "1e-05");
  EXPECT_EQ(text_of(-1.5e-7), "-1.5e-07");
  EXPECT_EQ(text_of(5e-324), "5e-324");
  EXPECT_EQ(text_of(1e14), "100000000000000.0");
  EXPECT_EQ(text_of(123456789012345.6), "123456789012345.6");
  EXPECT_EQ(text_of(1e15), "1e+15");
  EXPECT_EQ(text_of(1.5e16), "1.5e+16");
  EXPECT_EQ(text_of(1e100), "1e+100");
  EXPECT_EQ(text_of(std::numeric_limits<double>::max()), "1.7976931348623157e+308");
  EXPECT_EQ(text_of(-std::numeric_limits<double>::min()), "-2.2250738585072014e-308");
  // The longest layouts fit kMaxChars.
  EXPECT_EQ(text_of(-1.2345678901234568e-300).size(), 24U);
  EXPECT_EQ(text_of(-0.00012345678901234567).size(), 23U);
}

}  // namespace
}  // namespace lrft::cli
