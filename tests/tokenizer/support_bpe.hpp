#pragma once
// Test support for the byte-level BPE tests: FAST-like random strings, small helpers and the
// merge rule written the slow and obvious way.

#include <lrft/core/types.hpp>
#include <lrft/tokenizer/bpe.hpp>
#include <lrft/tokenizer/detail/utf8.hpp>

#include <cstddef>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

namespace lrft::testing_support {

/// A Node script that trains a byte-level BPE tokenizer with Hugging Face's default trainer
/// (BpeTrainer defaults) on one file, one sequence a line. Its input, on standard input:
/// {"corpus": file, "out": tokenizer.json to write, "add_prefix_space": bool, "use_regex": bool}.
inline constexpr const char* kHfTrainBpeJs = R"JS(
const { Tokenizer } = require("tokenizers");
const input = JSON.parse(require("fs").readFileSync(0, "utf8"));
const bl = { type: "ByteLevel", add_prefix_space: input.add_prefix_space, trim_offsets: true, use_regex: input.use_regex };
const tok = Tokenizer.fromString(JSON.stringify({
  version: "1.0", truncation: null, padding: null, added_tokens: [], normalizer: null,
  pre_tokenizer: bl, post_processor: null, decoder: bl,
  model: { type: "BPE", dropout: null, unk_token: null, continuing_subword_prefix: null,
           end_of_word_suffix: null, fuse_unk: false, byte_fallback: false, ignore_merges: false,
           vocab: {}, merges: [] } }));
tok.train([input.corpus]);
tok.save(input.out, false);
)JS";

/// UTF-8 of one code point.
inline std::string utf8(char32_t cp) {
  std::string s;
  tokenizer::detail::append_utf8(cp, s);
  return s;
}

/// A FAST-like text: `length` code points around `center` (the shifted zero coefficient),
/// mostly small offsets (DCT coefficients cluster near 0), sometimes far ones in [0, span).
inline std::string fast_like_text(std::mt19937& rng, int length, int center, int span) {
  std::geometric_distribution<int> small(0.35);
  std::uniform_int_distribution<int> coin(0, 99);
  std::uniform_int_distribution<int> far(0, span - 1);
  std::string text;
  for (int i = 0; i < length; ++i) {
    int cp = 0;
    const int roll = coin(rng);
    if (roll < 85) {
      const int magnitude = small(rng);
      cp = center + (coin(rng) < 50 ? magnitude : -magnitude);
    } else {
      cp = far(rng);
    }
    if (cp < 0) cp = 0;
    text += utf8(static_cast<char32_t>(cp));
  }
  return text;
}

/// A random text over a mixed alphabet: ASCII letters, digits, punctuation, apostrophes and
/// whitespace of several kinds, Latin-1, and code points up to `max_cp` (no surrogates).
inline std::string mixed_text(std::mt19937& rng, int length, char32_t max_cp) {
  static const char32_t kSpecial[] = {U' ', U' ', U' ', U'\n',  U'\t',  U'\r', U'\'', U's', U't',
                                      U'l', U'e', U'r', U'v',   U'm',   U'd',  U'0',  U'7', U'!',
                                      U'.', 0xA0, 0x85, 0x2028, 0x3000, 0x1C,  0x0B,  0x0C};
  std::uniform_int_distribution<int> coin(0, 99);
  std::uniform_int_distribution<std::size_t> special(0, std::size(kSpecial) - 1);
  std::uniform_int_distribution<std::uint32_t> any(0, static_cast<std::uint32_t>(max_cp));
  std::uniform_int_distribution<std::uint32_t> low(0, 0x33F);
  std::string text;
  for (int i = 0; i < length; ++i) {
    char32_t cp = 0;
    const int roll = coin(rng);
    if (roll < 45) {
      cp = kSpecial[special(rng)];
    } else if (roll < 85) {
      cp = low(rng);
    } else {
      cp = any(rng);
      if (cp >= 0xD800 && cp <= 0xDFFF) cp = 0xE000;
    }
    text += utf8(cp);
  }
  return text;
}

/// Splits text into lines that keep their '\n', as Hugging Face's train(files) reads them.
inline std::vector<std::string> lines_with_ending(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t nl = text.find('\n', start);
    const std::size_t end = nl == std::string::npos ? text.size() : nl + 1;
    lines.push_back(text.substr(start, end - start));
    start = end;
  }
  return lines;
}

/// The merge rule Hugging Face applies, written the slow and obvious way for byte-level
/// symbols: while some adjacent pair has a merge, merge the one of lowest rank, leftmost first.
inline core::TokenIds naive_encode_word(
    const tokenizer::BpeTokenizer& tok, const std::string& byte_level_word,
    const std::vector<std::pair<std::string, std::string>>& merges) {
  std::vector<std::string> symbols;
  std::size_t pos = 0;
  while (pos < byte_level_word.size()) {
    const std::size_t start = pos;
    (void)tokenizer::detail::decode_utf8_at(byte_level_word, pos);
    std::string piece = byte_level_word.substr(start, pos - start);
    if (tok.token_to_id(piece))
      symbols.push_back(std::move(piece));  // dropped when unknown (no unk)
  }
  while (true) {
    std::size_t best = std::numeric_limits<std::size_t>::max();
    std::size_t at = 0;
    for (std::size_t i = 0; i + 1 < symbols.size(); ++i) {
      for (std::size_t r = 0; r < merges.size() && r < best; ++r) {
        if (merges[r].first == symbols[i] && merges[r].second == symbols[i + 1]) {
          best = r;
          at = i;
          break;
        }
      }
    }
    if (best == std::numeric_limits<std::size_t>::max()) break;
    symbols[at] += symbols[at + 1];
    symbols.erase(symbols.begin() + static_cast<std::ptrdiff_t>(at) + 1);
  }
  core::TokenIds ids;
  for (const auto& s : symbols) ids.push_back(*tok.token_to_id(s));
  return ids;
}

/// naive_encode_word over the pre-tokens of `text`: the ids Hugging Face gives.
inline core::TokenIds naive_encode(const tokenizer::BpeTokenizer& tok, const std::string& text) {
  const auto merges = tok.merges();
  core::TokenIds ids;
  for (const std::string& word : tokenizer::pre_tokenize(text, tok.options().byte_level)) {
    const core::TokenIds part = naive_encode_word(tok, word, merges);
    ids.insert(ids.end(), part.begin(), part.end());
  }
  return ids;
}

}  // namespace lrft::testing_support
