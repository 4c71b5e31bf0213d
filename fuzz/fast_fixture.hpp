#pragma once
// The FAST tokenizer the fuzz targets decode with: fitted once per process on seeded random
// 6 x 3 chunks (a 400-token vocabulary).

#include "fuzz_target.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

namespace lrft::fuzz {

/// The fitted tokenizer.
[[nodiscard]] inline const tokenizer::FastTokenizer& fast_tokenizer() {
  static const tokenizer::FastTokenizer tok = [] {
    core::Rng rng(1);
    std::vector<core::ActionChunk> chunks;
    for (int i = 0; i < 200; ++i) {
      core::ActionChunk c(6, 3);
      for (core::Index k = 0; k < c.size(); ++k) c.data()[k] = rng.uniform(-1.0, 1.0);
      chunks.push_back(c);
    }
    return tokenizer::FastTokenizer::fit(chunks, tokenizer::FastFitOptions{.vocab_size = 400});
  }();
  return tok;
}

/// Reads the fuzz input as a little stream of values.
class Bytes {
 public:
  Bytes(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  [[nodiscard]] bool empty() const noexcept { return at_ >= size_; }
  [[nodiscard]] std::size_t left() const noexcept { return at_ < size_ ? size_ - at_ : 0; }
  /// The next byte, 0 past the end.
  std::uint8_t byte() { return at_ < size_ ? data_[at_++] : 0; }
  /// The next 16 bits, 0 past the end.
  std::uint16_t u16() {
    const std::uint16_t lo = byte();
    return static_cast<std::uint16_t>(lo | (byte() << 8));
  }
  /// The next 32 bits.
  std::uint32_t u32() {
    const std::uint32_t lo = u16();
    return lo | (static_cast<std::uint32_t>(u16()) << 16);
  }
  /// A token id: mostly in [-4, range + 4), sometimes an extreme or raw 32-bit value.
  core::TokenId id(std::int64_t range) {
    const std::uint16_t v = u16();
    if (v == 0xFFFF) return INT32_MAX;
    if (v == 0xFFFE) return INT32_MIN;
    if (v == 0xFFFD) return static_cast<core::TokenId>(u32());
    return static_cast<core::TokenId>(static_cast<std::int64_t>(v % (range + 8)) - 4);
  }
  /// A double: mostly small values, sometimes NaN, an infinity or raw 64 bits.
  double number() {
    const std::uint8_t kind = byte();
    switch (kind % 16) {
      case 0:
        return std::numeric_limits<double>::quiet_NaN();
      case 1:
        return std::numeric_limits<double>::infinity();
      case 2:
        return -std::numeric_limits<double>::infinity();
      case 3: {
        std::uint64_t bits = (static_cast<std::uint64_t>(u32()) << 32) | u32();
        double v;
        std::memcpy(&v, &bits, sizeof v);
        return v;
      }
      default:
        return (static_cast<double>(u16()) - 32768.0) / 16384.0;
    }
  }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t at_ = 0;
};

}  // namespace lrft::fuzz
