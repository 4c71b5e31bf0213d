#pragma once
/// \file
/// A std::vector whose storage starts on a cache line (64 bytes, also the width of an AVX-512
/// register), whatever the flags the program is compiled with. Eigen's aligned_allocator aligns
/// to EIGEN_MAX_ALIGN_BYTES, 16 bytes without -mavx: the DCT kernels' padded bases
/// (tokenizer/detail/dct_bases.hpp), read a whole register at a time, then had every 64-byte
/// load split over two cache lines whenever the allocation happened not to start on one.

#include <cstddef>
#include <limits>
#include <new>
#include <vector>

namespace lrft::core::detail {

/// The alignment of CacheAlignedVector's storage, in bytes.
inline constexpr std::size_t kCacheLine = 64;

/// An allocator of storage aligned to kCacheLine (aligned operator new).
template <typename T>
struct CacheAlignedAllocator {
  using value_type = T;

  CacheAlignedAllocator() noexcept = default;
  template <typename U>
  CacheAlignedAllocator(const CacheAlignedAllocator<U>& /*other*/) noexcept {}

  [[nodiscard]] T* allocate(std::size_t n) {
    if (n > std::numeric_limits<std::size_t>::max() / sizeof(T)) throw std::bad_array_new_length();
    return static_cast<T*>(::operator new (n * sizeof(T), std::align_val_t{kCacheLine}));
  }
  void deallocate(T* p, std::size_t /*n*/) noexcept {
    ::operator delete (p, std::align_val_t{kCacheLine});
  }

  template <typename U>
  bool operator==(const CacheAlignedAllocator<U>& /*other*/) const noexcept {
    return true;
  }
};

/// A std::vector whose data() is a multiple of kCacheLine.
template <typename T>
using CacheAlignedVector = std::vector<T, CacheAlignedAllocator<T>>;

}  // namespace lrft::core::detail
