#pragma once
/// \file
/// The work queue of the BPE encoder's rank-bucket merge loop: one bucket of symbol positions
/// per merge rank, and a two-level bitmap of the non-empty buckets, so that the lowest
/// non-empty rank is found with a few bit scans and every push is O(1). A bucket is a list
/// through one pool of nodes per word, so a push touches one 4-byte head per rank and the
/// word's own small pool (a vector per rank spread the positions over as many allocations).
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
  /// Sizes the buckets for ranks 0 .. `ranks` - 1; every bucket is empty afterwards. A warm
  /// instance allocates nothing.
  void prepare(std::size_t ranks) {
    if (dirty_ || ranks > heads_.size()) {
      heads_.assign(std::max(ranks, heads_.size()), kNone);
      level0_.assign((heads_.size() + 63) / 64, 0);
      level1_.assign((level0_.size() + 63) / 64, 0);
    }
    nodes_.clear();
    dirty_ = true;
  }

  /// Marks the end of a word: every bucket has been taken and released.
  void finish() noexcept { dirty_ = false; }

  /// Adds position `pos` to the bucket of `rank`.
  void push(std::uint32_t rank, std::uint32_t pos) {
    std::int32_t& head = heads_[rank];
    if (head == kNone) {
      level0_[rank >> 6] |= std::uint64_t{1} << (rank & 63);
      level1_[rank >> 12] |= std::uint64_t{1} << ((rank >> 6) & 63);
    }
    nodes_.push_back(Node{pos, head});
    head = static_cast<std::int32_t>(nodes_.size() - 1);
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

  /// Empties the bucket of `rank` and returns its positions sorted ascending (valid until the
  /// next take; pushes meanwhile go to higher ranks only).
  [[nodiscard]] const std::vector<std::uint32_t>& take(std::uint32_t rank) {
    std::uint64_t& word = level0_[rank >> 6];
    word &= ~(std::uint64_t{1} << (rank & 63));
    if (word == 0) level1_[rank >> 12] &= ~(std::uint64_t{1} << ((rank >> 6) & 63));
    taken_.clear();
    for (std::int32_t n = heads_[rank]; n != kNone; n = nodes_[static_cast<std::size_t>(n)].next) {
      taken_.push_back(nodes_[static_cast<std::size_t>(n)].pos);
    }
    heads_[rank] = kNone;
    // Pushed mostly in increasing position, so listed mostly in decreasing position.
    if (taken_.size() > 1) {
      std::reverse(taken_.begin(), taken_.end());
      if (!std::is_sorted(taken_.begin(), taken_.end())) std::sort(taken_.begin(), taken_.end());
    }
    return taken_;
  }

 private:
  static constexpr std::int32_t kNone = -1;
  // One queued position; the nodes of a bucket form a list from its head, newest first.
  struct Node {
    std::uint32_t pos;
    std::int32_t next;
  };

  std::vector<std::int32_t> heads_;  // per rank: its newest node, or kNone when empty
  std::vector<Node> nodes_;          // every position pushed for the current word
  std::vector<std::uint32_t> taken_;
  std::vector<std::uint64_t> level0_;
  std::vector<std::uint64_t> level1_;
  bool dirty_ = false;  // a word was started and not finished (an exception left buckets in use)
};

}  // namespace lrft::tokenizer::detail
