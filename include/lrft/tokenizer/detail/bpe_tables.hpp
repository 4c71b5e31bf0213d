#pragma once
/// \file
/// The tables a BpeTokenizer (bpe.hpp) encodes and decodes with, built once from its vocabulary,
/// its merges and its options and then only read: the vocabulary both ways, the merges in rank
/// order and as a pair map, each byte's token and byte-fallback tokens, each token's decoded
/// bytes, and the tables of the encoder's shortcuts (see bpe.hpp's file comment): the
/// characters that start as one token, the two-byte characters whose bytes merge directly with
/// the lowest ranks that could take their bytes outward, and the ranks that need a lone lead
/// byte.

#include "lrft/core/types.hpp"
#include "lrft/tokenizer/bpe_options.hpp"
#include "lrft/tokenizer/byte_level.hpp"
#include "lrft/tokenizer/detail/pair_map.hpp"
#include "lrft/tokenizer/detail/utf8.hpp"
#include "lrft/tokenizer/detail/vocab_index.hpp"
#include "lrft/tokenizer/detail/word_cache.hpp"

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::tokenizer::detail {

/// One merge as token ids: left and right merge into result.
struct MergeRule {
  std::uint32_t left;
  std::uint32_t right;
  std::uint32_t result;
};

/// A BpeTokenizer's content. Built in this order: tokens and options filled, index_vocab(),
/// add_merge() for each merge in rank order, finish_options(), finish(); the error function
/// throws (it names the field at fault). A default-constructed BpeTables is not finished.
struct BpeTables {
  /// Reports a malformed vocabulary, merge or option; must throw.
  using ErrorFn = std::function<void(const std::string& field, const std::string& message)>;

  static constexpr std::int32_t kNoByte = -1;  // starting_token's last_byte: no previous character
  static constexpr std::int32_t kUnknownByte =
      -2;  // ... a previous character whose last byte has no token
  static constexpr char32_t kNoNext = 0x110000;       // past the last code point: no next character
  static constexpr char32_t kCharTableEnd = 0x10000;  // the basic multilingual plane

  /// The id of a token, or nullopt.
  [[nodiscard]] std::optional<core::TokenId> token_to_id(std::string_view token) const {
    const core::TokenId id = vocab.find(token, tokens);
    if (id < 0) return std::nullopt;
    return id;
  }

  // Indexes tokens into vocab; duplicate tokens are an error.
  void index_vocab(const ErrorFn& error, const std::string& field) {
    if (tokens.size() > static_cast<std::size_t>(std::numeric_limits<core::TokenId>::max())) {
      error(field, "too many tokens");
    }
    if (const core::TokenId twice = vocab.build(tokens); twice >= 0)
      error(field, "token \"" + tokens[static_cast<std::size_t>(twice)] + "\" appears twice");
  }

  // Adds one merge (rank = number of merges so far, as model.rs enumerates them).
  void add_merge(std::string_view left, std::string_view right, const ErrorFn& error,
                 const std::string& field) {
    const auto a = token_to_id(left);
    if (!a) error(field, "merge part \"" + std::string(left) + "\" is not in the vocabulary");
    const auto b = token_to_id(right);
    if (!b) error(field, "merge part \"" + std::string(right) + "\" is not in the vocabulary");
    thread_local std::string joined;  // the result's text, in a buffer kept warm across merges
    joined.assign(left).append(right);
    const auto c = token_to_id(joined);
    if (!c) error(field, "merge result \"" + joined + "\" is not in the vocabulary");
    raw_merges.push_back(MergeRule{static_cast<std::uint32_t>(*a), static_cast<std::uint32_t>(*b),
                                   static_cast<std::uint32_t>(*c)});
  }

  void finish_options(const ErrorFn& error) {
    unk_id.reset();
    if (options.unk_token) {
      unk_id = token_to_id(*options.unk_token);
      if (!unk_id)
        error("model.unk_token", "\"" + *options.unk_token + "\" is not in the vocabulary");
    }
  }

  // Builds the merge map (a pair listed twice keeps its later rank and result, as collecting
  // into model.rs's HashMap does), the byte tables and the decoder's bytes.
  void finish() {
    pairs.reset(raw_merges.size());
    for (std::size_t i = 0; i < raw_merges.size(); ++i) {
      const MergeRule& m = raw_merges[i];
      pairs.insert_or_assign(m.left, m.right,
                             detail::MergeValue{static_cast<std::uint32_t>(i), m.result});
    }
    merges.clear();
    for (std::size_t i = 0; i < raw_merges.size(); ++i) {
      const MergeRule& m = raw_merges[i];
      if (pairs.find(m.left, m.right)->rank == i) merges.push_back(m);
    }
    // Renumber so that ranks are the positions in merges (same relative order).
    pairs.reset(merges.size());
    for (std::size_t i = 0; i < merges.size(); ++i) {
      pairs.insert_or_assign(merges[i].left, merges[i].right,
                             detail::MergeValue{static_cast<std::uint32_t>(i), merges[i].result});
    }
    raw_merges = merges;
    // Monotone: every merge's parts are produced only by merges of lower rank (or by none).
    std::vector<std::int64_t> made_by(tokens.size(), -1);
    for (std::size_t i = 0; i < merges.size(); ++i) {
      made_by[merges[i].result] = std::max(made_by[merges[i].result], static_cast<std::int64_t>(i));
    }
    monotone = true;
    for (std::size_t i = 0; i < merges.size(); ++i) {
      const auto rank = static_cast<std::int64_t>(i);
      if (made_by[merges[i].left] >= rank || made_by[merges[i].right] >= rank) monotone = false;
    }
    instance.renew();
    std::string text;
    for (int b = 0; b < 256; ++b) {
      text.clear();
      detail::append_utf8(byte_to_char(static_cast<std::uint8_t>(b)), text);
      const auto id = token_to_id(text);
      byte_ids[static_cast<std::size_t>(b)] = id ? *id : -1;
      fallback_count[static_cast<std::size_t>(b)] = 0;
      std::array<core::TokenId, 2> ids{};
      bool all = true;
      for (std::size_t k = 0; k < text.size(); ++k) {
        static constexpr char kHex[] = "0123456789ABCDEF";
        const auto v = static_cast<std::uint8_t>(text[k]);
        const std::string code = std::string("<0x") + kHex[v >> 4] + kHex[v & 15] + ">";
        const auto f = token_to_id(code);
        if (!f) {
          all = false;
          break;
        }
        ids[k] = *f;
      }
      if (all) {
        fallback_ids[static_cast<std::size_t>(b)] = ids;
        fallback_count[static_cast<std::size_t>(b)] = static_cast<std::uint8_t>(text.size());
      }
    }
    std::vector<std::uint8_t> lead_token(tokens.size(), 0);
    for (std::size_t b = 0; b < 256; ++b) {
      if (detail::is_two_byte_lead(static_cast<std::uint8_t>(b)) && byte_ids[b] >= 0) {
        lead_token[static_cast<std::size_t>(byte_ids[b])] = 1;
      }
    }
    needs_lead_byte.resize(merges.size());
    for (std::size_t r = 0; r < merges.size(); ++r) {
      needs_lead_byte[r] = lead_token[merges[r].left] | lead_token[merges[r].right];
    }
    decoded.clear();
    decoded_offsets.assign(1, 0);
    for (const std::string& token : tokens) {
      append_byte_level_decoded(token, decoded);
      decoded_offsets.push_back(decoded.size());
    }
    build_char_ids();
  }

  // The token character `cp` starts as, or -1 for its bytes: its context-free token
  // (char_ids), or for a two-byte character whose bytes merge directly (pair_chars) the
  // result of that merge when neither neighbour can take one of its bytes at a lower rank:
  // no merge below the pair's rank joins a left part ending in the previous character's last
  // byte to the lead byte, or the trailing byte to a right part starting with the next
  // character's first byte (outward_left, outward_right; an unknown neighbouring byte counts
  // as a possible taker, the start or end of the word as none).
  [[nodiscard]] core::TokenId starting_token(char32_t cp, std::int32_t last_byte,
                                             char32_t next) const noexcept {
    if (cp < char_ids.size() && char_ids[cp] >= 0) return char_ids[cp];
    if (cp < 0x80 || cp >= pair_chars.size()) return -1;
    const PairChar& pc = pair_chars[cp];
    if (pc.id < 0 || last_byte == kUnknownByte) return -1;
    const auto lead = static_cast<std::uint32_t>(0xC0 | (cp >> 6));
    const auto trail = static_cast<std::uint32_t>(0x80 | (cp & 0x3F));
    if (last_byte != kNoByte) {
      if (const auto* m = outward_left.find(lead, static_cast<std::uint32_t>(last_byte));
          m && m->rank <= pc.rank)
        return -1;
    }
    if (next != kNoNext) {
      char buf[4];
      (void)detail::encode_utf8(next, buf);
      const auto first = static_cast<std::uint8_t>(buf[0]);
      if (byte_ids[first] < 0) return -1;
      if (const auto* m = outward_right.find(trail, first); m && m->rank <= pc.rank) return -1;
    }
    return pc.id;
  }

  // Fills char_ids: for each code point below kCharTableEnd, the token its UTF-8 bytes become
  // in every context, or -1. With monotone merges that is the token the character alone merges
  // into, provided its boundary symbols cannot merge outward first: while the character is
  // being merged, no merge of rank at or below the next internal merge's rank may take its
  // first symbol as a right part or its last symbol as a left part. Then, in any word, the
  // character's bytes are merged by exactly the internal merges, at their ranks (no other merge
  // touches them before), and every merge that involves the resulting token has a higher rank
  // (monotone), so starting from that token changes nothing else. The table ends after the
  // last code point that has an entry.
  void build_char_ids() {
    char_ids.clear();
    if (!monotone) return;
    constexpr std::uint32_t kNever = std::numeric_limits<std::uint32_t>::max();
    std::vector<std::uint32_t> first_as_left(tokens.size(), kNever);
    std::vector<std::uint32_t> first_as_right(tokens.size(), kNever);
    for (std::size_t i = merges.size(); i-- > 0;) {
      first_as_left[merges[i].left] = static_cast<std::uint32_t>(i);
      first_as_right[merges[i].right] = static_cast<std::uint32_t>(i);
    }
    // Grown to the last code point with an entry as entries are found, not allocated for the
    // whole plane: a FAST vocabulary's characters are a few hundred code points, and the pages
    // of a 256 KiB table filled up front are most of what loading one touches.
    std::vector<core::TokenId> ids;
    char buf[4];
    for (char32_t cp = 0; cp < kCharTableEnd; ++cp) {
      if (cp >= 0xD800 && cp <= 0xDFFF) continue;
      std::array<std::uint32_t, 4> sym{};
      std::size_t count = 0;
      const std::size_t n = detail::encode_utf8(cp, buf);
      for (std::size_t k = 0; k < n; ++k) {
        const core::TokenId id = byte_ids[static_cast<std::uint8_t>(buf[k])];
        if (id < 0) break;
        sym[count++] = static_cast<std::uint32_t>(id);
      }
      if (count != n) continue;
      if (n > 1 && first_as_left[sym[0]] == kNever) {
        // The lead byte's token is the left part of no merge: no character with this lead
        // byte becomes one token. Go on after the last of them (64 two-byte characters a
        // lead byte, 4,096 three-byte ones): a vocabulary trained on few characters has merges
        // for a few lead bytes only, and the rest of the plane is skipped.
        const int shift = n == 2 ? 6 : 12;
        cp = (((cp >> shift) + 1) << shift) - 1;
        continue;
      }
      bool context_free = true;
      while (count > 1 && context_free) {
        std::size_t at = count;
        detail::MergeValue best{kNever, 0};
        for (std::size_t j = 0; j + 1 < count; ++j) {
          if (const auto* m = pairs.find(sym[j], sym[j + 1]); m && m->rank < best.rank) {
            best = *m;
            at = j;
          }
        }
        if (at == count || first_as_right[sym[0]] <= best.rank ||
            first_as_left[sym[count - 1]] <= best.rank) {
          context_free = false;
          break;
        }
        sym[at] = best.id;
        std::copy(sym.begin() + static_cast<std::ptrdiff_t>(at) + 2,
                  sym.begin() + static_cast<std::ptrdiff_t>(count),
                  sym.begin() + static_cast<std::ptrdiff_t>(at) + 1);
        --count;
      }
      if (!context_free) continue;
      if (ids.size() <= cp) ids.resize(static_cast<std::size_t>(cp) + 1, -1);
      ids[cp] = static_cast<core::TokenId>(sym[0]);
    }
    char_ids = std::move(ids);
    build_pair_chars();
  }

  // Fills pair_chars (two-byte characters without a context-free token whose two byte tokens
  // merge directly: the merge's result and rank) and the outward tables that starting_token
  // consults, keyed (byte of the character, byte of the neighbour) -> the lowest rank of a merge
  // that takes the character's byte token with a neighbour's token ending (left) or starting
  // (right) with that byte.
  void build_pair_chars() {
    pair_chars.clear();
    std::vector<std::int32_t> byte_of_token(tokens.size(), -1);
    for (int b = 0; b < 256; ++b) {
      if (byte_ids[static_cast<std::size_t>(b)] >= 0)
        byte_of_token[static_cast<std::size_t>(byte_ids[static_cast<std::size_t>(b)])] = b;
    }
    std::vector<PairChar> table(0x800);
    bool any = false;
    for (char32_t cp = 0x80; cp < 0x800; ++cp) {
      if (cp < char_ids.size() && char_ids[cp] >= 0) continue;
      const core::TokenId lead = byte_ids[0xC0 | (cp >> 6)];
      const core::TokenId trail = byte_ids[0x80 | (cp & 0x3F)];
      if (lead < 0 || trail < 0) continue;
      if (const auto* m =
              pairs.find(static_cast<std::uint32_t>(lead), static_cast<std::uint32_t>(trail))) {
        // Only the neighbours can stop it: nothing inside the character merges first.
        table[cp] = PairChar{static_cast<core::TokenId>(m->id), m->rank};
        any = true;
      }
    }
    if (!any) return;
    pair_chars = std::move(table);
    const auto token_bytes = [&](std::uint32_t id) {
      return std::string_view(decoded).substr(decoded_offsets[id],
                                              decoded_offsets[id + 1] - decoded_offsets[id]);
    };
    const auto lower = [](detail::PairMap& map, std::uint32_t a, std::uint32_t b,
                          std::uint32_t rank) {
      if (const auto* m = map.find(a, b); m && m->rank <= rank) return;
      map.insert_or_assign(a, b, detail::MergeValue{rank, 0});
    };
    outward_left.reset(merges.size());
    outward_right.reset(merges.size());
    for (std::size_t i = 0; i < merges.size(); ++i) {
      const MergeRule& m = merges[i];
      const auto rank = static_cast<std::uint32_t>(i);
      if (const std::int32_t b = byte_of_token[m.right]; b >= 0) {
        const std::string_view left = token_bytes(m.left);
        if (!left.empty())
          lower(outward_left, static_cast<std::uint32_t>(b), static_cast<std::uint8_t>(left.back()),
                rank);
      }
      if (const std::int32_t b = byte_of_token[m.left]; b >= 0) {
        const std::string_view right = token_bytes(m.right);
        if (!right.empty())
          lower(outward_right, static_cast<std::uint32_t>(b),
                static_cast<std::uint8_t>(right.front()), rank);
      }
    }
  }
  std::vector<std::string> tokens;    // index = id
  VocabIndex vocab;                   // token -> id (index_vocab)
  std::vector<MergeRule> raw_merges;  // as added (finish() leaves it equal to merges)
  std::vector<MergeRule> merges;      // rank order, each pair once
  detail::PairMap pairs;              // (left, right) -> (rank, result)
  BpeModelOptions options;
  std::optional<core::TokenId> unk_id;
  std::array<core::TokenId, 256> byte_ids{};
  std::array<std::array<core::TokenId, 2>, 256> fallback_ids{};
  std::array<std::uint8_t, 256> fallback_count{};
  std::string decoded;  // every token's decoded bytes, one after another
  std::vector<std::size_t>
      decoded_offsets;  // token i's bytes: [decoded_offsets[i], decoded_offsets[i + 1])
  std::vector<core::TokenId>
      char_ids;  // per code point: its context-free token or -1 (build_char_ids)
  struct PairChar {
    core::TokenId id = -1;   // the token of the merge of the character's two bytes, or -1
    std::uint32_t rank = 0;  // that merge's rank
  };
  std::vector<PairChar> pair_chars;  // per two-byte code point (build_pair_chars), or empty
  detail::PairMap outward_left;      // (lead byte, previous byte) -> lowest rank taking the lead
  detail::PairMap outward_right;     // (trailing byte, next byte) -> lowest rank taking the trail
  bool monotone = true;
  std::vector<std::uint8_t>
      needs_lead_byte;  // per rank: a part is a two-byte character's lead byte alone
  detail::InstanceId instance;
};

}  // namespace lrft::tokenizer::detail
