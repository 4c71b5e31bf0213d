#pragma once
/// \file
/// parse_action_text: a completion written as NORA's action tokens (`<robot_action_k>`, text a
/// Qwen tokenizer decodes them to; LmMap::offset(151665) is the same tokens as LM ids) -> the
/// action-token ids k, the text form of to_action_ids' input (format_check.hpp).
///
/// What it accepts, byte by byte (no decoding: any bytes, invalid UTF-8 included):
///  - an action token is `<robot_action_` (lower case), one or more ASCII digits, `>`; the
///    digits are decimal k, leading zeros allowed (`<robot_action_007>` is 7), any number of
///    them. k above the largest TokenId (2^31 - 1) gives the id -1 (so the format check fails);
///  - whitespace (ASCII space, \t, \n, \r, \f, \v; no other, U+00A0 included) is ignored
///    anywhere outside a token: before, between and after tokens;
///  - every other byte is other text: a `<robot_action_` not closed as above (`<robot_action_12`
///    at the end, `<robot_action_ 1>`, `<robot_action_-1>`, `<robot_action_>`), a sign, any
///    non-ASCII byte. With `strict`, each run of other text (runs split by tokens only, not by
///    whitespace) gives one -1 at its place; without it other text is skipped.
///
/// So in strict mode the ids are the tokens and runs in text order, and the lenient ids are the
/// strict ones less the -1s of other text (an overflowing k's -1 stays). Empty or all-whitespace
/// text gives no id.

#include "lrft/core/types.hpp"

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string_view>

namespace lrft::reward {

/// What every action token starts with: `<robot_action_k>` is this, k in decimal, then `>`.
inline constexpr std::string_view action_token_prefix = "<robot_action_";

/// The action-token ids written in `text` as `<robot_action_k>` tokens, in order (see the file
/// comment): -1 for a k above the TokenId range and, with `strict`, for each run of other text.
[[nodiscard]] inline core::TokenIds parse_action_text(std::string_view text, bool strict) {
  constexpr std::int64_t max_id = std::numeric_limits<core::TokenId>::max();
  const auto is_space = [](char c) {
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
  };
  core::TokenIds out;
  std::size_t i = 0;
  bool junk = false;  // other text since the last token (one -1 per run of it)
  while (i < text.size()) {
    std::size_t next = i + 1;  // where the scan goes on when no token starts at i
    if (text[i] == '<' && text.compare(i, action_token_prefix.size(), action_token_prefix) == 0) {
      std::size_t j = i + action_token_prefix.size();
      const std::size_t digits_begin = j;
      std::int64_t k = 0;  // stops growing past max_id, so it never overflows
      for (; j < text.size() && text[j] >= '0' && text[j] <= '9'; ++j) {
        if (k <= max_id) k = k * 10 + (text[j] - '0');
      }
      if (j > digits_begin && j < text.size() && text[j] == '>') {
        out.push_back(k <= max_id ? static_cast<core::TokenId>(k) : -1);
        junk = false;
        i = j + 1;
        continue;
      }
      // Not a token: the prefix and its digits are other text, none of it whitespace, and no
      // token starts inside it.
      next = j;
    }
    if (!is_space(text[i])) {
      if (strict && !junk) out.push_back(-1);
      junk = true;
    }
    i = next;
  }
  return out;
}

}  // namespace lrft::reward
