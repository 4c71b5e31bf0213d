#pragma once
/// \file
/// The BPE merge engine of BpeTokenizer (bpe.hpp): one pre-token's code points to its token
/// ids, with the tables of detail/bpe_tables.hpp. merge_word builds the word's initial symbols
/// and merges them: by Hugging Face's priority queue (merge_all, word.rs's merge_all) when the
/// word has unknown or byte-fallback symbols, otherwise by whole-word passes over its lowest
/// ranks (merge_lowest_ranks, monotone merges only) and then a min-tree of its current pairs
/// (merge_bytes). bpe.hpp's file comment says why each gives Hugging Face's ids.

#include "lrft/core/types.hpp"
#include "lrft/tokenizer/byte_level.hpp"
#include "lrft/tokenizer/detail/bpe_tables.hpp"
#include "lrft/tokenizer/detail/merge_pass.hpp"
#include "lrft/tokenizer/detail/min_tree.hpp"
#include "lrft/tokenizer/detail/utf8.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::tokenizer::detail {

/// One symbol of the word being merged (word.rs's Symbol).
struct MergeSymbol {
  std::uint32_t id;   ///< Token id.
  std::int32_t prev;  ///< Index of the previous live symbol, -1 at the start.
  std::int32_t next;  ///< Index of the next live symbol, -1 at the end.
  std::uint32_t len;  ///< Initial symbols covered; 0 marks a symbol merged into its left neighbour.
};

/// One queued merge (word.rs's Merge): the queue pops the lowest (rank, pos) first.
struct QueuedMerge {
  std::uint32_t rank;    ///< The merge's rank.
  std::uint32_t pos;     ///< Index of the left symbol.
  std::uint32_t new_id;  ///< The token the merge produces.
};

/// The engine's reusable buffers (part of BpeTokenizer::Scratch); none allocates once it has
/// seen a word as long.
struct MergeBuffers {
  std::vector<MergeSymbol> symbols;       ///< The word being merged.
  std::vector<QueuedMerge> queue;         ///< The merge priority queue (a binary heap).
  std::string word;                       ///< A pre-token in byte-level characters (ignore_merges).
  std::vector<std::uint32_t> ids;         ///< The word's initial symbols, then its passes' result.
  std::vector<std::uint16_t> narrow_ids;  ///< The passes' ids in 16 bits, where they fit.
  std::vector<std::uint32_t> results;     ///< Per symbol: the token its pair with the next makes.
  MinTree pair_tree;                      ///< Per symbol: (rank << 32 | position) of that pair.
};

inline constexpr std::size_t kPassWordLength = 16;  // words from here start with passes
inline constexpr std::size_t kScanWordLength = 16;  // shorter words merge by scans (merge_short)
inline constexpr std::size_t kPassYield = 2;        // passes go on while they merge this many pairs
inline constexpr std::size_t kPassWindow = 16;      // on average over about this many passes

// The linked symbols of a word's ids, each covering one initial symbol.
inline void to_symbols(std::span<const std::uint32_t> ids, std::vector<MergeSymbol>& symbols) {
  symbols.resize(ids.size());
  const auto n = static_cast<std::int32_t>(ids.size());
  for (std::int32_t i = 0; i < n; ++i) {
    symbols[static_cast<std::size_t>(i)] =
        MergeSymbol{ids[static_cast<std::size_t>(i)], i - 1, i + 1 < n ? i + 1 : -1, 1};
  }
}

// The ids of the live symbols, appended to `out`.
inline void append_symbols(std::span<const MergeSymbol> symbols, core::TokenIds& out) {
  for (const MergeSymbol& s : symbols) {
    if (s.len != 0) out.push_back(static_cast<core::TokenId>(s.id));
  }
}

// merge_bytes for a word of fewer than kScanWordLength symbols (before or after its passes):
// the same merges, each time the current pair of lowest (rank, position), found by a scan of
// the pairs' ranks in place of the min-tree (for so few, cheaper than its upkeep). Leaves the
// merged word in `ids`.
inline void merge_short(const BpeTables& t, std::vector<std::uint32_t>& ids) {
  constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  std::uint32_t rank[kScanWordLength];    // of the pair (w[i], w[i + 1]), kNone if none
  std::uint32_t result[kScanWordLength];  // the token it makes
  std::uint32_t* w = ids.data();
  std::size_t n = ids.size();
  const auto look = [&](std::size_t i) {
    const auto* m = t.pairs.find(w[i], w[i + 1]);
    rank[i] = m == nullptr ? kNone : m->rank;
    result[i] = m == nullptr ? 0 : m->id;
  };
  for (std::size_t i = 0; i + 1 < n; ++i) look(i);
  while (n >= 2) {
    std::size_t best = 0;
    for (std::size_t i = 1; i + 1 < n; ++i) {
      if (rank[i] < rank[best]) best = i;  // the leftmost of equal ranks
    }
    if (rank[best] == kNone) break;
    w[best] = result[best];
    for (std::size_t i = best + 1; i + 1 < n; ++i) w[i] = w[i + 1];
    for (std::size_t i = best + 1; i + 2 < n; ++i) {
      rank[i] = rank[i + 1];
      result[i] = result[i + 1];
    }
    --n;
    if (best + 1 < n) look(best);
    if (best > 0) look(best - 1);
  }
  ids.resize(n);
}

// word.rs merge_all without dropout: a min-queue on (rank, pos).
inline void merge_all(const BpeTables& t, std::vector<MergeSymbol>& symbols,
                      std::vector<QueuedMerge>& queue) {
  const auto later = [](const QueuedMerge& a, const QueuedMerge& b) {
    return a.rank != b.rank ? a.rank > b.rank : a.pos > b.pos;
  };
  queue.clear();
  for (std::size_t i = 0; i + 1 < symbols.size(); ++i) {
    if (const auto* m = t.pairs.find(symbols[i].id, symbols[i + 1].id)) {
      queue.push_back(QueuedMerge{m->rank, static_cast<std::uint32_t>(i), m->id});
    }
  }
  std::make_heap(queue.begin(), queue.end(), later);
  const auto push = [&](QueuedMerge m) {
    queue.push_back(m);
    std::push_heap(queue.begin(), queue.end(), later);
  };
  while (!queue.empty()) {
    std::pop_heap(queue.begin(), queue.end(), later);
    const QueuedMerge top = queue.back();
    queue.pop_back();
    MergeSymbol& left = symbols[top.pos];
    if (left.len == 0 || left.next == -1) continue;
    const auto right_pos = static_cast<std::size_t>(left.next);
    const MergeSymbol right = symbols[right_pos];
    const auto* current = t.pairs.find(left.id, right.id);
    if (current == nullptr || current->id != top.new_id) continue;  // an expired entry
    left.id = top.new_id;
    left.len += right.len;
    left.next = right.next;
    symbols[right_pos].len = 0;
    if (right.next >= 0)
      symbols[static_cast<std::size_t>(right.next)].prev = static_cast<std::int32_t>(top.pos);
    const MergeSymbol merged = symbols[top.pos];
    if (merged.prev >= 0) {
      const auto prev = static_cast<std::size_t>(merged.prev);
      if (const auto* m = t.pairs.find(symbols[prev].id, merged.id)) {
        push(QueuedMerge{m->rank, static_cast<std::uint32_t>(prev), m->id});
      }
    }
    if (merged.next >= 0) {
      if (const auto* m =
              t.pairs.find(merged.id, symbols[static_cast<std::size_t>(merged.next)].id)) {
        push(QueuedMerge{m->rank, top.pos, m->id});
      }
    }
  }
}

// The passes of merge_lowest_ranks on ids[0, n) (ids[n] is there for the sentinel); returns
// the merged length.
template <typename Id>
std::size_t run_passes(const BpeTables& t, std::vector<Id>& ids, std::size_t n, bool lone_lead) {
  constexpr auto kSentinel = std::numeric_limits<Id>::max();  // no pair ends past the word
  ids[n] = kSentinel;
  std::uint32_t rank = 0;
  // Merges of about the last kPassWindow passes (a decaying sum), starting at the threshold:
  // the passes go on from the first while they merge at least kPassYield pairs on average
  // (the measurements behind the thresholds: docs/tokenizer.md).
  std::size_t recent = kPassWindow * kPassYield;
  while (rank < t.merges.size() && n >= 2) {
    // Without a lone lead byte in the word, the merges that need one find nothing (in FAST+
    // strings the lowest ranks are characters' own byte merges, done by starting_token).
    if (!lone_lead && t.needs_lead_byte[rank]) {
      ++rank;
      continue;
    }
    const MergeRule& rule = t.merges[rank++];
    const std::size_t w = merge_pass(static_cast<Id>(rule.left), static_cast<Id>(rule.right),
                                     static_cast<Id>(rule.result), ids.data(), n);
    ids[w] = kSentinel;
    const std::size_t merged = n - w;
    n = w;
    recent = recent - recent / kPassWindow + merged;
    if (recent < kPassWindow * kPassYield) break;
  }
  return n;
}

// The first ranks of a long word by plain passes over its ids, for monotone merges: rank by
// rank from 0, every occurrence of the rank's pair left to right. A merge of rank r then only
// creates pairs of higher rank, so this is the order in which merge_all would merge them. In
// FAST strings the lowest ranks are the pairs of the most common coefficients (runs of zeros
// first), which make up most of a long word's merges, and a pass over a compact array costs
// far less per merge than the min-tree. Stops once the passes merge too few pairs on average;
// leaves `ids` as the merged word.
inline void merge_lowest_ranks(const BpeTables& t, std::vector<std::uint32_t>& ids,
                               std::vector<std::uint16_t>& narrow, bool lone_lead) {
  if (ids.size() < kPassWordLength) return;
  // Ids below 0xFFFF fit 16 bits, with 0xFFFF left for the sentinel: twice as many per
  // instruction where the 16-bit kernel exists.
  if (t.tokens.size() < 0xFFFF && merge_pass16_available()) {
    narrow.resize(ids.size() + 1);
    std::transform(ids.begin(), ids.end(), narrow.begin(),
                   [](std::uint32_t id) { return static_cast<std::uint16_t>(id); });
    const std::size_t n = run_passes(t, narrow, ids.size(), lone_lead);
    std::copy(narrow.begin(), narrow.begin() + static_cast<std::ptrdiff_t>(n), ids.begin());
    ids.resize(n);
    return;
  }
  ids.push_back(0);
  ids.resize(run_passes(t, ids, ids.size() - 1, lone_lead));
}

// The same merges as merge_all for a word whose symbols are all byte-level characters'
// tokens: each such token is the text of the bytes it covers, and symbols only grow, so a
// queued merge of merge_all that still produces its token is one whose pair is unchanged, and
// merge_all applies, each time, the current pair of lowest (rank, position). Here that pair is
// the smallest key of a min-tree with one key per symbol, (rank << 32 | position) of the pair
// starting there or none, kept current as each merge changes the pairs beside it: no expired
// entries, O(log n) per merge. (Positions fit the low 32 bits: a word of 2^32 symbols would
// need 64 GiB of them.) With monotone merges, a long word's lowest ranks go first in
// whole-word passes (merge_lowest_ranks).
inline void merge_bytes(const BpeTables& t, MergeBuffers& scratch, bool lone_lead,
                        core::TokenIds& out) {
  if (t.monotone) merge_lowest_ranks(t, scratch.ids, scratch.narrow_ids, lone_lead);
  if (scratch.ids.size() < kScanWordLength) {
    merge_short(t, scratch.ids);
    out.insert(out.end(), scratch.ids.begin(), scratch.ids.end());
    return;
  }
  const auto& ids = scratch.ids;
  auto& symbols = scratch.symbols;
  to_symbols(ids, symbols);
  auto& results = scratch.results;
  results.resize(ids.size());
  MinTree& tree = scratch.pair_tree;
  const auto key = [&](std::uint32_t left, std::uint32_t right, std::size_t pos) {
    const auto* m = t.pairs.find(left, right);
    if (m == nullptr) return MinTree::kEmpty;
    results[pos] = m->id;
    return std::uint64_t{m->rank} << 32 | pos;
  };
  const std::span<std::uint64_t> keys = tree.assign(ids.size());
  for (std::size_t i = 0; i + 1 < ids.size(); ++i) keys[i] = key(ids[i], ids[i + 1], i);
  tree.build();
  for (std::uint64_t top = tree.min(); top != MinTree::kEmpty; top = tree.min()) {
    const auto pos = static_cast<std::size_t>(top & 0xFFFFFFFFu);
    MergeSymbol& left = symbols[pos];
    const auto right_pos = static_cast<std::size_t>(left.next);
    const MergeSymbol right = symbols[right_pos];
    left.id = results[pos];
    left.len += right.len;
    left.next = right.next;
    symbols[right_pos].len = 0;
    tree.set(right_pos, MinTree::kEmpty);
    if (right.next >= 0) {
      const auto next = static_cast<std::size_t>(right.next);
      symbols[next].prev = static_cast<std::int32_t>(pos);
      tree.set(pos, key(left.id, symbols[next].id, pos));
    } else {
      tree.set(pos, MinTree::kEmpty);
    }
    if (left.prev >= 0) {
      const auto prev = static_cast<std::size_t>(left.prev);
      tree.set(prev, key(symbols[prev].id, left.id, prev));
    }
  }
  append_symbols(symbols, out);
}

// One pre-token's ids, appended to `out`: the vocabulary's token for the whole word
// (ignore_merges), or its initial symbols merged.
inline void merge_word(const BpeTables& t, std::span<const char32_t> cps, core::TokenIds& out,
                       MergeBuffers& scratch) {
  if (t.options.ignore_merges) {
    scratch.word.clear();
    append_byte_level(cps, scratch.word);
    if (const auto id = t.token_to_id(scratch.word)) {
      out.push_back(*id);
      return;
    }
  }
  // The word's initial symbols, as ids: one per byte-level character (or its token, see
  // starting_token), unknowns and byte fallbacks.
  auto& ids = scratch.ids;
  // First the leading characters that start as one token whatever their neighbours (all of a
  // FAST string's, as a rule): one table read each.
  ids.resize(cps.size());
  std::size_t i = 0;
  for (const std::size_t known = t.char_ids.size(); i < cps.size(); ++i) {
    const char32_t cp = cps[i];
    if (cp >= known || t.char_ids[cp] < 0) break;
    ids[i] = static_cast<std::uint32_t>(t.char_ids[cp]);
  }
  ids.resize(i);
  // A pending unknown (model.rs's `unk`), flushed before the next known character or at the
  // end; with fuse_unk, consecutive unknowns stay one.
  bool pending = false;
  bool all_bytes = true;   // every symbol is a byte-level character's token (no unk, no fallback)
  bool lone_lead = false;  // a symbol is the lead byte of a two-byte character on its own
  char buf[4];
  // The last byte of the previous character while it is a known byte (kNoByte at the start,
  // kUnknownByte after a character whose last byte is not in the vocabulary).
  std::int32_t last_byte = BpeTables::kNoByte;
  if (i > 0) last_byte = last_utf8_byte(cps[i - 1]);
  for (; i < cps.size(); ++i) {
    const char32_t cp = cps[i];
    // A character whose bytes merge into one token here starts as that token (see
    // build_char_ids): the merges it skips are the ones its bytes would take anyway.
    if (const auto id =
            t.starting_token(cp, last_byte, i + 1 < cps.size() ? cps[i + 1] : BpeTables::kNoNext);
        id >= 0) {
      if (pending) ids.push_back(static_cast<std::uint32_t>(*t.unk_id));
      pending = false;
      ids.push_back(static_cast<std::uint32_t>(id));
      last_byte = last_utf8_byte(cp);
      continue;
    }
    const std::size_t n = encode_utf8(cp, buf);
    const auto final_byte = static_cast<std::uint8_t>(buf[n - 1]);
    last_byte = t.byte_ids[final_byte] >= 0 ? static_cast<std::int32_t>(final_byte)
                                            : BpeTables::kUnknownByte;
    for (std::size_t k = 0; k < n; ++k) {
      const auto b = static_cast<std::uint8_t>(buf[k]);
      const core::TokenId id = t.byte_ids[b];
      if (id >= 0) {
        if (pending) ids.push_back(static_cast<std::uint32_t>(*t.unk_id));
        pending = false;
        ids.push_back(static_cast<std::uint32_t>(id));
        lone_lead |= is_two_byte_lead(b);
        continue;
      }
      if (t.options.byte_fallback && t.fallback_count[b] > 0) {
        all_bytes = false;
        for (std::uint8_t f = 0; f < t.fallback_count[b]; ++f) {
          ids.push_back(static_cast<std::uint32_t>(t.fallback_ids[b][f]));
        }
        continue;
      }
      if (!t.unk_id) continue;  // no unk token: the character is dropped silently
      all_bytes = false;
      if (!(pending && t.options.fuse_unk)) {
        if (pending) ids.push_back(static_cast<std::uint32_t>(*t.unk_id));
        pending = true;
      }
    }
  }
  if (pending) ids.push_back(static_cast<std::uint32_t>(*t.unk_id));
  if (ids.size() >= 2 && all_bytes) {
    merge_bytes(t, scratch, lone_lead, out);
    return;
  }
  to_symbols(ids, scratch.symbols);
  if (ids.size() >= 2) merge_all(t, scratch.symbols, scratch.queue);
  append_symbols(scratch.symbols, out);
}

}  // namespace lrft::tokenizer::detail
