// core::detail::JsonCursor, the fast paths' reader of JSON text: it reads a string exactly when
// nlohmann::json does and to the same bytes (escapes, surrogate pairs, UTF-8 checked as
// nlohmann's lexer checks it), and skips any value to its end. (Its numbers are tested through
// the command line's fast path, tests/examples/cli_json_fast_test.cpp.)
#include <lrft/core/detail/json_cursor.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstdio>
#include <iterator>
#include <optional>
#include <random>
#include <string>
#include <vector>

namespace {

using lrft::core::detail::JsonCursor;
using nlohmann::json;

// The bytes nlohmann::json reads from `text` when it is one string, or nullopt.
std::optional<std::string> nlohmann_string(const std::string& text) {
  const json value = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (value.is_discarded() || !value.is_string()) return std::nullopt;
  return value.get<std::string>();
}

// The bytes JsonCursor::string reads from `text` when it is one string and nothing after it.
std::optional<std::string> cursor_string(const std::string& text) {
  JsonCursor c(text);
  std::string out = "left over";
  if (!c.string(out) || !c.at_end()) return std::nullopt;
  return out;
}

// A piece of a string's body: plain text, an escape (good or bad), a \u escape of any value
// (surrogates and cut-off ones included), a code point's UTF-8, an ill-formed byte sequence or
// a random byte.
std::string random_piece(std::mt19937& rng) {
  static const char* const kEscapes[] = {"\\\"", "\\\\", "\\/", "\\b", "\\f", "\\n", "\\r",
                                         "\\t",  "\\x",  "\\",  "\\U", "\\0", "\\a"};
  static const char* const kIllFormed[] = {"\xC0\x80",
                                           "\xC1\xBF",
                                           "\xE0\x80\x80",
                                           "\xE0\x9F\xBF",
                                           "\xED\xA0\x80",
                                           "\xED\xBF\xBF",
                                           "\xF0\x80\x80\x80",
                                           "\xF0\x8F\xBF",
                                           "\xF4\x90\x80\x80",
                                           "\xF5\x80\x80\x80",
                                           "\xFF",
                                           "\x80",
                                           "\xC3",
                                           "\xE2\x82",
                                           "\xF0\x9F\x98"};
  std::uniform_int_distribution<int> kind(0, 7);
  switch (kind(rng)) {
    case 0: {
      std::string s;
      for (int i = std::uniform_int_distribution<int>(1, 4)(rng); i > 0; --i)
        s += static_cast<char>(std::uniform_int_distribution<int>(0x20, 0x7F)(rng));
      return s;
    }
    case 1:
      return kEscapes[std::uniform_int_distribution<std::size_t>(0, std::size(kEscapes) - 1)(rng)];
    case 2: {
      // a \u escape, a surrogate half a third of the time
      std::uint32_t v = std::uniform_int_distribution<std::uint32_t>(0, 0xFFFF)(rng);
      if (rng() % 3 == 0) v = 0xD800 + v % 0x800;
      char buf[8];
      std::snprintf(buf, sizeof buf, rng() % 2 ? "\\u%04x" : "\\u%04X", v);
      std::string s = buf;
      if (rng() % 7 == 0) s[2 + rng() % 4] = 'z';   // not a hex digit
      if (rng() % 5 == 0) s.resize(2 + rng() % 4);  // cut off
      return s;
    }
    case 3: {
      std::uint32_t cp = std::uniform_int_distribution<std::uint32_t>(0x80, 0x10FFFF)(rng);
      if (rng() % 2) cp = 0x80 + cp % 0x780;
      if (cp >= 0xD800 && cp <= 0xDFFF) cp -= 0x800;
      std::string s;
      if (cp < 0x800) {
        s += static_cast<char>(0xC0 | (cp >> 6));
      } else if (cp < 0x10000) {
        s += static_cast<char>(0xE0 | (cp >> 12));
        s += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      } else {
        s += static_cast<char>(0xF0 | (cp >> 18));
        s += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
        s += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      }
      s += static_cast<char>(0x80 | (cp & 0x3F));
      return s;
    }
    case 4:
      return kIllFormed[std::uniform_int_distribution<std::size_t>(0,
                                                                   std::size(kIllFormed) - 1)(rng)];
    case 5:
      return std::string(1, static_cast<char>(std::uniform_int_distribution<int>(0, 255)(rng)));
    default:
      return "\\u" + std::string(rng() % 2 ? "d83d\\ude00" : "00e9");  // a pair, a plain one
  }
}

TEST(JsonCursor, StringsReadAsNlohmannReadsThem) {
  const std::vector<std::pair<std::string, std::string>> accepted = {
      {R"("")", ""},
      {R"("abc")", "abc"},
      {R"("a\"b\\c\/d")", "a\"b\\c/d"},
      {R"("\b\f\n\r\t")", "\b\f\n\r\t"},
      {R"("\u0000")", std::string(1, '\0')},
      {R"("\u00e9\u00C9")", "\xC3\xA9\xC3\x89"},
      {R"("\u20AC")", "\xE2\x82\xAC"},
      {R"("\ud83d\ude00")", "\xF0\x9F\x98\x80"},
      {"\"\xC3\xA9\xE2\x82\xAC\xF0\x9F\x98\x80\xF4\x8F\xBF\xBF\x7F\"",
       "\xC3\xA9\xE2\x82\xAC\xF0\x9F\x98\x80\xF4\x8F\xBF\xBF\x7F"},
      {"  \"x\"  ", "x"},
  };
  for (const auto& [text, bytes] : accepted) {
    EXPECT_EQ(nlohmann_string(text), bytes) << text;
    EXPECT_EQ(cursor_string(text), bytes) << text;
  }
  const char* refused[] = {R"("abc)",
                           R"("\x")",
                           R"("\u12")",
                           R"("\u12g4")",
                           R"("\ud800")",
                           R"("\udc00")",
                           R"("\ud800\u0041")",
                           R"("\ud800x")",
                           "\"\x01\"",
                           "\"\n\"",
                           "\"\xC0\x80\"",
                           "\"\xED\xA0\x80\"",
                           "\"\xF4\x90\x80\x80\"",
                           "\"\xFF\"",
                           "\"\xC3\"",
                           "abc"};
  for (const std::string text : refused) {
    EXPECT_EQ(nlohmann_string(text), std::nullopt) << text;
    EXPECT_EQ(cursor_string(text), std::nullopt) << text;
  }
}

TEST(JsonCursor, RandomStringsReadExactlyWhenNlohmannReadsThemToTheSameBytes) {
  std::mt19937 rng(20261222);
  int accepted = 0;
  constexpr int kCases = 200000;
  for (int i = 0; i < kCases; ++i) {
    std::string text = "\"";
    for (int k = std::uniform_int_distribution<int>(0, 6)(rng); k > 0; --k)
      text += random_piece(rng);
    text += '"';
    const auto expected = nlohmann_string(text);
    ASSERT_EQ(cursor_string(text), expected) << json(text).dump();
    accepted += expected.has_value();
  }
  // Both kinds are there in number: the check is not of refusals alone.
  EXPECT_GT(accepted, kCases / 10);
  EXPECT_LT(accepted, kCases * 9 / 10);
}

// A random JSON value: nested objects and arrays of strings (with escapes), numbers, literals.
json random_value(std::mt19937& rng, int depth) {
  switch (std::uniform_int_distribution<int>(0, depth > 3 ? 3 : 5)(rng)) {
    case 0:
      return std::uniform_int_distribution<int>(-1000, 1000)(rng) * 0.25;
    case 1: {
      static const char* const kParts[] = {"a", "\"", "\\", "/", "{",  "}",    "[",
                                           "]", ",",  ":",  " ", "\n", "\x01", "\xC3\xA9"};
      std::string s;
      for (int k = std::uniform_int_distribution<int>(0, 5)(rng); k > 0; --k)
        s += kParts[rng() % std::size(kParts)];
      return s;
    }
    case 2:
      return rng() % 2 == 0;
    case 3:
      return nullptr;
    case 4: {
      json a = json::array();
      for (int k = std::uniform_int_distribution<int>(0, 4)(rng); k > 0; --k)
        a.push_back(random_value(rng, depth + 1));
      return a;
    }
    default: {
      json o = json::object();
      for (int k = std::uniform_int_distribution<int>(0, 4)(rng); k > 0; --k)
        o["k]}\"" + std::to_string(k)] = random_value(rng, depth + 1);
      return o;
    }
  }
}

TEST(JsonCursor, SkipValueEndsWhereTheValueEnds) {
  std::mt19937 rng(7);
  for (int i = 0; i < 20000; ++i) {
    const json value = random_value(rng, 0);
    const std::string dumped =
        value.dump(static_cast<int>(rng() % 3) - 1, ' ', /*ensure_ascii=*/rng() % 2 == 0);
    const std::string text = " \n" + dumped + " ,]}";
    JsonCursor c(text);
    ASSERT_TRUE(c.skip_value()) << text;
    ASSERT_EQ(c.position(), text.data() + 2 + dumped.size()) << text;
    ASSERT_TRUE(c.eat(','));
  }
  for (const std::string cut : {"", " ", "\"abc", "[1, [2]", "{\"a\": \"]\"", "\"\\"}) {
    JsonCursor c(cut);
    EXPECT_FALSE(c.skip_value()) << cut;
  }
}

}  // namespace
