#pragma once
/// \file
/// The AVX-512 kernels of the DCT (dct.hpp, detail/dct_kernels.hpp), in double precision up to
/// H = kDctKernelHorizon: the symmetric DCT-II (dct_split_kernel) and DCT-III
/// (idct_split_kernel) from kDctSplitHorizon, and below it the product with the basis's padded
/// columns (product_kernel). dct_avx512 picks one for a chunk. Compiled with LRFT_TARGET_AVX512
/// whatever the program's flags (lrft/core/cpu.hpp), on x86-64 only. Every loop over an array of
/// registers (P of them per column, C columns) is LRFT_UNROLL: a loop GCC kept at -O2 spilled
/// the accumulators to the stack, and the kernel ran slower than the AVX2 one.

#include "lrft/core/cpu.hpp"
#include "lrft/core/detail/lane_masks.hpp"
#include "lrft/tokenizer/detail/dct_bases.hpp"

#include <Eigen/Core>

#if defined(LRFT_X86_KERNELS)
#include <immintrin.h>
#endif

#include <type_traits>

namespace lrft::tokenizer::detail {

#if defined(LRFT_X86_KERNELS)

using core::detail::first_doubles_avx512;

/// The accumulation both split kernels share: for m < terms, even[q][j] += column m of
/// `even_basis` times even_value(j, m) and odd[q][j] += column m of `odd_basis` times
/// odd_value(j, m), each column P registers of 8 rows (the padded layouts of DctBases).
/// Always inlined and its loops over registers unrolled (LRFT_UNROLL), so that the accumulators
/// stay in registers at -O2 too (docs/tokenizer.md).
template <int P, int C, typename EvenValue, typename OddValue>
[[gnu::always_inline]] LRFT_TARGET_AVX512 inline void accumulate_halves(
    const double* even_basis, const double* odd_basis, Eigen::Index terms, EvenValue even_value,
    OddValue odd_value, __m512d (&even)[P][C], __m512d (&odd)[P][C]) {
  LRFT_UNROLL
  for (int q = 0; q < P; ++q) {
    LRFT_UNROLL
    for (int j = 0; j < C; ++j) even[q][j] = odd[q][j] = _mm512_setzero_pd();
  }
  for (Eigen::Index m = 0; m < terms; ++m) {
    const double* e = even_basis + m * 8 * P;
    const double* o = odd_basis + m * 8 * P;
    __m512d s[C];
    __m512d d[C];
    LRFT_UNROLL
    for (int j = 0; j < C; ++j) {
      s[j] = _mm512_set1_pd(even_value(j, m));
      d[j] = _mm512_set1_pd(odd_value(j, m));
    }
    LRFT_UNROLL
    for (int q = 0; q < P; ++q) {
      const __m512d ev = _mm512_loadu_pd(e + 8 * q);
      const __m512d od = _mm512_loadu_pd(o + 8 * q);
      LRFT_UNROLL
      for (int j = 0; j < C; ++j) {
        even[q][j] = _mm512_fmadd_pd(ev, s[j], even[q][j]);
        odd[q][j] = _mm512_fmadd_pd(od, d[j], odd[q][j]);
      }
    }
  }
}

/// The symmetric DCT-II of C columns (x[j], stride-free, H = h) into y[j], with the padded
/// bases of `b` (P registers of 8 rows per column): per time step n of the first half (and the
/// middle one for odd H), the even frequencies take b.padded_even's column n times
/// x[n] + x[h-1-n], the odd ones b.padded_odd's times x[n] - x[h-1-n]; then each output column
/// is the two interleaved, stored under a mask past row h.
template <int P, int C>
LRFT_TARGET_AVX512 void dct_split_kernel(const DctBases<double>& b, Eigen::Index h,
                                         const double* const* x, double* const* y) {
  const Eigen::Index half = h / 2;
  const Eigen::Index terms = h - half;
  alignas(64) double sums[C][8 * P];
  alignas(64) double differences[C][8 * P];
  for (int j = 0; j < C; ++j) symmetric_inputs(x[j], h, sums[j], differences[j]);
  __m512d even[P][C];
  __m512d odd[P][C];
  accumulate_halves<P, C>(
      b.padded_even.data(), b.padded_odd.data(), terms,
      [&](int j, Eigen::Index n) { return sums[j][n]; },
      [&](int j, Eigen::Index n) { return differences[j][n]; }, even, odd);
  // Rows 16q .. 16q+15 of a column are even[q] and odd[q] interleaved.
  const __m512i low = _mm512_set_epi64(11, 3, 10, 2, 9, 1, 8, 0);
  const __m512i high = _mm512_set_epi64(15, 7, 14, 6, 13, 5, 12, 4);
  LRFT_UNROLL
  for (int j = 0; j < C; ++j) {
    LRFT_UNROLL
    for (int q = 0; q < P; ++q) {
      const Eigen::Index at = 16 * q;
      if (at >= h) break;
      _mm512_mask_storeu_pd(y[j] + at, first_doubles_avx512(h - at),
                            _mm512_permutex2var_pd(even[q][j], low, odd[q][j]));
      _mm512_mask_storeu_pd(y[j] + at + 8, first_doubles_avx512(h - at - 8),
                            _mm512_permutex2var_pd(even[q][j], high, odd[q][j]));
    }
  }
}

/// The symmetric DCT-III of C columns (x[j], stride-free, H = h) into y[j], the inverse of
/// dct_split_kernel with the transposed padded bases of `b`: the registers hold the even part
/// E[n] = sum_i C(2i, n) X[2i] and the odd part O[n] = sum_i C(2i+1, n) X[2i+1] of the first
/// ceil(H/2) time steps of two columns, one frequency pair at a time; then y[n] = E[n] + O[n]
/// and y[h-1-n] = E[n] - O[n] (reversed in the register), stored under masks.
template <int P, int C>
LRFT_TARGET_AVX512 void idct_split_kernel(const DctBases<double>& b, Eigen::Index h,
                                          const double* const* x, double* const* y) {
  const Eigen::Index half = h / 2;
  const Eigen::Index terms = h - half;
  __m512d even[P][C];
  __m512d odd[P][C];
  accumulate_halves<P, C>(
      b.padded_inverse_even.data(), b.padded_inverse_odd.data(), terms,
      [&](int j, Eigen::Index i) { return x[j][2 * i]; },
      [&](int j, Eigen::Index i) {
        return i < half ? x[j][2 * i + 1] : 0.0;
      },  // odd H: no frequency H
      even, odd);
  const __m512i reverse = _mm512_set_epi64(0, 1, 2, 3, 4, 5, 6, 7);
  LRFT_UNROLL
  for (int j = 0; j < C; ++j) {
    LRFT_UNROLL
    for (int q = 0; q < P; ++q) {
      const Eigen::Index at = 8 * q;
      if (at >= terms) break;
      _mm512_mask_storeu_pd(y[j] + at, first_doubles_avx512(terms - at),
                            _mm512_add_pd(even[q][j], odd[q][j]));
      if (at >= half) continue;
      // Lane m of the reversed difference (the zero-masked permutation under a full mask: GCC 12
      // warns of the unmasked form's undefined source when compiled through a target attribute) is
      // time step h-8-at+m, mirror of n = at+7-m; only n < half is stored. (h-8-at >= 0: at < half
      // and h >= kDctSplitHorizon.)
      const auto second = static_cast<__mmask8>(~first_doubles_avx512(at + 8 - half));
      _mm512_mask_storeu_pd(
          y[j] + (h - 8 - at), second,
          _mm512_maskz_permutexvar_pd(0xFF, reverse, _mm512_sub_pd(even[q][j], odd[q][j])));
    }
  }
}

/// The product out = M in with the padded columns of M (C for the DCT-II, C^T for the
/// DCT-III) below kDctSplitHorizon, for C columns (x[j], stride-free, H = h) into y[j]: per
/// time step (or frequency) m, column m of M times x[j][m], accumulated in P registers per
/// column; stored under a mask past row h.
template <int P, int C>
LRFT_TARGET_AVX512 void product_kernel(const double* padded, Eigen::Index h, const double* const* x,
                                       double* const* y) {
  __m512d sum[P][C];
  LRFT_UNROLL
  for (int q = 0; q < P; ++q) {
    LRFT_UNROLL
    for (int j = 0; j < C; ++j) sum[q][j] = _mm512_setzero_pd();
  }
  for (Eigen::Index m = 0; m < h; ++m) {
    const double* column = padded + m * 8 * P;
    __m512d v[C];
    LRFT_UNROLL
    for (int j = 0; j < C; ++j) v[j] = _mm512_set1_pd(x[j][m]);
    LRFT_UNROLL
    for (int q = 0; q < P; ++q) {
      const __m512d c = _mm512_loadu_pd(column + 8 * q);
      LRFT_UNROLL
      for (int j = 0; j < C; ++j) sum[q][j] = _mm512_fmadd_pd(c, v[j], sum[q][j]);
    }
  }
  LRFT_UNROLL
  for (int j = 0; j < C; ++j) {
    LRFT_UNROLL
    for (int q = 0; q < P; ++q) {
      _mm512_mask_storeu_pd(y[j] + 8 * q, first_doubles_avx512(h - 8 * q), sum[q][j]);
    }
  }
}

/// A kernel (given as `kernel(columns, x, y)` with columns a std::integral_constant) over all
/// columns of `in`, Group at a time and the rest one by one.
template <int Group, typename Kernel>
void column_groups(const Eigen::Ref<const core::Chunk<double>>& in,
                   Eigen::Ref<core::Chunk<double>> out, Kernel&& kernel) {
  Eigen::Index c = 0;
  for (; c + Group <= in.cols(); c += Group) {
    const double* x[Group];
    double* y[Group];
    for (int j = 0; j < Group; ++j) {
      x[j] = in.col(c + j).data();
      y[j] = out.col(c + j).data();
    }
    kernel(std::integral_constant<int, Group>{}, x, y);
  }
  for (; c < in.cols(); ++c) {
    const double* x[1] = {in.col(c).data()};
    double* y[1] = {out.col(c).data()};
    kernel(std::integral_constant<int, 1>{}, x, y);
  }
}

/// The AVX-512 transform (the DCT-III when Inverse) of `in` into `out` with this H's kernel:
/// product_kernel below kDctSplitHorizon, dct_split_kernel or idct_split_kernel from it to
/// kDctKernelHorizon, each instantiated for the register count P per column and run on as many
/// columns at a time as the registers hold; false where there is no kernel (H past
/// kDctKernelHorizon).
template <bool Inverse>
bool dct_avx512(const DctBases<double>& b, const Eigen::Ref<const core::Chunk<double>>& in,
                Eigen::Ref<core::Chunk<double>> out) {
  const Eigen::Index h = in.rows();
  const auto run = [&](auto registers) {
    constexpr int P = decltype(registers)::value;
    if (h < kDctSplitHorizon) {
      const double* padded = Inverse ? b.padded_inverse_columns.data() : b.padded_columns.data();
      column_groups<P <= 3 ? 4 : 2>(in, out,
                                    [&](auto columns, const double* const* x, double* const* y) {
                                      product_kernel<P, decltype(columns)::value>(padded, h, x, y);
                                    });
      return true;
    }
    column_groups<P <= 6 ? 2 : 1>(in, out,
                                  [&](auto columns, const double* const* x, double* const* y) {
                                    constexpr int C = decltype(columns)::value;
                                    if constexpr (Inverse) {
                                      idct_split_kernel<P, C>(b, h, x, y);
                                    } else {
                                      dct_split_kernel<P, C>(b, h, x, y);
                                    }
                                  });
    return true;
  };
  switch (b.padded_rows / 8) {
    case 1:
      return run(std::integral_constant<int, 1>{});
    case 2:
      return run(std::integral_constant<int, 2>{});
    case 3:
      return run(std::integral_constant<int, 3>{});
    case 4:
      return run(std::integral_constant<int, 4>{});
    case 5:
      return run(std::integral_constant<int, 5>{});
    case 6:
      return run(std::integral_constant<int, 6>{});
    case 7:
      return run(std::integral_constant<int, 7>{});
    case 8:
      return run(std::integral_constant<int, 8>{});
    default:
      return false;
  }
}
#endif

}  // namespace lrft::tokenizer::detail
