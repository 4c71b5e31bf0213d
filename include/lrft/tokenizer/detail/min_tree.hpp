#pragma once
/// \file
/// A tournament tree over n 64-bit keys: the smallest key in O(1), a key changed in
/// O(log n). The BPE encoder keeps one key per symbol of the word being merged, (rank << 32 |
/// position) of the pair that starts there, so the smallest key is the pair that Hugging Face's
/// priority queue would merge next: the lowest rank, and of equal ranks the leftmost
/// (detail/bpe_merge.hpp, merge_bytes).
///
/// Each node holds the smallest key of its 8 children, so a level is 8 times shorter than the
/// one below and a change walks up one block of 8 per level, stopping where a node's value
/// stays the same. A block of 8 keys is 64 bytes, about a cache line; for the few hundred
/// symbols of a long FAST word the tree has three levels above the keys.

#include "lrft/core/assert.hpp"

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace lrft::tokenizer::detail {

/// Tournament tree of 64-bit keys (see the file comment); kEmpty is larger than every key.
class MinTree {
 public:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};  ///< No key.
  static constexpr std::size_t kFanout = 8;  ///< Children per node (block_min is written for 8).

  /// Sizes the tree for `n` keys and returns them to be filled (all kEmpty); call build() once
  /// they are. A warm tree allocates nothing for sizes it has held before.
  [[nodiscard]] std::span<std::uint64_t> assign(std::size_t n) {
    levels_ = 0;
    std::size_t size = round_up(std::max<std::size_t>(n, 1));
    std::size_t offset = 0;
    while (true) {
      LRFT_ASSERT(levels_ < offsets_.size(), "MinTree: too many levels");
      offsets_[levels_++] = offset;
      offset += size;
      if (size == 1) break;
      size = size / kFanout == 1 ? 1 : round_up(size / kFanout);
    }
    nodes_.assign(offset, kEmpty);
    return {nodes_.data(), n};
  }

  /// Computes the levels above the keys from the keys.
  void build() noexcept {
    for (std::size_t l = 1; l < levels_; ++l) {
      const std::uint64_t* below = nodes_.data() + offsets_[l - 1];
      std::uint64_t* level = nodes_.data() + offsets_[l];
      const std::size_t blocks = (offsets_[l] - offsets_[l - 1]) / kFanout;
      for (std::size_t b = 0; b < blocks; ++b) level[b] = block_min(below + b * kFanout);
    }
  }

  /// Sets key `i` (below the n of assign) to `key` (kEmpty to remove it).
  void set(std::size_t i, std::uint64_t key) noexcept {
    const std::uint64_t old = nodes_[i];
    nodes_[i] = key;
    if (key <= old) {
      // Lower: each ancestor takes the key while it is smaller.
      for (std::size_t l = 1; l < levels_; ++l) {
        i /= kFanout;
        std::uint64_t& node = nodes_[offsets_[l] + i];
        if (node <= key) return;
        node = key;
      }
      return;
    }
    // Higher: only the ancestors that held the old key change, each to its block's minimum.
    for (std::size_t l = 1; l < levels_; ++l) {
      const std::size_t block = i / kFanout;
      std::uint64_t& node = nodes_[offsets_[l] + block];
      if (node != old) return;
      node = block_min(nodes_.data() + offsets_[l - 1] + block * kFanout);
      i = block;
    }
  }

  /// Key `i`.
  [[nodiscard]] std::uint64_t key(std::size_t i) const noexcept { return nodes_[i]; }

  /// The smallest key, or kEmpty when there is none.
  [[nodiscard]] std::uint64_t min() const noexcept { return nodes_[offsets_[levels_ - 1]]; }

 private:
  static std::size_t round_up(std::size_t n) noexcept {
    return (n + kFanout - 1) / kFanout * kFanout;
  }
  static std::uint64_t block_min(const std::uint64_t* block) noexcept {
    static_assert(kFanout == 8);
    // Pairwise, so that the minimum is three comparisons deep instead of seven
    // (docs/tokenizer.md).
    const std::uint64_t a = std::min(block[0], block[1]);
    const std::uint64_t b = std::min(block[2], block[3]);
    const std::uint64_t c = std::min(block[4], block[5]);
    const std::uint64_t d = std::min(block[6], block[7]);
    return std::min(std::min(a, b), std::min(c, d));
  }

  std::vector<std::uint64_t> nodes_;       // the levels one after the other, the keys first
  std::array<std::size_t, 24> offsets_{};  // where each level starts in nodes_ (8^23 > 2^64)
  std::size_t levels_ = 0;
};

}  // namespace lrft::tokenizer::detail
