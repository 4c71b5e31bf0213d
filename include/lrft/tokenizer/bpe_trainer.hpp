#pragma once
/// \file
/// Training a byte-level BPE vocabulary with Hugging Face BpeTrainer's algorithm, so that the
/// same corpus and options give the same vocabulary ids and the same merges in the same order.
///
/// Reproduces tokenizers/src/models/bpe/trainer.rs (tokenizers 0.23), without special tokens,
/// limit_alphabet, continuing_subword_prefix or end_of_word_suffix:
///  1. words: every text is pre-tokenized by ByteLevel and each piece counted;
///  2. alphabet: the characters of the words plus initial_alphabet, sorted by code point, get
///     ids 0, 1, ... in that order;
///  3. pair counts: count(a, b) = sum over words of (occurrences of a b) * word count, with the
///     set of words each pair occurs in (where_to_update);
///  4. merges: pop the pair with the highest count, ties broken by the smaller (a, b) id pair;
///     a popped entry whose count is stale is pushed back with the current count; stop when the
///     vocabulary reaches vocab_size, the queue empties, or the best count is below
///     max(1, min_frequency). The merged token a+b (a new id unless it already exists) is
///     applied left to right, without overlap, in every word of the entry; the pairs it breaks
///     lose the word's count and the pairs it forms gain it, unless the new token and its
///     neighbour together reach max_token_length characters (the strict `<` of word.rs).
///     Pairs formed by the step are queued again with the words they were formed in.

#include "lrft/core/errors.hpp"
#include "lrft/tokenizer/bpe.hpp"
#include "lrft/tokenizer/byte_level.hpp"
#include "lrft/tokenizer/detail/utf8.hpp"

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

namespace lrft::tokenizer {

/// Options of Hugging Face's BpeTrainer that lrft supports (its defaults).
struct BpeTrainerOptions {
  std::size_t vocab_size = 30000;               ///< Stop when the vocabulary is this big.
  std::uint64_t min_frequency = 0;              ///< Stop when the best pair is rarer.
  std::vector<char32_t> initial_alphabet = {};  ///< Characters always in the vocabulary.
  std::optional<std::size_t> max_token_length = std::nullopt;  ///< Longest token (characters).
  ByteLevelOptions byte_level = {};                            ///< The pre-tokenizer of the texts.
};

namespace detail {

/// One word of the training corpus as symbol ids with their lengths in characters.
struct TrainWord {
  std::vector<std::uint32_t> ids;   ///< Symbol ids.
  std::vector<std::uint32_t> lens;  ///< Length of each symbol in characters.
};

/// A queued pair (trainer.rs's Merge): its count when queued and the words to merge it in.
struct TrainMerge {
  std::uint64_t count = 0;           ///< Count when queued.
  std::uint64_t pair = 0;            ///< (a << 32) | b.
  std::vector<std::uint32_t> words;  ///< Words the pair was seen or formed in.
};

/// Heap order: higher count first, then the smaller pair.
inline bool train_merge_before(const TrainMerge& x, const TrainMerge& y) noexcept {
  return x.count != y.count ? x.count < y.count : x.pair > y.pair;
}

/// A pair of ids as one key, ordered like Rust's (u32, u32) tuple.
constexpr std::uint64_t pair_key(std::uint32_t a, std::uint32_t b) noexcept {
  return (std::uint64_t{a} << 32) | b;
}

}  // namespace detail

/// Trains as Hugging Face's BpeTrainer does on ByteLevel-pre-tokenized texts (each text one
/// sequence), same vocabulary ids, same merges in the same order. Throws core::InvalidArgument
/// for an initial_alphabet entry that is not a Unicode scalar value.
[[nodiscard]] inline BpeTokenizer train_bpe(std::span<const std::string> texts,
                                            const BpeTrainerOptions& options) {
  using detail::pair_key;
  for (char32_t c : options.initial_alphabet) {
    if (c > 0x10FFFF || (c >= 0xD800 && c <= 0xDFFF)) {
      throw core::InvalidArgument("train_bpe: initial_alphabet holds U+" + std::to_string(c) +
                                  ", not a Unicode scalar value");
    }
  }
  // 1. Word counts, keyed by the piece's UTF-8 bytes (one byte-level character per byte).
  std::unordered_map<std::string, std::uint64_t> word_counts;
  {
    std::vector<char32_t> cps;
    std::string piece;
    for (const std::string& text : texts) {
      cps.clear();
      if (text.empty()) continue;
      if (options.byte_level.add_prefix_space && text.front() != ' ') cps.push_back(U' ');
      detail::decode_utf8(text, cps);
      split_gpt2(std::span<const char32_t>(cps), options.byte_level.use_regex,
                 [&](std::size_t b, std::size_t e) {
                   piece.clear();
                   for (std::size_t i = b; i < e; ++i) detail::append_utf8(cps[i], piece);
                   ++word_counts[piece];
                 });
    }
  }

  // 2. The alphabet, sorted by code point.
  std::array<bool, 256> byte_seen{};
  for (const auto& [word, count] : word_counts) {
    for (char ch : word) byte_seen[static_cast<std::uint8_t>(ch)] = true;
  }
  std::vector<char32_t> alphabet(options.initial_alphabet);
  for (int b = 0; b < 256; ++b) {
    if (byte_seen[static_cast<std::size_t>(b)])
      alphabet.push_back(byte_to_char(static_cast<std::uint8_t>(b)));
  }
  std::sort(alphabet.begin(), alphabet.end());
  alphabet.erase(std::unique(alphabet.begin(), alphabet.end()), alphabet.end());
  std::vector<std::string> id_to_word;
  std::unordered_map<std::string, std::uint32_t> word_to_id;
  for (char32_t c : alphabet) {
    std::string s;
    detail::append_utf8(c, s);
    word_to_id.emplace(s, static_cast<std::uint32_t>(id_to_word.size()));
    id_to_word.push_back(std::move(s));
  }
  std::array<std::uint32_t, 256> byte_id{};
  for (int b = 0; b < 256; ++b) {
    if (!byte_seen[static_cast<std::size_t>(b)]) continue;
    std::string s;
    detail::append_utf8(byte_to_char(static_cast<std::uint8_t>(b)), s);
    byte_id[static_cast<std::size_t>(b)] = word_to_id.at(s);
  }

  // 3. Words as symbols, and pair counts.
  std::vector<detail::TrainWord> words;
  std::vector<std::int64_t> counts;
  words.reserve(word_counts.size());
  counts.reserve(word_counts.size());
  for (const auto& [word, count] : word_counts) {
    detail::TrainWord w;
    w.ids.reserve(word.size());
    for (char ch : word) w.ids.push_back(byte_id[static_cast<std::uint8_t>(ch)]);
    w.lens.assign(word.size(), 1);
    words.push_back(std::move(w));
    counts.push_back(static_cast<std::int64_t>(count));
  }
  std::unordered_map<std::uint64_t, std::int64_t> pair_counts;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> where_to_update;
  for (std::size_t i = 0; i < words.size(); ++i) {
    const auto& ids = words[i].ids;
    for (std::size_t k = 0; k + 1 < ids.size(); ++k) {
      const std::uint64_t p = pair_key(ids[k], ids[k + 1]);
      pair_counts[p] += counts[i];
      auto& where = where_to_update[p];
      if (where.empty() || where.back() != i) where.push_back(static_cast<std::uint32_t>(i));
    }
  }
  std::vector<detail::TrainMerge> queue;
  const auto push = [&](detail::TrainMerge m) {
    queue.push_back(std::move(m));
    std::push_heap(queue.begin(), queue.end(), detail::train_merge_before);
  };
  const auto drain = [&] {
    for (auto& [pair, where] : where_to_update) {
      const std::int64_t count = pair_counts[pair];
      if (count > 0)
        push(detail::TrainMerge{static_cast<std::uint64_t>(count), pair, std::move(where)});
    }
    where_to_update.clear();
  };
  drain();

  // 4. Merges.
  const std::size_t max_length =
      options.max_token_length.value_or(std::numeric_limits<std::size_t>::max());
  std::vector<std::pair<std::string, std::string>> merges;
  std::vector<std::uint32_t> out_ids;
  std::vector<std::uint32_t> out_lens;
  const auto change = [&](std::uint32_t a, std::uint32_t b, std::int64_t delta, std::uint32_t w) {
    const std::uint64_t p = pair_key(a, b);
    pair_counts[p] += delta * counts[w];
    if (delta > 0) {
      auto& where = where_to_update[p];
      if (where.empty() || where.back() != w) where.push_back(w);
    }
  };
  while (id_to_word.size() < options.vocab_size && !queue.empty()) {
    std::pop_heap(queue.begin(), queue.end(), detail::train_merge_before);
    detail::TrainMerge top = std::move(queue.back());
    queue.pop_back();
    const std::int64_t current = pair_counts[top.pair];
    if (static_cast<std::uint64_t>(current) != top.count) {
      top.count = static_cast<std::uint64_t>(current);
      push(std::move(top));
      continue;
    }
    if (top.count < 1 || options.min_frequency > top.count) break;
    const auto a = static_cast<std::uint32_t>(top.pair >> 32);
    const auto b = static_cast<std::uint32_t>(top.pair & 0xFFFFFFFFu);
    std::string new_token = id_to_word[a] + id_to_word[b];
    std::uint32_t new_id = 0;
    if (const auto it = word_to_id.find(new_token); it != word_to_id.end()) {
      new_id = it->second;
    } else {
      new_id = static_cast<std::uint32_t>(id_to_word.size());
      word_to_id.emplace(new_token, new_id);
      id_to_word.push_back(new_token);
    }
    merges.emplace_back(id_to_word[a], id_to_word[b]);
    // word.rs Word::merge, as one left-to-right pass with a write cursor.
    for (const std::uint32_t w : top.words) {
      auto& ids = words[w].ids;
      auto& lens = words[w].lens;
      const std::size_t n = ids.size();
      out_ids.clear();
      out_lens.clear();
      std::size_t r = 0;
      bool any = false;
      while (r < n) {
        if (ids[r] == a && r + 1 < n && ids[r + 1] == b) {
          any = true;
          const std::uint32_t new_len = lens[r] + lens[r + 1];
          if (!out_ids.empty()) {
            change(out_ids.back(), a, -1, w);
            if (static_cast<std::size_t>(out_lens.back()) + new_len < max_length)
              change(out_ids.back(), new_id, 1, w);
          }
          if (r + 2 < n) {
            change(b, ids[r + 2], -1, w);
            if (static_cast<std::size_t>(lens[r + 2]) + new_len < max_length)
              change(new_id, ids[r + 2], 1, w);
          }
          out_ids.push_back(new_id);
          out_lens.push_back(new_len);
          r += 2;
        } else {
          out_ids.push_back(ids[r]);
          out_lens.push_back(lens[r]);
          ++r;
        }
      }
      if (any) {
        ids.swap(out_ids);
        lens.swap(out_lens);
      }
    }
    drain();
  }

  BpeModelOptions model;
  model.byte_level = options.byte_level;
  return BpeTokenizer::from_vocab_and_merges(std::move(id_to_word), merges, model);
}

}  // namespace lrft::tokenizer
