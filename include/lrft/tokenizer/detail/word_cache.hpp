#pragma once
/// \file
/// A bounded cache from a pre-tokenized word (its code points) to the BPE ids it encodes to,
/// kept in a BpeTokenizer::Scratch. Hugging Face's BPE model keeps the same kind of cache
/// (tokenizers/src/utils/cache.rs, a bounded map from word to its tokens): FAST strings repeat
/// words heavily (runs of small coefficients), so most words of a chunk were seen before.
///
/// A word's ids depend only on the word and the tokenizer, so a hit gives exactly the ids that
/// encoding the word again would give. The cache remembers which tokenizer filled it (bind) and
/// empties itself when used with another one; when full it empties itself and starts over.

#include "lrft/core/types.hpp"

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

namespace lrft::tokenizer::detail {

/// A process-wide identity of a tokenizer's content: a copy shares it (same content), a moved-
/// from object and a rebuilt one get a fresh value, so caches filled by one never serve another.
class InstanceId {
 public:
  /// A fresh identity.
  InstanceId() noexcept : value_(next()) {}
  /// A copy has the same content, hence the same identity.
  InstanceId(const InstanceId&) noexcept = default;
  /// Takes over the identity; the moved-from object gets a fresh one.
  InstanceId(InstanceId&& other) noexcept : value_(other.value_) { other.value_ = next(); }
  /// Same as the copy constructor.
  InstanceId& operator=(const InstanceId&) noexcept = default;
  /// Same as the move constructor.
  InstanceId& operator=(InstanceId&& other) noexcept {
    value_ = other.value_;
    other.value_ = next();
    return *this;
  }
  ~InstanceId() = default;

  /// Gives this object a fresh identity (its content changed).
  void renew() noexcept { value_ = next(); }
  /// The identity; never 0.
  [[nodiscard]] std::uint64_t value() const noexcept { return value_; }

 private:
  static std::uint64_t next() noexcept {
    static std::atomic<std::uint64_t> counter{0};
    return counter.fetch_add(1, std::memory_order_relaxed) + 1;
  }
  std::uint64_t value_;
};

/// Word -> ids, open addressing over a power-of-two table that grows up to the capacity.
class WordCache {
 public:
  /// Words longer than this many code points are not cached (Hugging Face caches short words
  /// only too; FAST's long words are runs unique to their chunk).
  static constexpr std::size_t kMaxWordLength = 64;
  /// The default number of words held before the cache empties itself.
  static constexpr std::size_t kDefaultCapacity = 8192;

  /// Empties the cache when `owner` (a tokenizer's InstanceId value) is not the one that filled it.
  void bind(std::uint64_t owner) {
    if (owner == owner_) return;
    clear();
    owner_ = owner;
  }

  /// Sets how many words it holds before emptying itself (at least 1); empties it.
  void set_capacity(std::size_t words) {
    capacity_ = words < 1 ? 1 : words;
    slots_.clear();
    clear();
  }

  /// The number of words it holds before emptying itself.
  [[nodiscard]] std::size_t capacity() const noexcept { return capacity_; }
  /// The number of words held.
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  /// How many times it emptied itself because it was full.
  [[nodiscard]] std::uint64_t evictions() const noexcept { return evictions_; }

  /// Forgets every word, keeping the storage.
  void clear() noexcept {
    for (Slot& s : slots_) s.key_len = 0;
    keys_.clear();
    ids_.clear();
    size_ = 0;
  }

  /// The hash of a word.
  [[nodiscard]] static std::uint64_t hash(std::span<const char32_t> word) noexcept {
    std::uint64_t h = 0x9E3779B97F4A7C15ull ^ word.size();
    for (const char32_t c : word) h = (h ^ static_cast<std::uint64_t>(c)) * 0x100000001B3ull;
    return h ^ (h >> 29);
  }

  /// Whether `word` (with hash `h`) is cached; if so `ids` is set to its ids (possibly none:
  /// a word whose characters are all missing from the vocabulary encodes to nothing).
  [[nodiscard]] bool find(std::span<const char32_t> word, std::uint64_t h,
                          std::span<const core::TokenId>& ids) const noexcept {
    if (slots_.empty()) return false;
    const std::size_t mask = slots_.size() - 1;
    for (std::size_t i = static_cast<std::size_t>(h) & mask;; i = (i + 1) & mask) {
      const Slot& s = slots_[i];
      if (s.key_len == 0) return false;
      if (s.hash == h && s.key_len == word.size() &&
          std::memcmp(keys_.data() + s.key_begin, word.data(), word.size() * sizeof(char32_t)) ==
              0) {
        ids = std::span<const core::TokenId>(ids_.data() + s.ids_begin, s.ids_len);
        return true;
      }
    }
  }

  /// Remembers that `word` (hash `h`, not cached yet, 1..kMaxWordLength code points) encodes
  /// to `ids`; empties the cache first when it is full.
  void insert(std::span<const char32_t> word, std::uint64_t h, std::span<const core::TokenId> ids) {
    if (word.empty() || word.size() > kMaxWordLength || ids.size() > 0xFFFF) return;
    if (size_ >= capacity_) {
      clear();
      ++evictions_;
    }
    if (2 * (size_ + 1) > slots_.size()) grow();
    const std::size_t mask = slots_.size() - 1;
    std::size_t i = static_cast<std::size_t>(h) & mask;
    while (slots_[i].key_len != 0) i = (i + 1) & mask;
    slots_[i] =
        Slot{h, static_cast<std::uint32_t>(keys_.size()), static_cast<std::uint32_t>(ids_.size()),
             static_cast<std::uint16_t>(word.size()), static_cast<std::uint16_t>(ids.size())};
    keys_.insert(keys_.end(), word.begin(), word.end());
    ids_.insert(ids_.end(), ids.begin(), ids.end());
    ++size_;
  }

 private:
  struct Slot {
    std::uint64_t hash = 0;
    std::uint32_t key_begin = 0;
    std::uint32_t ids_begin = 0;
    std::uint16_t key_len = 0;  // 0: empty slot (cached words are never empty)
    std::uint16_t ids_len = 0;
  };

  // Doubles the table (at least 64 slots, at most twice the capacity rounded up) and rehashes.
  void grow() {
    std::size_t limit = 64;
    while (limit < 2 * capacity_) limit *= 2;
    std::size_t size = slots_.empty() ? 64 : 2 * slots_.size();
    if (size > limit) size = limit;
    if (size <= slots_.size()) return;
    std::vector<Slot> old(size);
    old.swap(slots_);
    const std::size_t mask = slots_.size() - 1;
    for (const Slot& s : old) {
      if (s.key_len == 0) continue;
      std::size_t i = static_cast<std::size_t>(s.hash) & mask;
      while (slots_[i].key_len != 0) i = (i + 1) & mask;
      slots_[i] = s;
    }
  }

  std::vector<Slot> slots_;
  std::vector<char32_t> keys_;
  std::vector<core::TokenId> ids_;
  std::size_t size_ = 0;
  std::size_t capacity_ = kDefaultCapacity;
  std::uint64_t evictions_ = 0;
  std::uint64_t owner_ = 0;
};

}  // namespace lrft::tokenizer::detail
