#pragma once
/// \file
/// The work queue of the BPE encoder's rank-bucket merge loop: one bucket of symbol positions
/// per merge rank, and a two-level bitmap of the non-empty buckets, so that the lowest
/// non-empty rank is found with a few bit scans and every push is O(1).
///
/// It serves tokenizers whose merges are "monotone" (every merge's parts are produced only by
/// merges of lower rank, as every trained vocabulary's are): there, merging a pair of rank r
/// only creates pairs of rank above r, so the ranks are consumed in increasing order and each
/// bucket is complete when its turn comes. Between words every bucket is empty again.

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace lrft::tokenizer::detail {

/// Buckets of positions keyed by merge rank (see the file comment).
class MergeBuckets {
 public:
  /// Sizes the buckets for ranks 0 .. `ranks` - 1; every bucket is empty afterwards.
  void prepare(std::size_t ranks) {
    if (dirty_ || ranks > heads_.size()) {
      heads_.assign(std::max(ranks, heads_.size()), Bucket{});
      level0_.assign((heads_.size() + 63) / 64, 0);
      level1_.assign((level0_.size() + 63) / 64, 0);
      entries_.clear();
    }
    dirty_ = true;
  }

  /// Marks the end of a word: every bucket has been taken.
  void finish() noexcept {
    entries_.clear();
    dirty_ = false;
  }

  /// Adds position `pos` to the bucket of `rank`.
  void push(std::uint32_t rank, std::uint32_t pos) {
    const auto index = static_cast<std::int32_t>(entries_.size());
    entries_.push_back(Entry{pos, -1});
    Bucket& b = heads_[rank];
    if (b.head < 0) {
      b.head = index;
      level0_[rank >> 6] |= std::uint64_t{1} << (rank & 63);
      level1_[rank >> 12] |= std::uint64_t{1} << ((rank >> 6) & 63);
    } else {
      entries_[static_cast<std::size_t>(b.tail)].next = index;
    }
    b.tail = index;
  }

  /// The lowest non-empty rank at or above `from`, or -1 when there is none.
  [[nodiscard]] std::int64_t next_rank(std::uint32_t from) const noexcept {
    std::size_t word = from >> 6;
    if (word >= level0_.size()) return -1;
    const std::uint64_t here = level0_[word] & (~std::uint64_t{0} << (from & 63));
    if (here != 0) return static_cast<std::int64_t>(word * 64 + static_cast<std::size_t>(std::countr_zero(here)));
    // The next non-empty level-0 word after `word`, through level 1.
    ++word;
    std::size_t group = word >> 6;
    if (group >= level1_.size()) return -1;
    std::uint64_t bits = (word & 63) == 0 ? level1_[group] : level1_[group] & (~std::uint64_t{0} << (word & 63));
    while (bits == 0) {
      if (++group >= level1_.size()) return -1;
      bits = level1_[group];
    }
    const std::size_t w = group * 64 + static_cast<std::size_t>(std::countr_zero(bits));
    return static_cast<std::int64_t>(w * 64 + static_cast<std::size_t>(std::countr_zero(level0_[w])));
  }

  /// Empties the bucket of `rank` into `positions` (cleared first), sorted ascending.
  void take(std::uint32_t rank, std::vector<std::uint32_t>& positions) {
    positions.clear();
    Bucket& b = heads_[rank];
    for (std::int32_t i = b.head; i >= 0; i = entries_[static_cast<std::size_t>(i)].next) {
      positions.push_back(entries_[static_cast<std::size_t>(i)].pos);
    }
    b = Bucket{};
    std::uint64_t& word = level0_[rank >> 6];
    word &= ~(std::uint64_t{1} << (rank & 63));
    if (word == 0) level1_[rank >> 12] &= ~(std::uint64_t{1} << ((rank >> 6) & 63));
    // Pushed mostly in increasing position; sort only when needed.
    if (!std::is_sorted(positions.begin(), positions.end())) std::sort(positions.begin(), positions.end());
  }

 private:
  struct Bucket {
    std::int32_t head = -1;
    std::int32_t tail = -1;
  };
  struct Entry {
    std::uint32_t pos;
    std::int32_t next;
  };

  std::vector<Bucket> heads_;
  std::vector<Entry> entries_;
  std::vector<std::uint64_t> level0_;
  std::vector<std::uint64_t> level1_;
  bool dirty_ = false;  // a word was started and not finished (an exception left buckets in use)
};

}  // namespace lrft::tokenizer::detail
