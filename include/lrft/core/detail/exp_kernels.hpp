#pragma once
/// \file
/// exp of an array of doubles, chosen at run time by core::active_isa() (lrft/core/cpu.hpp):
/// SSE2 (two lanes), AVX2 (four) or AVX-512 (eight), the same bits on every path. The GRPO
/// loss's token kernel takes its ratios and its KL estimator's exponentials from here, a tile of
/// tokens at a time (rl/detail/grpo_loss_kernel.hpp).
///
/// Without a division, and with the scaling done by exponent arithmetic:
///
///     x' = min(max(x, -746), 710)               (NaN stays NaN)
///     n  = round(x' / ln 2)                      (adding and subtracting 1.5 * 2^52)
///     r  = x' - n C1 - n C2                      (Cody-Waite, ln 2 = C1 + C2, n C1 exact)
///     p  = the degree-11 Chebyshev interpolant of exp on [-ln 2 / 2, ln 2 / 2] at r (Horner)
///     exp(x) = p * 2^h * 2^(n - h),  h = round(n / 2)  (both factors normal; each product
///                                                       exact unless the result is subnormal)
///
/// p's relative error is 4.2e-18 (0.02 ulp); with the rounding of its evaluation the result is
/// within 1 ulp of exp(x) for every finite x: +inf above ln(DBL_MAX) = 709.78, a subnormal or
/// +0 below -708.4, +inf for +inf, +0 for -inf, NaN for NaN.
///
/// Same bits everywhere: every path does the same operations in the same order, each product
/// and sum rounded on its own. No path uses a fused multiply-add, which the SSE2 path has not
/// got (std::fma in software would cost more than the rest of the kernel), and a compiler that
/// may contract a product and a sum into one (GCC in functions compiled for FMA, or any
/// function of a -march=native build) is kept from it by an empty asm that takes each product
/// as it was rounded (`rounded`). These are also the bits that Eigen's SSE2 packets gave the
/// loss before (its multiply-add is a product and a sum there).

#include "lrft/core/cpu.hpp"

#if defined(LRFT_X86_KERNELS)
#include <immintrin.h>
#endif

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace lrft::core::detail {

namespace exp_kernels {

inline constexpr double kLowest = -746.0;  // exp rounds to +0 below, for every rounding
inline constexpr double kHighest = 710.0;  // exp overflows above
inline constexpr double kLog2e = 1.4426950408889634074;
inline constexpr double kRoundShifter = 6755399441055744.0;  // 1.5 * 2^52
inline constexpr double kC1 = 0.693145751953125;             // 15 significant bits
inline constexpr double kC2 = 1.42860682030941723212e-6;     // ln 2 - C1
/// 2^k for integer-valued k in [-1022, 1023]: k + 1023 lands in the low mantissa bits of
/// k + (2^52 + 1023), and a 64-bit shift by 52 moves it into the exponent field.
inline constexpr double kPow2Magic = 4503599627370496.0 + 1023.0;
/// The polynomial's coefficients, the highest degree first.
inline constexpr double kPoly[12] = {2.5110049204818658e-08,
                                     2.763265472252779e-07,
                                     2.755724088722987e-06,
                                     2.4801485441561313e-05,
                                     1.9841269890076403e-04,
                                     1.3888888952352863e-03,
                                     8.333333333319589e-03,
                                     4.166666666648795e-02,
                                     1.666666666666668e-01,
                                     5.000000000000019e-01,
                                     1.0,
                                     1.0};

/// v as it was rounded: an empty asm that the compiler cannot see through, so that it cannot
/// contract the product v into a fused multiply-add with the sum that takes it.
inline double rounded(double v) noexcept {
#if defined(LRFT_X86_KERNELS)
  asm("" : "+x"(v));
#endif
  return v;
}

/// 2^k for integer-valued k in [-1022, 1023].
inline double pow2(double k) noexcept {
  const double biased = k + kPow2Magic;
  std::uint64_t bits;
  std::memcpy(&bits, &biased, sizeof bits);
  bits <<= 52;
  double out;
  std::memcpy(&out, &bits, sizeof out);
  return out;
}

/// One lane the portable way: the same operations as the vector kernels, in the same order.
inline double exp_one(double x) noexcept {
  // std::max / std::min semantics: a NaN x passes through both.
  double xc = x < kLowest ? kLowest : x;
  xc = kHighest < xc ? kHighest : xc;
  const double n = (rounded(xc * kLog2e) + kRoundShifter) - kRoundShifter;
  double r = rounded(n * -kC1) + xc;
  r = rounded(n * -kC2) + r;
  double p = kPoly[0];
  LRFT_UNROLL
  for (int k = 1; k < 12; ++k) p = rounded(p * r) + kPoly[k];
  const double h = (rounded(n * 0.5) + kRoundShifter) - kRoundShifter;
  return (p * pow2(h)) * pow2(n - h);
}

/// The portable kernel (the only one off x86-64).
inline void portable(const double* x, double* y, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) y[i] = exp_one(x[i]);
}

#if defined(LRFT_X86_KERNELS)

// `rounded` and 2^k (k integer-valued, in [-1022, 1023]) for each vector width.
inline __m128d rounded(__m128d v) noexcept {
  asm("" : "+x"(v));
  return v;
}
inline __m128d pow2(__m128d k) noexcept {
  return _mm_castsi128_pd(
      _mm_slli_epi64(_mm_castpd_si128(_mm_add_pd(k, _mm_set1_pd(kPow2Magic))), 52));
}
LRFT_TARGET_AVX2 inline __m256d rounded(__m256d v) noexcept {
  asm("" : "+x"(v));
  return v;
}
LRFT_TARGET_AVX2 inline __m256d pow2(__m256d k) noexcept {
  return _mm256_castsi256_pd(
      _mm256_slli_epi64(_mm256_castpd_si256(_mm256_add_pd(k, _mm256_set1_pd(kPow2Magic))), 52));
}
// (The masked forms of max, min and the shift below: GCC 12 warns of a maybe-uninitialized
// operand in the unmasked ones when they are compiled through a target attribute.)
LRFT_TARGET_AVX512 inline __m512d rounded(__m512d v) noexcept {
  asm("" : "+v"(v));
  return v;
}
LRFT_TARGET_AVX512 inline __m512d pow2(__m512d k) noexcept {
  return _mm512_castsi512_pd(_mm512_maskz_slli_epi64(
      0xFF, _mm512_castpd_si512(_mm512_add_pd(k, _mm512_set1_pd(kPow2Magic))), 52));
}

/// The SSE2 kernel, two lanes at a time; the last odd lane by exp_one (the same bits).
inline void sse2(const double* x, double* y, std::size_t n) noexcept {
  const __m128d lowest = _mm_set1_pd(kLowest), highest = _mm_set1_pd(kHighest);
  const __m128d log2e = _mm_set1_pd(kLog2e), shifter = _mm_set1_pd(kRoundShifter);
  const __m128d neg_c1 = _mm_set1_pd(-kC1), neg_c2 = _mm_set1_pd(-kC2);
  const __m128d half = _mm_set1_pd(0.5);
  std::size_t i = 0;
  for (; i + 2 <= n; i += 2) {
    // max / min return their second operand where a lane is NaN: x's.
    const __m128d xc = _mm_min_pd(highest, _mm_max_pd(lowest, _mm_loadu_pd(x + i)));
    const __m128d nn = _mm_sub_pd(_mm_add_pd(rounded(_mm_mul_pd(xc, log2e)), shifter), shifter);
    __m128d r = _mm_add_pd(rounded(_mm_mul_pd(nn, neg_c1)), xc);
    r = _mm_add_pd(rounded(_mm_mul_pd(nn, neg_c2)), r);
    __m128d p = _mm_set1_pd(kPoly[0]);
    LRFT_UNROLL
    for (int k = 1; k < 12; ++k) p = _mm_add_pd(rounded(_mm_mul_pd(p, r)), _mm_set1_pd(kPoly[k]));
    const __m128d h = _mm_sub_pd(_mm_add_pd(rounded(_mm_mul_pd(nn, half)), shifter), shifter);
    _mm_storeu_pd(y + i, _mm_mul_pd(_mm_mul_pd(p, pow2(h)), pow2(_mm_sub_pd(nn, h))));
  }
  for (; i < n; ++i) y[i] = exp_one(x[i]);
}

/// The AVX2 kernel, four lanes at a time; the last lanes by the SSE2 kernel.
LRFT_TARGET_AVX2 inline void avx2(const double* x, double* y, std::size_t n) noexcept {
  const __m256d lowest = _mm256_set1_pd(kLowest), highest = _mm256_set1_pd(kHighest);
  const __m256d log2e = _mm256_set1_pd(kLog2e), shifter = _mm256_set1_pd(kRoundShifter);
  const __m256d neg_c1 = _mm256_set1_pd(-kC1), neg_c2 = _mm256_set1_pd(-kC2);
  const __m256d half = _mm256_set1_pd(0.5);
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    const __m256d xc = _mm256_min_pd(highest, _mm256_max_pd(lowest, _mm256_loadu_pd(x + i)));
    const __m256d nn =
        _mm256_sub_pd(_mm256_add_pd(rounded(_mm256_mul_pd(xc, log2e)), shifter), shifter);
    __m256d r = _mm256_add_pd(rounded(_mm256_mul_pd(nn, neg_c1)), xc);
    r = _mm256_add_pd(rounded(_mm256_mul_pd(nn, neg_c2)), r);
    __m256d p = _mm256_set1_pd(kPoly[0]);
    LRFT_UNROLL
    for (int k = 1; k < 12; ++k)
      p = _mm256_add_pd(rounded(_mm256_mul_pd(p, r)), _mm256_set1_pd(kPoly[k]));
    const __m256d h =
        _mm256_sub_pd(_mm256_add_pd(rounded(_mm256_mul_pd(nn, half)), shifter), shifter);
    _mm256_storeu_pd(y + i, _mm256_mul_pd(_mm256_mul_pd(p, pow2(h)), pow2(_mm256_sub_pd(nn, h))));
  }
  sse2(x + i, y + i, n - i);
}

/// The AVX-512 kernel, eight lanes at a time; the last lanes by the AVX2 kernel.
LRFT_TARGET_AVX512 inline void avx512(const double* x, double* y, std::size_t n) noexcept {
  constexpr __mmask8 kAll = 0xFF;
  const __m512d lowest = _mm512_set1_pd(kLowest), highest = _mm512_set1_pd(kHighest);
  const __m512d log2e = _mm512_set1_pd(kLog2e), shifter = _mm512_set1_pd(kRoundShifter);
  const __m512d neg_c1 = _mm512_set1_pd(-kC1), neg_c2 = _mm512_set1_pd(-kC2);
  const __m512d half = _mm512_set1_pd(0.5);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m512d xc = _mm512_maskz_min_pd(
        kAll, highest, _mm512_maskz_max_pd(kAll, lowest, _mm512_loadu_pd(x + i)));
    const __m512d nn =
        _mm512_sub_pd(_mm512_add_pd(rounded(_mm512_mul_pd(xc, log2e)), shifter), shifter);
    __m512d r = _mm512_add_pd(rounded(_mm512_mul_pd(nn, neg_c1)), xc);
    r = _mm512_add_pd(rounded(_mm512_mul_pd(nn, neg_c2)), r);
    __m512d p = _mm512_set1_pd(kPoly[0]);
    LRFT_UNROLL
    for (int k = 1; k < 12; ++k)
      p = _mm512_add_pd(rounded(_mm512_mul_pd(p, r)), _mm512_set1_pd(kPoly[k]));
    const __m512d h =
        _mm512_sub_pd(_mm512_add_pd(rounded(_mm512_mul_pd(nn, half)), shifter), shifter);
    _mm512_storeu_pd(y + i, _mm512_mul_pd(_mm512_mul_pd(p, pow2(h)), pow2(_mm512_sub_pd(nn, h))));
  }
  avx2(x + i, y + i, n - i);
}

#endif  // LRFT_X86_KERNELS

}  // namespace exp_kernels

/// y[i] = exp(x[i]) for i < n (the file comment's kernel; x and y may be the same array), with
/// the kernel of core::active_isa().
inline void exp_into(const double* x, double* y, std::size_t n) noexcept {
#if defined(LRFT_X86_KERNELS)
  switch (core::active_isa()) {
    case core::Isa::avx512:
      exp_kernels::avx512(x, y, n);
      return;
    case core::Isa::avx2:
      exp_kernels::avx2(x, y, n);
      return;
    case core::Isa::sse2:
      exp_kernels::sse2(x, y, n);
      return;
  }
#endif
  exp_kernels::portable(x, y, n);
}

}  // namespace lrft::core::detail
