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
#include "lrft/tokenizer/detail/quantize_kernels.hpp"
#include "lrft/tokenizer/detail/utf8.hpp"

#include <Eigen/Core>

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
  return detail::quantize_kernels::scale_of(scale, d);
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
