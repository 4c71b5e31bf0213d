// Fuzz target: NORA's `<robot_action_k>` completion text (reward::parse_action_text), strict and
// lenient.
//
// The first byte picks how the rest is read (even: as text, odd: as a recipe). As text, it must
// give:
//  - ids that are -1 or in [0, TokenId max] (k >= 0 of a token, -1 otherwise);
//  - lenient ids equal to the strict ones less some -1s (those of other text), and no two of
//    those dropped -1s side by side in the strict ids (a token separates two runs: at most one
//    more dropped -1 than kept ones between two ids k >= 0);
//  - at most one lenient id per `<robot_action_` in the text, and so at most 2 n + 1 strict ids;
//  - the same ids again from its ids written back as text (k as `<robot_action_k>`, -1 as an
//    overflowing token), in both modes;
//  - with a token right before and right after it, and whitespace around those, its ids with
//    the tokens' k added there.
// As a recipe (each step a byte: a token with a 32-bit k, a small k with leading zeros or a long
// digit string, whitespace, other text without `<` or whitespace, a cut-off or malformed token),
// the text it builds must parse to exactly the ids the recipe says: k for each token (-1 above
// the id range), in strict mode one -1 for each run of other text between tokens.

#include "fuzz_target.hpp"

#include <lrft/core/types.hpp>
#include <lrft/reward/action_text.hpp>

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <utility>

namespace action_text_fuzzer_detail {

namespace core = lrft::core;
using lrft::reward::action_token_prefix;
using lrft::reward::parse_action_text;

constexpr std::int64_t kMaxId = std::numeric_limits<core::TokenId>::max();
constexpr std::string_view kOverflow = "<robot_action_2147483648>";
constexpr std::string_view kSpaces = " \t\n\r\f\v";

std::string token(std::int64_t k) {
  return std::string(action_token_prefix) + std::to_string(k) + ">";
}

// The ids written back as text: the canonical token of each, -1 as an overflowing one.
std::string written_back(const core::TokenIds& ids, std::string_view separator) {
  std::string text;
  for (const core::TokenId id : ids) {
    text += id < 0 ? std::string(kOverflow) : token(id);
    text += separator;
  }
  return text;
}

std::size_t prefix_count(std::string_view text) {
  std::size_t n = 0;
  for (std::size_t at = text.find(action_token_prefix); at != std::string_view::npos;
       at = text.find(action_token_prefix, at + 1))
    ++n;
  return n;
}

// The invariants that hold for any text.
void check_any_text(std::string_view text) {
  const core::TokenIds strict = parse_action_text(text, true);
  const core::TokenIds lenient = parse_action_text(text, false);
  for (const core::TokenId id : strict) LRFT_FUZZ_CHECK(id >= -1);

  // Split at the ids other than -1: lenient's are strict's. Between two of them (and before the
  // first, after the last) strict's m -1s are lenient's c (overflows) and m - c runs of other
  // text, which need an overflow between any two: c <= m and m - c <= c + 1.
  std::size_t s = 0;
  std::size_t l = 0;
  for (;;) {
    std::size_t m = 0;
    std::size_t c = 0;
    for (; s < strict.size() && strict[s] == -1; ++s) ++m;
    for (; l < lenient.size() && lenient[l] == -1; ++l) ++c;
    LRFT_FUZZ_CHECK(c <= m && m - c <= c + 1);
    if (s == strict.size() || l == lenient.size()) break;
    LRFT_FUZZ_CHECK(strict[s] == lenient[l]);
    ++s;
    ++l;
  }
  LRFT_FUZZ_CHECK(s == strict.size() && l == lenient.size());

  const std::size_t prefixes = prefix_count(text);
  LRFT_FUZZ_CHECK(lenient.size() <= prefixes);
  LRFT_FUZZ_CHECK(strict.size() <= 2 * prefixes + 1);

  for (const auto& [ids, separator] : {std::pair(&strict, ""), std::pair(&lenient, " \n")}) {
    const std::string again = written_back(*ids, separator);
    LRFT_FUZZ_CHECK(parse_action_text(again, true) == *ids);
    LRFT_FUZZ_CHECK(parse_action_text(again, false) == *ids);
  }

  // A token right before and right after the text adds its k there, whitespace outside changes
  // nothing.
  const std::string wrapped = " \r\n" + token(kMaxId) + std::string(text) + token(0) + "\t\v ";
  for (const auto& [ids, strict_mode] : {std::pair(&strict, true), std::pair(&lenient, false)}) {
    core::TokenIds expected{static_cast<core::TokenId>(kMaxId)};
    expected.insert(expected.end(), ids->begin(), ids->end());
    expected.push_back(0);
    LRFT_FUZZ_CHECK(parse_action_text(wrapped, strict_mode) == expected);
  }
}

// The text a recipe builds, and the ids it must parse to.
struct Built {
  std::string text;
  core::TokenIds strict, lenient;
  bool in_other_text = false;  // strict: the last item was other text
  bool cut_open = false;       // the text ends in a cut-off token that other text could close

  void add_token(std::string_view digits) {
    text += action_token_prefix;
    text += digits;
    text += '>';
    // The value of the digits, leading zeros dropped; more than ten significant ones overflow.
    const std::size_t first = std::min(digits.find_first_not_of('0'), digits.size());
    std::int64_t k = 0;
    if (digits.size() - first > 10) {
      k = kMaxId + 1;
    } else {
      for (std::size_t i = first; i < digits.size(); ++i) k = k * 10 + (digits[i] - '0');
    }
    const core::TokenId id = k <= kMaxId ? static_cast<core::TokenId>(k) : -1;
    strict.push_back(id);
    lenient.push_back(id);
    in_other_text = false;
    cut_open = false;
  }
  void add_other(std::string_view other) {
    if (cut_open) text += ' ';
    text += other;
    if (!in_other_text) strict.push_back(-1);
    in_other_text = true;
    cut_open = false;
  }
  void add_space(std::string_view space) {
    text += space;
    cut_open = false;
  }
};

void check_recipe(const std::uint8_t* data, std::size_t size) {
  std::size_t at = 0;
  const auto next = [&]() -> std::uint8_t { return at < size ? data[at++] : 0; };
  Built b;
  while (at < size) {
    const std::uint8_t step = next();
    const std::size_t n = step >> 3;  // 0 to 31
    switch (step % 6) {
      case 0: {  // any 32-bit k, the upper half above the id range
        std::uint32_t k = 0;
        for (int i = 0; i < 4; ++i) k = (k << 8) | next();
        b.add_token(std::to_string(k));
        break;
      }
      case 1:  // a small k with n % 4 leading zeros
        b.add_token(std::string(n % 4, '0') + std::to_string(next()));
        break;
      case 2: {  // 1 to 32 digits
        std::string digits;
        for (std::size_t i = 0; i <= n; ++i) digits += static_cast<char>('0' + next() % 10);
        b.add_token(digits);
        break;
      }
      case 3: {
        std::string space;
        for (std::size_t i = 0; i <= n % 4; ++i) space += kSpaces[next() % kSpaces.size()];
        b.add_space(space);
        break;
      }
      case 4: {  // other text: any bytes but `<` and whitespace
        std::string other;
        for (std::size_t i = 0; i <= n % 8; ++i) {
          const auto c = static_cast<char>(next());
          other += c == '<' || kSpaces.find(c) != std::string_view::npos ? 'x' : c;
        }
        b.add_other(other);
        break;
      }
      default: {  // a cut-off or malformed token: other text
        static constexpr std::array<std::string_view, 6> broken = {
            "<robot_action_",    "<robot_action_>",  "<robot_action_ 1>",
            "<robot_action_-1>", "<ROBOT_ACTION_1>", "<robot_action_1x>"};
        if (n % 2 == 0) {
          b.add_other(broken[(n / 2) % broken.size()]);
        } else {  // a prefix of a token, cut before its `>`
          const std::string whole = token(next());
          b.add_other(std::string_view(whole).substr(0, 1 + next() % (whole.size() - 1)));
        }
        b.cut_open = true;
        break;
      }
    }
  }
  LRFT_FUZZ_CHECK(parse_action_text(b.text, true) == b.strict);
  LRFT_FUZZ_CHECK(parse_action_text(b.text, false) == b.lenient);
}

}  // namespace action_text_fuzzer_detail

LRFT_FUZZ_TARGET(action_text_fuzzer) {
  using namespace action_text_fuzzer_detail;
  if (size == 0) return 0;
  if (data[0] % 2 == 0) {
    check_any_text(lrft::fuzz::as_text(data + 1, size - 1));
  } else {
    check_recipe(data + 1, size - 1);
  }
  return 0;
}
