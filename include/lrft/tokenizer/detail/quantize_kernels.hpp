#pragma once
/// \file
/// FAST's quantization in one pass, for the common case (quantize.hpp has the two checked
/// steps, scale_and_round and to_code_points, that find and name any error): the code points
/// c = max(rint(X[k][d] * scale_d) - min_token, 0) of a chunk's coefficients, frequency-major,
/// when every rounded value is finite and shifts below the surrogates. Three kernels, chosen at
/// run time by core::active_isa() (lrft/core/cpu.hpp), give the same code points: each rounds
/// the one product X * scale_d in the current rounding mode (nearbyint), and the rest is exact.
///  - AVX-512: each frequency's D coefficients gathered eight dimensions to a register (lane d
///    scaled by scale_d), and the code points stored in output order: no pass over an
///    intermediate matrix, and no strided scalar reads (docs/tokenizer.md);
///  - AVX2: each dimension's column read four frequencies at a time (contiguous), the code
///    points stored to their frequency-major places;
///  - SSE2 (and portable C++ elsewhere): the same per value.
/// And the decoder's inverse, dequantize_codes (AVX2 or portable).

#include "lrft/core/cpu.hpp"
#include "lrft/core/detail/lane_masks.hpp"
#include "lrft/core/types.hpp"

#include <Eigen/Core>

#if defined(LRFT_X86_KERNELS)
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

namespace lrft::tokenizer::detail {

namespace quantize_kernels {

/// What the kernels share: the scale of each dimension and the bounds a rounded value q must
/// keep, lowest <= q <= top (finite, and q - min_token below the surrogates; both bounds are
/// exact, integers of at most 17 bits or -DBL_MAX, and NaN fails both).
struct Bounds {
  double shift;   ///< min_token.
  double lowest;  ///< -DBL_MAX.
  double top;     ///< 0xD7FF + min_token.
};

[[nodiscard]] inline Bounds bounds(std::int64_t min_token) noexcept {
  return {static_cast<double>(min_token), -std::numeric_limits<double>::max(),
          static_cast<double>(0xD7FF + min_token)};
}

[[nodiscard]] inline double scale_of(std::span<const double> scale, core::Index d) noexcept {
  return scale.size() == 1 ? scale[0] : scale[static_cast<std::size_t>(d)];
}

/// The SSE2 (portable) kernel.
inline bool sse2(const Eigen::Ref<const core::Chunk<double>>& coeff, std::span<const double> scale,
                 const Bounds& b, char32_t* out) {
  const core::Index h = coeff.rows();
  const core::Index dim = coeff.cols();
  bool good = true;
  for (core::Index d = 0; d < dim; ++d) {
    const double s = scale_of(scale, d);
    const double* column = coeff.col(d).data();
    for (core::Index k = 0; k < h; ++k) {
      const double q = std::nearbyint(column[k] * s);
      good &= q <= b.top && q >= b.lowest;
      out[k * dim + d] =
          static_cast<char32_t>(good ? static_cast<std::int32_t>(std::max(q - b.shift, 0.0)) : 0);
    }
  }
  return good;
}

#if defined(LRFT_X86_KERNELS)

/// The AVX2 kernel.
LRFT_TARGET_AVX2 inline bool avx2(const Eigen::Ref<const core::Chunk<double>>& coeff,
                                  std::span<const double> scale, const Bounds& b, char32_t* out) {
  const core::Index h = coeff.rows();
  const core::Index dim = coeff.cols();
  const __m256d shift = _mm256_set1_pd(b.shift);
  const __m256d lowest = _mm256_set1_pd(b.lowest);
  const __m256d top = _mm256_set1_pd(b.top);
  const __m256d zero = _mm256_setzero_pd();
  __m256d good = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
  for (core::Index d = 0; d < dim; ++d) {
    const __m256d s = _mm256_set1_pd(scale_of(scale, d));
    const double* column = coeff.col(d).data();
    for (core::Index k = 0; k < h; k += 4) {
      const core::Index lanes = std::min<core::Index>(4, h - k);
      const __m256i valid = core::detail::first_doubles_avx2(lanes);
      const __m256d x = _mm256_maskload_pd(column + k, valid);
      const __m256d q = _mm256_round_pd(_mm256_mul_pd(x, s), _MM_FROUND_CUR_DIRECTION);
      const __m256d in_range =
          _mm256_and_pd(_mm256_cmp_pd(q, top, _CMP_LE_OQ), _mm256_cmp_pd(q, lowest, _CMP_GE_OQ));
      // Lanes past the column are zeros, inside the bounds.
      good = _mm256_and_pd(good, in_range);
      alignas(16) std::int32_t codes[4];
      _mm_store_si128(reinterpret_cast<__m128i*>(codes),
                      _mm256_cvttpd_epi32(_mm256_max_pd(_mm256_sub_pd(q, shift), zero)));
      for (core::Index j = 0; j < lanes; ++j) {
        out[(k + j) * dim + d] = static_cast<char32_t>(codes[j]);
      }
    }
  }
  return _mm256_movemask_pd(good) == 0xF;
}

/// The AVX-512 kernel (its gather offsets are 32-bit: the caller checks stride * D). Its
/// intrinsics are the zero-masked forms under a full mask, the same instructions: GCC 12 warns
/// of the unmasked forms' undefined source register when they are compiled through a target
/// attribute.
LRFT_TARGET_AVX512 inline bool avx512(const Eigen::Ref<const core::Chunk<double>>& coeff,
                                      std::span<const double> scale, const Bounds& b,
                                      char32_t* out) {
  const core::Index h = coeff.rows();
  const core::Index dim = coeff.cols();
  const core::Index stride = coeff.outerStride();
  const __m512d shift = _mm512_set1_pd(b.shift);
  const __m512d zero = _mm512_setzero_pd();
  const __m512d lowest = _mm512_set1_pd(b.lowest);
  const __m512d top = _mm512_set1_pd(b.top);
  __mmask8 bad = 0;
  for (core::Index d0 = 0; d0 < dim; d0 += 8) {
    const core::Index lanes = std::min<core::Index>(8, dim - d0);
    const __mmask8 valid = core::detail::first_doubles_avx512(lanes);
    alignas(64) double lane_scale[8] = {};
    alignas(32) std::int32_t offsets[8] = {};
    for (core::Index l = 0; l < lanes; ++l) {
      lane_scale[l] = scale_of(scale, d0 + l);
      offsets[l] = static_cast<std::int32_t>((d0 + l) * stride);
    }
    const __m512d s = _mm512_load_pd(lane_scale);
    const __m256i index = _mm256_load_si256(reinterpret_cast<const __m256i*>(offsets));
    const double* row = coeff.data();
    char32_t* o = out + d0;
    for (core::Index k = 0; k < h; ++k, ++row, o += dim) {
      const __m512d x = _mm512_mask_i32gather_pd(zero, valid, index, row, 8);
      const __m512d q =
          _mm512_maskz_roundscale_pd(0xFF, _mm512_mul_pd(x, s), _MM_FROUND_CUR_DIRECTION);
      const __mmask8 good =
          _mm512_cmp_pd_mask(q, top, _CMP_LE_OQ) & _mm512_cmp_pd_mask(q, lowest, _CMP_GE_OQ);
      bad |= static_cast<__mmask8>(~good & valid);
      _mm256_mask_storeu_epi32(o, valid,
                               _mm512_maskz_cvttpd_epi32(
                                   0xFF, _mm512_maskz_max_pd(0xFF, _mm512_sub_pd(q, shift), zero)));
    }
  }
  return bad == 0;
}

#endif  // LRFT_X86_KERNELS

/// The portable inverse: coeff(k, d) = (codes[k * D + d] + min_token) / scale_d for the first
/// `count` codes (frequency-major), 0 for the rest of the H x D chunk.
inline void dequantize_sse2(const char32_t* codes, std::size_t count, double shift,
                            std::span<const double> scale, Eigen::Ref<core::Chunk<double>> coeff) {
  const auto dim = static_cast<std::size_t>(coeff.cols());
  for (std::size_t i = 0; i < static_cast<std::size_t>(coeff.size()); ++i) {
    const std::size_t k = i / dim;
    const std::size_t d = i % dim;
    coeff(static_cast<core::Index>(k), static_cast<core::Index>(d)) =
        i < count
            ? (static_cast<double>(codes[i]) + shift) / scale_of(scale, static_cast<core::Index>(d))
            : 0.0;
  }
}

#if defined(LRFT_X86_KERNELS)

/// dequantize_sse2 with AVX2: each frequency's D codes four at a time (converted, shifted and
/// divided in one register) and stored to their columns; the tails one at a time.
LRFT_TARGET_AVX2 inline void dequantize_avx2(const char32_t* codes, std::size_t count, double shift,
                                             std::span<const double> scale,
                                             Eigen::Ref<core::Chunk<double>> coeff) {
  const core::Index h = coeff.rows();
  const core::Index dim = coeff.cols();
  const core::Index stride = coeff.outerStride();
  double* out = coeff.data();
  const __m256d offset = _mm256_set1_pd(shift);
  const bool one_scale = scale.size() == 1;
  const __m256d common = _mm256_set1_pd(scale[0]);
  for (core::Index k = 0; k < h; ++k) {
    const auto row = static_cast<std::size_t>(k * dim);
    core::Index d = 0;
    for (; d + 4 <= dim && row + static_cast<std::size_t>(d) + 4 <= count; d += 4) {
      const __m256d x = _mm256_add_pd(
          _mm256_cvtepi32_pd(_mm_loadu_si128(reinterpret_cast<const __m128i*>(codes + row + d))),
          offset);
      const __m256d s = one_scale ? common : _mm256_loadu_pd(scale.data() + d);
      alignas(32) double q[4];
      _mm256_store_pd(q, _mm256_div_pd(x, s));
      for (int j = 0; j < 4; ++j) out[(d + j) * stride + k] = q[j];
    }
    for (; d < dim; ++d) {
      const std::size_t i = row + static_cast<std::size_t>(d);
      out[d * stride + k] = i < count
                                ? (static_cast<double>(codes[i]) + shift) /
                                      (one_scale ? scale[0] : scale[static_cast<std::size_t>(d)])
                                : 0.0;
    }
  }
}

#endif  // LRFT_X86_KERNELS

}  // namespace quantize_kernels

/// The decoder's inverse quantization: coeff(k, d) = (codes[k * D + d] + min_token) / scale_d
/// for the first `count` codes of a frequency-major H x D chunk (count <= H * D), 0 for the
/// rest; `scale` holds 1 or D values. The same divisions on every path; runs the kernel of
/// core::active_isa().
inline void dequantize_codes(const char32_t* codes, std::size_t count, std::int64_t min_token,
                             std::span<const double> scale, Eigen::Ref<core::Chunk<double>> coeff) {
  const auto shift = static_cast<double>(min_token);
#if defined(LRFT_X86_KERNELS)
  if (core::active_isa() >= core::Isa::avx2) {
    quantize_kernels::dequantize_avx2(codes, count, shift, scale, coeff);
    return;
  }
#endif
  quantize_kernels::dequantize_sse2(codes, count, shift, scale, coeff);
}

/// scale_and_round and to_code_points in one pass: `out` (resized to H * D) gets the code
/// points of rint(coeff * scale_d), frequency-major, when every one is finite and below the
/// surrogates, and the result is true; otherwise false (`out` unspecified), and the caller takes
/// the two checked steps, which find the exact error. `scale` holds 1 or D finite, non-zero
/// values (check_scale); runs the kernel of core::active_isa().
inline bool quantize_to_code_points(const Eigen::Ref<const core::Chunk<double>>& coeff,
                                    std::span<const double> scale, std::int64_t min_token,
                                    std::vector<char32_t>& out) {
  const core::Index h = coeff.rows();
  const core::Index dim = coeff.cols();
  // Past these bounds (no FAST chunk's) the checked steps decide.
  constexpr std::int64_t kFirstSurrogate = 0xD800;
  if (h <= 0 || dim <= 0 || min_token <= -kFirstSurrogate || min_token >= kFirstSurrogate ||
      (scale.size() != 1 && static_cast<core::Index>(scale.size()) != dim)) {
    return false;
  }
  out.resize(static_cast<std::size_t>(h * dim));
  const quantize_kernels::Bounds b = quantize_kernels::bounds(min_token);
#if defined(LRFT_X86_KERNELS)
  switch (core::active_isa()) {
    case core::Isa::avx512:
      if (coeff.outerStride() * dim <= 0x7FFFFFFF) {
        return quantize_kernels::avx512(coeff, scale, b, out.data());
      }
      [[fallthrough]];
    case core::Isa::avx2:
      return quantize_kernels::avx2(coeff, scale, b, out.data());
    case core::Isa::sse2:
      break;
  }
#endif
  return quantize_kernels::sse2(coeff, scale, b, out.data());
}

}  // namespace lrft::tokenizer::detail
