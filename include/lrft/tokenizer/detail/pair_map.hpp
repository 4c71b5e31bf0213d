#pragma once
/// \file
/// An open-addressing hash map from a pair of token ids to a merge's (rank, result id), the
/// BPE encoder's hot lookup (Hugging Face keeps the same map as a HashMap<Pair, (u32, u32)>).

#include <cstddef>
#include <cstdint>
#include <vector>

namespace lrft::tokenizer::detail {

/// A merge rule's rank and the id of the token it produces.
struct MergeValue {
  std::uint32_t rank = 0;  ///< Position of the merge in the merges list (lower merges first).
  std::uint32_t id = 0;    ///< The merged token's id.
};

/// Linear-probing map (a, b) -> MergeValue with a fixed capacity chosen up front. Each slot
/// holds its key and value together (16 bytes, four to a cache line), so a lookup that misses
/// the cache costs one line, not two.
///
/// In front of the slots sits a one-hash Bloom filter of at least 16 bits per entry and at
/// least 16 KiB: most pairs an encoder asks about have no merge, and for those the filter
/// answers from L1 instead of a probe of the slots that misses the cache and ends at an
/// unpredictable place (what it saves: docs/tokenizer.md).
class PairMap {
 public:
  /// Empties the map and sizes it for `count` entries (load factor at most 1/2).
  void reset(std::size_t count) {
    std::size_t capacity = 16;
    bits_ = 4;
    while (capacity < 2 * count) {
      capacity *= 2;
      ++bits_;
    }
    slots_.assign(capacity, Slot{});
    size_ = 0;
    filter_bits_ = kMinFilterBits;
    while ((std::size_t{1} << filter_bits_) < kFilterBitsPerEntry * count) ++filter_bits_;
    filter_.assign((std::size_t{1} << filter_bits_) / 64, 0);
  }

  /// Inserts or overwrites the value of (a, b); at most `count` distinct keys (see reset).
  void insert_or_assign(std::uint32_t a, std::uint32_t b, MergeValue value) {
    const std::uint64_t k = key(a, b);
    std::size_t slot = home(k);
    while (slots_[slot].key != kEmpty && slots_[slot].key != k)
      slot = (slot + 1) & (slots_.size() - 1);
    if (slots_[slot].key == kEmpty) ++size_;
    slots_[slot] = Slot{k, value};
    const std::size_t bit = filter_bit(k);
    filter_[bit / 64] |= std::uint64_t{1} << (bit % 64);
  }

  /// The value of (a, b), or nullptr.
  [[nodiscard]] const MergeValue* find(std::uint32_t a, std::uint32_t b) const noexcept {
    if (slots_.empty()) return nullptr;
    const std::uint64_t k = key(a, b);
    if (const std::size_t bit = filter_bit(k); (filter_[bit / 64] >> (bit % 64) & 1) == 0)
      return nullptr;
    std::size_t slot = home(k);
    while (true) {
      const Slot& s = slots_[slot];
      if (s.key == k) return &s.value;
      if (s.key == kEmpty) return nullptr;
      slot = (slot + 1) & (slots_.size() - 1);
    }
  }

  /// The number of keys.
  [[nodiscard]] std::size_t size() const noexcept { return size_; }

 private:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};
  struct Slot {
    std::uint64_t key = kEmpty;
    MergeValue value;
  };
  static std::uint64_t key(std::uint32_t a, std::uint32_t b) noexcept {
    return (std::uint64_t{a} << 32) | b;
  }
  [[nodiscard]] std::size_t home(std::uint64_t k) const noexcept {
    return static_cast<std::size_t>((k * 0x9E3779B97F4A7C15ull) >> (64 - bits_));
  }
  // The filter's bit for k: another multiplier than home's, so that the two are independent.
  [[nodiscard]] std::size_t filter_bit(std::uint64_t k) const noexcept {
    return static_cast<std::size_t>((k * 0xD6E8FEB86659FD93ull) >> (64 - filter_bits_));
  }
  static constexpr std::size_t kFilterBitsPerEntry = 16;  // about 6 % false positives
  static constexpr unsigned kMinFilterBits =
      17;  // 16 KiB at least: fewer false positives for small maps

  std::vector<Slot> slots_;
  std::vector<std::uint64_t> filter_;  // bit filter_bit(k) set for every key k
  std::size_t size_ = 0;
  unsigned bits_ = 4;
  unsigned filter_bits_ = kMinFilterBits;
};

}  // namespace lrft::tokenizer::detail
