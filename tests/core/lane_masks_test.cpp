// The masks of a register's first n doubles (lrft/core/detail/lane_masks.hpp), which the DCT and
// quantization kernels load and store a column's last register with: the first n lanes set and
// no other, for n below, inside and past the register's width, on each instruction set this
// machine has.
#include <lrft/core/detail/lane_masks.hpp>

#include <gtest/gtest.h>

#include <array>
#include <cstdint>

namespace lrft::core::lane_masks_test {
namespace {

#if defined(LRFT_X86_KERNELS)

// The lanes of first_doubles_avx2(n), each all ones or zero (stored from the AVX2 function
// itself, so that no vector crosses to code compiled without AVX).
LRFT_TARGET_AVX2 std::array<std::int64_t, 4> avx2_lanes(std::int64_t n) {
  std::array<std::int64_t, 4> lanes{};
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(lanes.data()), detail::first_doubles_avx2(n));
  return lanes;
}

LRFT_TARGET_AVX512 unsigned avx512_mask(std::int64_t n) {
  return detail::first_doubles_avx512(n);
}

TEST(LaneMasks, Avx2SetsTheFirstNLanes) {
  if (detected_isa() < Isa::avx2) GTEST_SKIP() << "this CPU has no AVX2";
  for (std::int64_t n = -3; n <= 7; ++n) {
    const auto lanes = avx2_lanes(n);
    for (std::int64_t lane = 0; lane < 4; ++lane) {
      EXPECT_EQ(lanes[static_cast<std::size_t>(lane)], lane < n ? -1 : 0)
          << "n = " << n << ", lane " << lane;
    }
  }
}

TEST(LaneMasks, Avx512SetsTheFirstNBits) {
  if (detected_isa() < Isa::avx512) GTEST_SKIP() << "this CPU has no AVX-512";
  for (std::int64_t n = -3; n <= 11; ++n) {
    const unsigned expected = n <= 0 ? 0u : n >= 8 ? 0xFFu : (1u << n) - 1u;
    EXPECT_EQ(avx512_mask(n), expected) << "n = " << n;
  }
  EXPECT_EQ(avx512_mask(INT64_MIN), 0u);
  EXPECT_EQ(avx512_mask(INT64_MAX), 0xFFu);
}

#endif  // LRFT_X86_KERNELS

}  // namespace
}  // namespace lrft::core::lane_masks_test
