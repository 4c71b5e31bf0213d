#pragma once
/// \file
/// FAST's quantization of DCT coefficients and its inverse, as UniversalActionProcessor
/// (physical-intelligence/fast, processing_action_tokenizer.py) does it:
///
///     q[k][d]  = rint(X[k][d] * scale_d)                    (numpy.around: half to even)
///     c_i      = max(q[k][d] - min_token, 0),  i = k * D + d (frequency-major, row-major flatten)
///     text     = chr(c_0) chr(c_1) ...                       (one code point per coefficient)
///
/// and back: q[k][d] = c_{k*D+d} + min_token, X[k][d] = q[k][d] / scale_d. `scale` holds one
/// value (the reference's scalar) or one per dimension (lrft's extension). A shifted value that
/// is not a Unicode scalar value (a surrogate U+D800..U+DFFF or above U+10FFFF, where the Python
/// reference crashes) is an Errc::not_scalar_value failure.

#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/detail/utf8.hpp"

#include <Eigen/Core>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::tokenizer {

/// The largest Unicode code point.
inline constexpr std::int64_t kMaxCodePoint = 0x10FFFF;
/// The first surrogate code point (U+D800..U+DFFF are not scalar values).
inline constexpr std::int64_t kFirstSurrogate = 0xD800;

/// Whether `v` is a Unicode scalar value: 0..U+10FFFF without the surrogates U+D800..U+DFFF.
[[nodiscard]] constexpr bool is_scalar_value(std::int64_t v) noexcept {
  return v >= 0 && v <= kMaxCodePoint && (v < kFirstSurrogate || v > 0xDFFF);
}

/// Throws InvalidArgument unless `scale` has 1 or `dim` entries, each finite and non-zero.
inline void check_scale(std::span<const double> scale, core::Index dim) {
  if (scale.size() != 1 && static_cast<core::Index>(scale.size()) != dim) {
    throw core::InvalidArgument("scale has " + std::to_string(scale.size()) +
                                " entries; expected 1 or one per dimension (" +
                                std::to_string(dim) + ")");
  }
  for (std::size_t d = 0; d < scale.size(); ++d) {
    if (!std::isfinite(scale[d]) || scale[d] == 0.0) {
      throw core::InvalidArgument("scale[" + std::to_string(d) +
                                  "] must be finite and non-zero, got " + std::to_string(scale[d]));
    }
  }
}

/// The scale of dimension d: scale[0] when scale is a scalar, else scale[d].
[[nodiscard]] inline double scale_of(std::span<const double> scale, core::Index d) noexcept {
  return scale.size() == 1 ? scale[0] : scale[static_cast<std::size_t>(d)];
}

/// Rounds half to even in the default floating-point environment, as numpy.around (rint).
template <typename S>
[[nodiscard]] S round_half_even(S x) {
  using std::nearbyint;
  return nearbyint(x);
}

/// q = rint(coeff * scale_d) for each coefficient: the quantized, still floating-point, values.
/// `out` must have coeff's shape (InvalidArgument otherwise); `scale` as check_scale.
template <typename S>
void scale_and_round(const Eigen::Ref<const core::Chunk<S>>& coeff, std::span<const double> scale,
                     Eigen::Ref<core::Chunk<S>> out) {
  check_scale(scale, coeff.cols());
  if (out.rows() != coeff.rows() || out.cols() != coeff.cols()) {
    throw core::InvalidArgument("scale_and_round: output shape differs from the input's");
  }
  for (core::Index d = 0; d < coeff.cols(); ++d) {
    const S s = S(scale_of(scale, d));
    for (core::Index k = 0; k < coeff.rows(); ++k) out(k, d) = round_half_even(S(coeff(k, d) * s));
  }
}

/// The shifted code points c_i = max(q - min_token, 0) of rounded coefficients `q`, flattened
/// frequency-major into `out` (resized to H * D). Fails with Errc::non_finite on a NaN or
/// infinite q and Errc::not_scalar_value when a c_i is a surrogate or above U+10FFFF, naming
/// the frequency and the dimension.
inline core::Result<void> to_code_points(const Eigen::Ref<const core::Chunk<double>>& q,
                                         std::int64_t min_token, std::vector<char32_t>& out) {
  out.resize(static_cast<std::size_t>(q.size()));
  if (q.size() == 0) return core::ok();
  // Where every value is finite and shifts below the surrogates (a FAST chunk's, as a rule),
  // the values need no check one by one: one pass for the bounds, one to convert.
  const double shift = static_cast<double>(min_token);
  double lowest = q(0, 0);
  double highest = q(0, 0);
  bool nan = false;
  for (core::Index d = 0; d < q.cols(); ++d) {
    for (core::Index k = 0; k < q.rows(); ++k) {
      lowest = std::min(lowest, q(k, d));  // std::min and std::max skip a NaN: hence `nan`
      highest = std::max(highest, q(k, d));
      nan |= std::isnan(q(k, d));
    }
  }
  if (!nan && std::isfinite(lowest) && std::isfinite(highest) &&
      highest - shift < static_cast<double>(kFirstSurrogate)) {
    std::size_t i = 0;
    for (core::Index k = 0; k < q.rows(); ++k) {
      for (core::Index d = 0; d < q.cols(); ++d) {
        out[i++] = static_cast<char32_t>(static_cast<std::int32_t>(std::max(q(k, d) - shift, 0.0)));
      }
    }
    return core::ok();
  }
  std::size_t i = 0;
  for (core::Index k = 0; k < q.rows(); ++k) {
    for (core::Index d = 0; d < q.cols(); ++d, ++i) {
      const double v = q(k, d);
      if (!std::isfinite(v)) {
        return core::fail(core::Errc::non_finite, "coefficient at frequency " + std::to_string(k) +
                                                      ", dimension " + std::to_string(d) +
                                                      " is not finite");
      }
      const double shifted = v - shift;
      if (shifted > static_cast<double>(kMaxCodePoint)) {
        return core::fail(core::Errc::not_scalar_value, "coefficient " + std::to_string(v) +
                                                            " at frequency " + std::to_string(k) +
                                                            ", dimension " + std::to_string(d) +
                                                            " shifts above U+10FFFF");
      }
      const auto c = shifted <= 0.0 ? std::int64_t{0} : static_cast<std::int64_t>(shifted);
      if (!is_scalar_value(c)) {
        return core::fail(core::Errc::not_scalar_value,
                          "coefficient " + std::to_string(v) + " at frequency " +
                              std::to_string(k) + ", dimension " + std::to_string(d) +
                              " shifts to the surrogate code point " + std::to_string(c));
      }
      out[i] = static_cast<char32_t>(c);
    }
  }
  return core::ok();
}

namespace detail {

/// scale_and_round and to_code_points in one pass, for the common case: where the compiler
/// targets AVX-512, `out` (resized to H * D) gets the code points of rint(coeff * scale_d),
/// frequency-major, when every one is finite and below the surrogates, and the result is
/// true; otherwise false (`out` unspecified), and the caller takes the two steps, which find
/// the exact error. Each frequency's D coefficients are gathered eight dimensions to a
/// register (lane d scaled by scale_d), rounded in the current rounding mode as nearbyint,
/// shifted, clamped at 0 and stored as 32-bit code points in output order: no pass over an
/// intermediate matrix, and no strided scalar reads (docs/tokenizer.md).
inline bool quantize_to_code_points(const Eigen::Ref<const core::Chunk<double>>& coeff,
                                    std::span<const double> scale, std::int64_t min_token,
                                    std::vector<char32_t>& out) {
#if defined(__AVX512F__)
  const core::Index h = coeff.rows();
  const core::Index dim = coeff.cols();
  const core::Index stride = coeff.outerStride();
  if (h <= 0 || dim <= 0 || stride * dim > 0x7FFFFFFF || min_token <= -kFirstSurrogate ||
      min_token >= kFirstSurrogate) {
    return false;
  }
  out.resize(static_cast<std::size_t>(h * dim));
  const __m512d shift = _mm512_set1_pd(static_cast<double>(min_token));
  const __m512d zero = _mm512_setzero_pd();
  // q passes when -DBL_MAX <= q <= 0xD7FF + min_token: finite, and q - min_token below the
  // surrogates (exact: both bounds are integers of at most 17 bits). NaN fails both.
  const __m512d lowest = _mm512_set1_pd(-std::numeric_limits<double>::max());
  const __m512d top = _mm512_set1_pd(static_cast<double>(kFirstSurrogate - 1 + min_token));
  __mmask8 bad = 0;
  for (core::Index d0 = 0; d0 < dim; d0 += 8) {
    const core::Index lanes = std::min<core::Index>(8, dim - d0);
    const auto valid = static_cast<__mmask8>((1u << lanes) - 1);
    alignas(64) double lane_scale[8] = {};
    alignas(32) std::int32_t offsets[8] = {};
    for (core::Index l = 0; l < lanes; ++l) {
      lane_scale[l] = scale_of(scale, d0 + l);
      offsets[l] = static_cast<std::int32_t>((d0 + l) * stride);
    }
    const __m512d s = _mm512_load_pd(lane_scale);
    const __m256i index = _mm256_load_si256(reinterpret_cast<const __m256i*>(offsets));
    const double* row = coeff.data();
    char32_t* o = out.data() + d0;
    for (core::Index k = 0; k < h; ++k, ++row, o += dim) {
      const __m512d x = _mm512_mask_i32gather_pd(zero, valid, index, row, 8);
      const __m512d q = _mm512_roundscale_pd(_mm512_mul_pd(x, s), _MM_FROUND_CUR_DIRECTION);
      const __mmask8 good =
          _mm512_cmp_pd_mask(q, top, _CMP_LE_OQ) & _mm512_cmp_pd_mask(q, lowest, _CMP_GE_OQ);
      bad |= static_cast<__mmask8>(~good & valid);
      _mm256_mask_storeu_epi32(o, valid,
                               _mm512_cvttpd_epi32(_mm512_max_pd(_mm512_sub_pd(q, shift), zero)));
    }
  }
  return bad == 0;
#else
  (void)coeff, (void)scale, (void)min_token, (void)out;
  return false;
#endif
}

}  // namespace detail

/// The inverse of quantization: coeff[k][d] = (c_{k*D+d} + min_token) / scale_d for the
/// frequency-major code points `codes` (exactly coeff.size() of them; InvalidArgument otherwise).
template <typename S>
void dequantize(std::span<const char32_t> codes, std::int64_t min_token,
                std::span<const double> scale, Eigen::Ref<core::Chunk<S>> coeff) {
  check_scale(scale, coeff.cols());
  if (static_cast<core::Index>(codes.size()) != coeff.size()) {
    throw core::InvalidArgument("dequantize: " + std::to_string(codes.size()) +
                                " code points for a " + std::to_string(coeff.rows()) + " x " +
                                std::to_string(coeff.cols()) + " chunk");
  }
  const core::Index dim = coeff.cols();
  for (core::Index k = 0; k < coeff.rows(); ++k) {
    for (core::Index d = 0; d < dim; ++d) {
      const auto q = static_cast<double>(
          static_cast<std::int64_t>(codes[static_cast<std::size_t>(k * dim + d)]) + min_token);
      coeff(k, d) = S(q / scale_of(scale, d));
    }
  }
}

/// Appends the UTF-8 encoding of scalar value `c` to `out` (the caller ensures is_scalar_value).
using detail::append_utf8;

/// The UTF-8 string of code points: the text FAST hands to its BPE tokenizer.
inline void code_points_to_utf8(std::span<const char32_t> codes, std::string& out) {
  out.clear();
  for (const char32_t c : codes) append_utf8(c, out);
}

/// What decode_utf8 does with bytes that are not valid UTF-8.
enum class Utf8Errors {
  reject,   ///< Stop at the first invalid sequence (Errc::invalid_utf8).
  replace,  ///< Replace each maximal invalid subpart by U+FFFD, as Rust's String::from_utf8_lossy.
};

/// Decodes UTF-8 `bytes` into code points (clearing `out` first). With Utf8Errors::reject it
/// fails on the first invalid sequence naming its byte offset; with Utf8Errors::replace it
/// follows Rust's from_utf8_lossy (the Unicode "maximal subpart" practice): each maximal
/// prefix of a valid sequence that is cut short, and each byte that cannot start one, becomes
/// one U+FFFD. Overlong forms, surrogates and values above U+10FFFF are invalid.
inline core::Result<void> decode_utf8(std::string_view bytes, Utf8Errors errors,
                                      std::vector<char32_t>& out) {
  out.clear();
  std::size_t pos = 0;
  while (pos < bytes.size()) {
    const std::size_t start = pos;
    const char32_t cp = detail::decode_utf8_at(bytes, pos);
    // U+FFFD is also what an ill-formed sequence decodes to; only its own three bytes are valid.
    if (cp == detail::kReplacementChar && errors == Utf8Errors::reject &&
        bytes.substr(start, pos - start) != "\xEF\xBF\xBD") {
      return core::fail(core::Errc::invalid_utf8,
                        "decoded bytes are not valid UTF-8 at byte " + std::to_string(start));
    }
    out.push_back(cp);
  }
  return core::ok();
}

}  // namespace lrft::tokenizer
