#pragma once
/// \file
/// The vocabulary's index, token text -> id (BpeTables::vocab): an open-addressing table of ids
/// into the token list, which it does not copy. A std::unordered_map<std::string, id> kept a
/// second copy of every token in a node of its own (a 2,048-token FAST vocabulary: 2,048
/// allocations and about 160 KiB at load); here a token costs two slots of 8 bytes, each an id
/// and 32 bits of its token's hash, so that a probe compares text only where those bits agree.

#include "lrft/core/types.hpp"

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::tokenizer::detail {

class VocabIndex {
 public:
  /// Indexes `tokens` (the id of a token is its position), which must have fewer than 2^31
  /// entries; returns the id of the first token equal to an earlier one, or -1 when all differ.
  core::TokenId build(const std::vector<std::string>& tokens) {
    std::size_t capacity = 16;
    while (capacity < 2 * tokens.size()) capacity *= 2;
    slots_.assign(capacity, Slot{});
    for (std::size_t i = 0; i < tokens.size(); ++i) {
      const std::uint64_t h = hash(tokens[i]);
      std::size_t s = static_cast<std::size_t>(h) & (capacity - 1);
      for (; slots_[s].id != kEmpty; s = (s + 1) & (capacity - 1)) {
        if (slots_[s].tag == tag(h) && tokens[slots_[s].id] == tokens[i])
          return static_cast<core::TokenId>(i);
      }
      slots_[s] = Slot{static_cast<std::uint32_t>(i), tag(h)};
    }
    return -1;
  }

  /// The id of `token` in `tokens`, the list build() indexed, or -1.
  [[nodiscard]] core::TokenId find(std::string_view token,
                                   const std::vector<std::string>& tokens) const noexcept {
    if (slots_.empty()) return -1;
    const std::uint64_t h = hash(token);
    const std::size_t mask = slots_.size() - 1;
    for (std::size_t s = static_cast<std::size_t>(h) & mask; slots_[s].id != kEmpty;
         s = (s + 1) & mask) {
      if (slots_[s].tag == tag(h) && tokens[slots_[s].id] == token)
        return static_cast<core::TokenId>(slots_[s].id);
    }
    return -1;
  }

 private:
  static constexpr std::uint32_t kEmpty = 0xFFFFFFFF;  // past any id
  struct Slot {
    std::uint32_t id = kEmpty;
    std::uint32_t tag = 0;  // the high 32 bits of the token's hash
  };
  static std::uint64_t hash(std::string_view s) noexcept {
    return std::hash<std::string_view>{}(s);
  }
  static std::uint32_t tag(std::uint64_t h) noexcept { return static_cast<std::uint32_t>(h >> 32); }

  std::vector<Slot> slots_;
};

}  // namespace lrft::tokenizer::detail
