#pragma once
/// \file
/// The orthonormal DCT-II and its inverse (DCT-III) along the time axis (the columns) of an
/// H x D action chunk, equal to scipy.fft.dct(x, type=2, norm="ortho", axis=0) and
/// scipy.fft.idct(x, type=2, norm="ortho", axis=0), the transforms FAST applies.
///
///     X[k][d] = s_k * sum_{n=0}^{H-1} x[n][d] * cos(pi * k * (2n + 1) / (2H)),
///     s_0 = sqrt(1 / H), s_k = sqrt(2 / H) for k > 0;
///     x[n][d] = sum_{k=0}^{H-1} s_k * X[k][d] * cos(pi * k * (2n + 1) / (2H)).
///
/// Both are products with a precomputed H x H orthonormal basis C (dct: C x, idct: C^T x),
/// built once per H and scalar type, shared by all threads, and never reallocated
/// (detail/dct_bases.hpp). The products are Eigen's blocked matrix products, whose packing
/// buffers live on the stack at these sizes.
///
/// From H = kDctSplitHorizon the DCT-II uses the basis's symmetry, C(k, H-1-n) = (-1)^k C(k, n):
/// the even frequencies are a product with the sums x[n] + x[H-1-n], the odd ones with the
/// differences, two products of a quarter of the size each (half the multiplications). The
/// result differs from the plain product only by rounding (about 1e-16 relative). The sums,
/// differences and products live in a per-thread buffer that only grows.
///
/// In double precision up to H = 128 (kDctKernelHorizon) kernels take the transforms instead of
/// Eigen's products (detail/dct_kernels.hpp): AVX-512, AVX2 or SSE2, chosen at run time by what
/// the CPU has (lrft/core/cpu.hpp), whatever the flags the program was compiled with, and equal
/// bit for bit (the same chain of fused multiply-adds per output). From kDctSplitHorizon they
/// use the symmetry above for both transforms: the DCT-II as the even and odd frequencies of the
/// sums and differences, the DCT-III as x[n] = E[n] + O[n] and x[H-1-n] = E[n] - O[n] with E
/// and O the sums over the even and the odd frequencies; below it, the product with the padded
/// columns of C (or of C^T). The AVX-512 kernels keep the even and the odd frequencies of two
/// dimensions in registers and interleave them into the output column
/// (detail/dct_avx512.hpp). Past kDctKernelHorizon, and in single precision, Eigen's products.
/// What each of these gains, measured: docs/tokenizer.md.

#include "lrft/core/errors.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/detail/dct_bases.hpp"
#include "lrft/tokenizer/detail/dct_kernels.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <type_traits>

namespace lrft::tokenizer {

/// The horizon from which dct_ortho uses the basis's symmetry (see the file comment).
inline constexpr core::Index kDctSplitHorizon = detail::kDctSplitHorizon;

namespace detail {

template <typename S>
void check_dct_shapes(const Eigen::Ref<const core::Chunk<S>>& in,
                      const Eigen::Ref<core::Chunk<S>>& out, const char* what) {
  if (in.rows() <= 0 || in.cols() <= 0) {
    throw core::InvalidArgument(std::string(what) + ": chunk of shape " +
                                std::to_string(in.rows()) + " x " + std::to_string(in.cols()) +
                                " (H and D must be positive)");
  }
  if (out.rows() != in.rows() || out.cols() != in.cols()) {
    throw core::InvalidArgument(std::string(what) + ": output of shape " +
                                std::to_string(out.rows()) + " x " + std::to_string(out.cols()) +
                                " for input " + std::to_string(in.rows()) + " x " +
                                std::to_string(in.cols()));
  }
  if (in.data() == out.data()) {
    throw core::InvalidArgument(std::string(what) + ": input and output must not alias");
  }
}

}  // namespace detail

/// The orthonormal DCT-II basis for horizon `h` (row k = frequency k), cached; h must be > 0.
template <typename Scalar = double>
[[nodiscard]] const Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>& dct_basis(
    core::Index h) {
  if (h <= 0)
    throw core::InvalidArgument("dct_basis: horizon must be positive, got " + std::to_string(h));
  return detail::DctBasisCache<Scalar>::get(static_cast<std::int64_t>(h)).full;
}

/// out = DCT-II(in) along columns, orthonormal (scipy.fft.dct(in, norm="ortho", axis=0)).
/// `out` must have in's shape and not alias it; throws InvalidArgument otherwise. Allocates
/// nothing once the basis for this H exists and (from kDctSplitHorizon) this thread has seen a
/// chunk of this size or larger.
template <typename S>
void dct_ortho(const Eigen::Ref<const core::Chunk<S>>& in, Eigen::Ref<core::Chunk<S>> out) {
  detail::check_dct_shapes<S>(in, out, "dct_ortho");
  const core::Index h = in.rows();
  const auto& bases = detail::DctBasisCache<S>::get(static_cast<std::int64_t>(h));
  if constexpr (std::is_same_v<S, double>) {
    if (detail::dct_kernel<false>(bases, in, out)) return;
  }
  if (h < kDctSplitHorizon) {
    out.noalias() = bases.full * in;
    return;
  }
  const core::Index half = h / 2;
  const core::Index evens = bases.even.rows();
  auto& buf = detail::DctSplitBuffers<S>::local(h, in.cols());
  auto sums = buf.sums();
  auto differences = buf.differences();
  auto even = buf.even();
  auto odd = buf.odd();
  const auto top = in.topRows(half);
  const auto bottom = in.bottomRows(half).colwise().reverse();
  sums.noalias() = top + bottom;
  differences.noalias() = top - bottom;
  even.noalias() = bases.even * sums;
  if (h % 2 == 1) even.noalias() += bases.middle * in.row(half);
  odd.noalias() = bases.odd * differences;
  out(Eigen::seqN(0, evens, 2), Eigen::all) = even;
  out(Eigen::seqN(1, half, 2), Eigen::all) = odd;
}

/// out = DCT-III(in) along columns, orthonormal: the inverse of dct_ortho
/// (scipy.fft.idct(in, norm="ortho", axis=0)). Same preconditions as dct_ortho.
template <typename S>
void idct_ortho(const Eigen::Ref<const core::Chunk<S>>& in, Eigen::Ref<core::Chunk<S>> out) {
  detail::check_dct_shapes<S>(in, out, "idct_ortho");
  const auto& bases = detail::DctBasisCache<S>::get(static_cast<std::int64_t>(in.rows()));
  if constexpr (std::is_same_v<S, double>) {
    if (detail::dct_kernel<true>(bases, in, out)) return;
  }
  out.noalias() = bases.full.transpose() * in;
}

/// DCT-II of a chunk, returned by value (allocates the result).
template <typename S>
[[nodiscard]] core::Chunk<S> dct_ortho(const Eigen::Ref<const core::Chunk<S>>& in) {
  core::Chunk<S> out(in.rows(), in.cols());
  dct_ortho<S>(in, out);
  return out;
}

/// DCT-III (inverse DCT-II) of a chunk, returned by value (allocates the result).
template <typename S>
[[nodiscard]] core::Chunk<S> idct_ortho(const Eigen::Ref<const core::Chunk<S>>& in) {
  core::Chunk<S> out(in.rows(), in.cols());
  idct_ortho<S>(in, out);
  return out;
}

}  // namespace lrft::tokenizer
