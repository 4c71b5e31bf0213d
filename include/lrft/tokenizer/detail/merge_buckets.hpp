#pragma once
/// \file
/// The work queue of the BPE encoder's rank-bucket merge loop: one bucket (a vector) of symbol
/// positions per merge rank, and a two-level bitmap of the non-empty buckets, so that the
/// lowest non-empty rank is found with a few bit scans and every push is O(1).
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
  /// Sizes the buckets for ranks 0 .. `ranks` - 1; every bucket is empty afterwards. The
  /// buckets keep their capacity from word to word, so a warm instance allocates nothing.
  void prepare(std::size_t ranks) {
    if (dirty_ || ranks > buckets_.size()) {
      if (ranks > buckets_.size()) buckets_.resize(ranks);
      for (auto& b : buckets_) b.clear();
      level0_.assign((buckets_.size() + 63) / 64, 0);
      level1_.assign((level0_.size() + 63) / 64, 0);
    }
    dirty_ = true;
  }

  /// Marks the end of a word: every bucket has been taken and released.
  void finish() noexcept { dirty_ = false; }

  /// Adds position `pos` to the bucket of `rank`.
  void push(std::uint32_t rank, std::uint32_t pos) {
    auto& b = buckets_[rank];
    if (b.empty()) {
      level0_[rank >> 6] |= std::uint64_t{1} << (rank & 63);
      level1_[rank >> 12] |= std::uint64_t{1} << ((rank >> 6) & 63);
    }
    b.push_back(pos);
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

  /// The positions of `rank`, sorted ascending, marked as taken: the caller reads them in
  /// place (pushes meanwhile go to higher ranks only) and then calls release(rank).
  [[nodiscard]] const std::vector<std::uint32_t>& take(std::uint32_t rank) {
    auto& b = buckets_[rank];
    std::uint64_t& word = level0_[rank >> 6];
    word &= ~(std::uint64_t{1} << (rank & 63));
    if (word == 0) level1_[rank >> 12] &= ~(std::uint64_t{1} << ((rank >> 6) & 63));
    // Pushed mostly in increasing position; sort only when needed.
    if (!std::is_sorted(b.begin(), b.end())) std::sort(b.begin(), b.end());
    return b;
  }

  /// Empties the bucket of `rank` after take(rank).
  void release(std::uint32_t rank) noexcept { buckets_[rank].clear(); }

 private:
  std::vector<std::vector<std::uint32_t>> buckets_;
  std::vector<std::uint64_t> level0_;
  std::vector<std::uint64_t> level1_;
  bool dirty_ = false;  // a word was started and not finished (an exception left buckets in use)
};

}  // namespace lrft::tokenizer::detail
