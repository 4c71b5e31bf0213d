#pragma once
/// \file
/// The kernels of the DCT (dct.hpp) in double precision up to H = kDctKernelHorizon, chosen at
/// run time by core::active_isa() (lrft/core/cpu.hpp): AVX-512 (detail/dct_avx512.hpp), AVX2
/// and SSE2 (portable C++ elsewhere). All three compute each output as the same chain of fused
/// multiply-adds over the padded bases of DctBases, in the same order, so they agree bit for
/// bit; they differ in how many outputs they carry at once (8, 4 or 1 per instruction):
///  - below kDctSplitHorizon, y[r] = sum_m M(r, m) x[m], m = 0, 1, ..., H-1, with M = C (the
///    DCT-II) or C^T (the DCT-III);
///  - from kDctSplitHorizon, the DCT-II takes the sums s[n] = x[n] + x[H-1-n] and differences
///    d[n] = x[n] - x[H-1-n] (for odd H also s[H/2] = x[H/2], d[H/2] = 0): the even frequencies
///    y[2i] = sum_n C(2i, n) s[n] and the odd ones y[2i+1] = sum_n C(2i+1, n) d[n]; the DCT-III
///    takes the even part E[n] = sum_i C(2i, n) X[2i] and the odd one O[n] = sum_i C(2i+1, n)
///    X[2i+1] of the first ceil(H/2) time steps, then y[n] = E[n] + O[n] and
///    y[H-1-n] = E[n] - O[n].
/// The SSE2 kernel's multiply-adds are std::fma: one instruction where the CPU has FMA (the
/// other kernels need it anyway), a correctly rounded software routine where it has not.

#include "lrft/core/cpu.hpp"
#include "lrft/core/detail/lane_masks.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/detail/dct_avx512.hpp"
#include "lrft/tokenizer/detail/dct_bases.hpp"

#include <Eigen/Core>

#if defined(LRFT_X86_KERNELS)
#include <immintrin.h>
#endif

#include <cmath>
#include <cstdint>

namespace lrft::tokenizer::detail {

namespace dct_kernels {

/// The most padded rows of any kernel's basis (64 even frequencies at H = 128).
inline constexpr Eigen::Index kMaxPaddedRows = 64;

/// The portable fold: y[j][r] = sum over m < terms of basis[m * rows + r] * x[j][m], as a
/// chain of std::fma from m = 0, for r < limit (<= rows) and the C columns j.
template <int C>
void fold_portable(const double* basis, Eigen::Index rows, Eigen::Index terms,
                   const double* const* x, double* const* y, Eigen::Index limit) {
  for (int j = 0; j < C; ++j) {
    for (Eigen::Index r = 0; r < limit; ++r) y[j][r] = 0.0;
    for (Eigen::Index m = 0; m < terms; ++m) {
      const double* column = basis + m * rows;
      const double v = x[j][m];
      for (Eigen::Index r = 0; r < limit; ++r) y[j][r] = std::fma(column[r], v, y[j][r]);
    }
  }
}

#if defined(LRFT_X86_KERNELS)

using core::detail::first_doubles_avx2;

/// fold_portable with AVX2 for one or two columns (x1, y1 null for one), rows (a multiple of
/// 8) in blocks of 16, four to a register: out[r] for r < limit only (masked stores), so that
/// the output may be the chunk's own column.
LRFT_TARGET_AVX2 inline void fold_avx2(const double* basis, Eigen::Index rows, Eigen::Index terms,
                                       const double* x0, const double* x1, double* y0, double* y1,
                                       Eigen::Index limit) {
  for (Eigen::Index r0 = 0; r0 < rows && r0 < limit; r0 += 16) {
    const bool full = r0 + 16 <= rows;  // else the last 8 rows
    __m256d a0 = _mm256_setzero_pd(), a1 = a0, a2 = a0, a3 = a0;
    __m256d b0 = a0, b1 = a0, b2 = a0, b3 = a0;
    const double* column = basis + r0;
    for (Eigen::Index m = 0; m < terms; ++m, column += rows) {
      const __m256d c0 = _mm256_loadu_pd(column);
      const __m256d c1 = _mm256_loadu_pd(column + 4);
      const __m256d v0 = _mm256_broadcast_sd(x0 + m);
      a0 = _mm256_fmadd_pd(c0, v0, a0);
      a1 = _mm256_fmadd_pd(c1, v0, a1);
      if (full) {
        const __m256d c2 = _mm256_loadu_pd(column + 8);
        const __m256d c3 = _mm256_loadu_pd(column + 12);
        a2 = _mm256_fmadd_pd(c2, v0, a2);
        a3 = _mm256_fmadd_pd(c3, v0, a3);
        if (x1 != nullptr) {
          const __m256d v1 = _mm256_broadcast_sd(x1 + m);
          b0 = _mm256_fmadd_pd(c0, v1, b0);
          b1 = _mm256_fmadd_pd(c1, v1, b1);
          b2 = _mm256_fmadd_pd(c2, v1, b2);
          b3 = _mm256_fmadd_pd(c3, v1, b3);
        }
      } else if (x1 != nullptr) {
        const __m256d v1 = _mm256_broadcast_sd(x1 + m);
        b0 = _mm256_fmadd_pd(c0, v1, b0);
        b1 = _mm256_fmadd_pd(c1, v1, b1);
      }
    }
    const __m256d a[4] = {a0, a1, a2, a3};
    const __m256d b[4] = {b0, b1, b2, b3};
    LRFT_UNROLL
    for (int q = 0; q < 4; ++q) {
      const Eigen::Index at = r0 + 4 * q;
      if ((q >= 2 && !full) || at >= limit) break;
      const __m256i mask = first_doubles_avx2(limit - at);
      _mm256_maskstore_pd(y0 + at, mask, a[q]);
      if (x1 != nullptr) _mm256_maskstore_pd(y1 + at, mask, b[q]);
    }
  }
}

#endif  // LRFT_X86_KERNELS

/// The fold of `Avx2` (or the portable one) for C columns: out[j][r] for r < limit.
template <bool Avx2, int C>
void fold(const double* basis, Eigen::Index rows, Eigen::Index terms, const double* const* x,
          double* const* y, Eigen::Index limit) {
#if defined(LRFT_X86_KERNELS)
  if constexpr (Avx2) {
    fold_avx2(basis, rows, terms, x[0], C > 1 ? x[1] : nullptr, y[0], C > 1 ? y[1] : nullptr,
              limit);
    return;
  }
#endif
  fold_portable<C>(basis, rows, terms, x, y, limit);
}

/// The inputs of the split form's two folds for two columns (the even and odd halves).
struct SplitInputs {
  double even[2][kMaxPaddedRows];
  double odd[2][kMaxPaddedRows];
};

/// The transform (the DCT-III when Inverse) of C columns x[j] into y[j], H = h, with the fold
/// of `Avx2` (see the file comment for the three forms); `split` holds the split form's inputs
/// (from kDctSplitHorizon; null below it).
template <bool Inverse, bool Avx2, int C>
void columns(const DctBases<double>& b, Eigen::Index h, const double* const* x, double* const* y,
             SplitInputs* split) {
  const Eigen::Index rows = b.padded_rows;
  if (h < kDctSplitHorizon) {
    const double* basis = Inverse ? b.padded_inverse_columns.data() : b.padded_columns.data();
    fold<Avx2, C>(basis, rows, h, x, y, h);
    return;
  }
  const Eigen::Index half = h / 2;
  const Eigen::Index terms = h - half;
  auto& even_in = split->even;
  auto& odd_in = split->odd;
  const double* even_values[C];
  const double* odd_values[C];
  for (int j = 0; j < C; ++j) {
    if constexpr (Inverse) {
      for (Eigen::Index i = 0; i < terms; ++i) {
        even_in[j][i] = x[j][2 * i];
        odd_in[j][i] = i < half ? x[j][2 * i + 1] : 0.0;  // odd H: no frequency H
      }
    } else {
      symmetric_inputs(x[j], h, even_in[j], odd_in[j]);
    }
    even_values[j] = even_in[j];
    odd_values[j] = odd_in[j];
  }
  double even_out[C][kMaxPaddedRows];
  double odd_out[C][kMaxPaddedRows];
  double* even_folded[C];
  double* odd_folded[C];
  for (int j = 0; j < C; ++j) {
    even_folded[j] = even_out[j];
    odd_folded[j] = odd_out[j];
  }
  fold<Avx2, C>(Inverse ? b.padded_inverse_even.data() : b.padded_even.data(), rows, terms,
                even_values, even_folded, terms);
  fold<Avx2, C>(Inverse ? b.padded_inverse_odd.data() : b.padded_odd.data(), rows, terms,
                odd_values, odd_folded, terms);
  for (int j = 0; j < C; ++j) {
    if constexpr (Inverse) {
      for (Eigen::Index n = 0; n < terms; ++n) y[j][n] = even_out[j][n] + odd_out[j][n];
      for (Eigen::Index n = 0; n < half; ++n) y[j][h - 1 - n] = even_out[j][n] - odd_out[j][n];
    } else {
      for (Eigen::Index i = 0; i < terms; ++i) y[j][2 * i] = even_out[j][i];
      for (Eigen::Index i = 0; i < half; ++i) y[j][2 * i + 1] = odd_out[j][i];
    }
  }
}

/// `columns` over all columns of `in`, two at a time and the last one alone.
template <bool Inverse, bool Avx2>
void transform(const DctBases<double>& b, const Eigen::Ref<const core::Chunk<double>>& in,
               Eigen::Ref<core::Chunk<double>> out) {
  const Eigen::Index h = in.rows();
  const auto all_columns = [&](SplitInputs* split) {
    Eigen::Index c = 0;
    for (; c + 2 <= in.cols(); c += 2) {
      const double* x[2] = {in.col(c).data(), in.col(c + 1).data()};
      double* y[2] = {out.col(c).data(), out.col(c + 1).data()};
      columns<Inverse, Avx2, 2>(b, h, x, y, split);
    }
    if (c < in.cols()) {
      const double* x[1] = {in.col(c).data()};
      double* y[1] = {out.col(c).data()};
      columns<Inverse, Avx2, 1>(b, h, x, y, split);
    }
  };
  if (h < kDctSplitHorizon) {
    all_columns(nullptr);
    return;
  }
  // Zeroed once a call: GCC 12 cannot tell that the folds read only the first `terms` of each
  // input, which `columns` writes.
  SplitInputs split{};
  all_columns(&split);
}

}  // namespace dct_kernels

/// The transform (the DCT-III when Inverse) of `in` into `out` by the kernel of
/// core::active_isa(); false where there is none (H past kDctKernelHorizon: no padded bases).
template <bool Inverse>
bool dct_kernel(const DctBases<double>& b, const Eigen::Ref<const core::Chunk<double>>& in,
                Eigen::Ref<core::Chunk<double>> out) {
  if (b.padded_rows == 0) return false;
#if defined(LRFT_X86_KERNELS)
  switch (core::active_isa()) {
    case core::Isa::avx512:
      return dct_avx512<Inverse>(b, in, out);
    case core::Isa::avx2:
      dct_kernels::transform<Inverse, true>(b, in, out);
      return true;
    case core::Isa::sse2:
      break;
  }
#endif
  dct_kernels::transform<Inverse, false>(b, in, out);
  return true;
}

}  // namespace lrft::tokenizer::detail
