// CacheAlignedVector (lrft/core/detail/cache_aligned.hpp): storage on a 64-byte boundary at every
// size and element type, kept through growth, copies and moves, whatever the flags the test is
// compiled with (Eigen's aligned_allocator gives 16 bytes without -mavx); a size past the address
// space is refused as std::vector's own allocator refuses it.
#include <lrft/core/detail/cache_aligned.hpp>

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <new>
#include <utility>

namespace lrft::core::cache_aligned_test {
namespace {

using detail::CacheAlignedAllocator;
using detail::CacheAlignedVector;
using detail::kCacheLine;

template <typename T>
bool on_a_cache_line(const CacheAlignedVector<T>& v) {
  return reinterpret_cast<std::uintptr_t>(v.data()) % kCacheLine == 0;
}

TEST(CacheAligned, StorageStartsOnACacheLineAtEverySize) {
  for (std::size_t n = 1; n <= 300; ++n) {
    const CacheAlignedVector<double> d(n, 1.5);
    const CacheAlignedVector<char> c(n, 'x');
    const CacheAlignedVector<std::array<char, 3>> odd(n);
    EXPECT_TRUE(on_a_cache_line(d)) << n;
    EXPECT_TRUE(on_a_cache_line(c)) << n;
    EXPECT_TRUE(on_a_cache_line(odd)) << n;
  }
}

TEST(CacheAligned, GrowthCopiesAndMovesKeepTheAlignmentAndTheValues) {
  CacheAlignedVector<double> v;
  for (int i = 0; i < 1000; ++i) {
    v.push_back(i);
    ASSERT_TRUE(on_a_cache_line(v)) << i;
  }
  CacheAlignedVector<double> copy = v;
  EXPECT_TRUE(on_a_cache_line(copy));
  EXPECT_EQ(copy, v);
  copy.assign(37, -2.0);
  EXPECT_TRUE(on_a_cache_line(copy));
  const CacheAlignedVector<double> moved = std::move(v);
  EXPECT_TRUE(on_a_cache_line(moved));
  ASSERT_EQ(moved.size(), 1000U);
  EXPECT_EQ(moved[999], 999.0);
}

TEST(CacheAligned, RefusesASizePastTheAddressSpace) {
  CacheAlignedAllocator<double> allocator;
  EXPECT_THROW((void)allocator.allocate(static_cast<std::size_t>(-1) / 4),
               std::bad_array_new_length);
}

}  // namespace
}  // namespace lrft::core::cache_aligned_test
