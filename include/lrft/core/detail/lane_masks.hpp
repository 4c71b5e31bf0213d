#pragma once
/// \file
/// The masks of a vector register's first n doubles, with which the x86-64 kernels load and
/// store the last, partial register of a column (the DCT's, detail/dct_kernels.hpp and
/// detail/dct_avx512.hpp of the tokenizer, and the quantization's, detail/quantize_kernels.hpp).
/// Compiled for their instruction set whatever the program's flags (lrft/core/cpu.hpp), on
/// x86-64 only.

#include "lrft/core/cpu.hpp"

#if defined(LRFT_X86_KERNELS)
#include <immintrin.h>

#include <cstdint>

namespace lrft::core::detail {

/// AVX2: all ones in each of the first n of four 64-bit lanes (for _mm256_maskload_pd and
/// _mm256_maskstore_pd), none for n <= 0, all four from n = 4.
LRFT_TARGET_AVX2 inline __m256i first_doubles_avx2(std::int64_t n) noexcept {
  return _mm256_cmpgt_epi64(_mm256_set1_epi64x(n), _mm256_setr_epi64x(0, 1, 2, 3));
}

/// AVX-512: the mask of the first n of eight doubles, none for n <= 0, all eight from n = 8.
LRFT_TARGET_AVX512 inline __mmask8 first_doubles_avx512(std::int64_t n) noexcept {
  return static_cast<__mmask8>(n >= 8 ? 0xFF : n <= 0 ? 0 : (1u << n) - 1);
}

}  // namespace lrft::core::detail

#endif  // LRFT_X86_KERNELS
