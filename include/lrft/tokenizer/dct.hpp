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
/// built once per H and scalar type, shared by all threads, and never reallocated. The
/// products are Eigen's blocked matrix products (three times faster than coefficient-wise
/// dot products at H = 50; Eigen itself switches to the coefficient-wise product for tiny
/// shapes), whose packing buffers live on the stack at these sizes.
///
/// From H = kDctSplitHorizon the DCT-II uses the basis's symmetry, C(k, H-1-n) = (-1)^k C(k, n):
/// the even frequencies are a product with the sums x[n] + x[H-1-n], the odd ones with the
/// differences, two products of a quarter of the size each: half the multiplications, and
/// measured 22 % less time at H = 50 and 30 % at H = 64 and 100, but no gain at H = 40 and
/// below, hence the threshold. The result differs from the plain product only by rounding
/// (about 1e-16 relative). The sums, differences and products live in a per-thread buffer that
/// only grows.

#include "lrft/core/errors.hpp"
#include "lrft/core/types.hpp"

#include <Eigen/Core>

#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace lrft::tokenizer {

namespace detail {

/// The DCT-II orthonormal basis entry C(k, n) = s_k cos(pi k (2n+1) / (2H)), computed in long
/// double with the angle reduced exactly (k (2n+1) mod 4H) before the cosine.
inline long double dct_basis_entry(std::int64_t k, std::int64_t n, std::int64_t h) {
  const std::int64_t period = 4 * h;
  const std::int64_t m = (k * (2 * n + 1)) % period;
  constexpr long double pi = 3.141592653589793238462643383279502884L;
  const long double angle = pi * static_cast<long double>(m) / static_cast<long double>(2 * h);
  const long double s = k == 0 ? std::sqrt(1.0L / static_cast<long double>(h))
                               : std::sqrt(2.0L / static_cast<long double>(h));
  return s * std::cos(angle);
}

/// The bases of one horizon H for Scalar: the H x H basis (rows: frequencies, columns: time
/// steps) and its halves for the symmetric DCT-II (see the file comment).
template <typename Scalar>
struct DctBases {
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  Matrix full;    ///< C, H x H.
  Matrix even;    ///< C(2i, n) for n < H/2: ceil(H/2) x floor(H/2).
  Matrix odd;     ///< C(2i+1, n) for n < H/2: floor(H/2) x floor(H/2).
  Matrix middle;  ///< C(2i, (H-1)/2) for odd H (the odd rows are 0 there): ceil(H/2) x 1; empty for even H.

  explicit DctBases(std::int64_t h) : full(h, h) {
    for (std::int64_t k = 0; k < h; ++k) {
      for (std::int64_t n = 0; n < h; ++n) full(k, n) = Scalar(static_cast<double>(dct_basis_entry(k, n, h)));
    }
    const std::int64_t half = h / 2;
    const std::int64_t evens = (h + 1) / 2;
    even = full(Eigen::seqN(0, evens, 2), Eigen::seqN(0, half));
    odd = full(Eigen::seqN(1, half, 2), Eigen::seqN(0, half));
    if (h % 2 == 1) middle = full(Eigen::seqN(0, evens, 2), Eigen::seqN(half, 1));
  }
};

/// DctBases cached per H: H <= kDirect in a lock-free table of pointers filled once; larger H
/// in a map under a mutex.
template <typename Scalar>
class DctBasisCache {
 public:
  static constexpr std::int64_t kDirect = 128;

  static const DctBases<Scalar>& get(std::int64_t h) {
    static DctBasisCache cache;
    return cache.lookup(h);
  }

 private:
  const DctBases<Scalar>& lookup(std::int64_t h) {
    if (h <= kDirect) {
      const DctBases<Scalar>* found = direct_[static_cast<std::size_t>(h)].load(std::memory_order_acquire);
      if (found != nullptr) return *found;
    }
    const std::lock_guard lock(mutex_);
    auto& slot = built_[h];
    if (!slot) {
      slot = std::make_unique<DctBases<Scalar>>(h);
      if (h <= kDirect) direct_[static_cast<std::size_t>(h)].store(slot.get(), std::memory_order_release);
    }
    return *slot;
  }

  std::array<std::atomic<const DctBases<Scalar>*>, kDirect + 1> direct_{};
  std::mutex mutex_;
  std::map<std::int64_t, std::unique_ptr<DctBases<Scalar>>> built_;
};

/// The symmetric DCT-II's per-thread storage (see the file comment): one buffer that only grows,
/// viewed as the sums, the differences and the even and odd products of the current shape.
template <typename Scalar>
class DctSplitBuffers {
 public:
  using Map = Eigen::Map<Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>>;

  /// This thread's storage, viewed for an h x d chunk.
  static DctSplitBuffers& local(Eigen::Index h, Eigen::Index d) {
    thread_local DctSplitBuffers buffers;
    buffers.half_ = h / 2;
    buffers.evens_ = h - h / 2;
    buffers.d_ = d;
    buffers.storage_.resize(static_cast<std::size_t>((3 * buffers.half_ + buffers.evens_) * d));
    return buffers;
  }

  Map sums() { return Map(storage_.data(), half_, d_); }
  Map differences() { return Map(storage_.data() + half_ * d_, half_, d_); }
  Map odd() { return Map(storage_.data() + 2 * half_ * d_, half_, d_); }
  Map even() { return Map(storage_.data() + 3 * half_ * d_, evens_, d_); }

 private:
  std::vector<Scalar> storage_;
  Eigen::Index half_ = 0, evens_ = 0, d_ = 0;
};

template <typename S>
void check_dct_shapes(const Eigen::Ref<const core::Chunk<S>>& in, const Eigen::Ref<core::Chunk<S>>& out,
                      const char* what) {
  if (in.rows() <= 0 || in.cols() <= 0) {
    throw core::InvalidArgument(std::string(what) + ": chunk of shape " + std::to_string(in.rows()) +
                                " x " + std::to_string(in.cols()) + " (H and D must be positive)");
  }
  if (out.rows() != in.rows() || out.cols() != in.cols()) {
    throw core::InvalidArgument(std::string(what) + ": output of shape " + std::to_string(out.rows()) +
                                " x " + std::to_string(out.cols()) + " for input " +
                                std::to_string(in.rows()) + " x " + std::to_string(in.cols()));
  }
  if (in.data() == out.data()) {
    throw core::InvalidArgument(std::string(what) + ": input and output must not alias");
  }
}

}  // namespace detail

/// The orthonormal DCT-II basis for horizon `h` (row k = frequency k), cached; h must be > 0.
template <typename Scalar = double>
[[nodiscard]] const Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>& dct_basis(core::Index h) {
  if (h <= 0) throw core::InvalidArgument("dct_basis: horizon must be positive, got " + std::to_string(h));
  return detail::DctBasisCache<Scalar>::get(static_cast<std::int64_t>(h)).full;
}

/// The horizon from which dct_ortho uses the basis's symmetry (see the file comment).
inline constexpr core::Index kDctSplitHorizon = 48;

/// out = DCT-II(in) along columns, orthonormal (scipy.fft.dct(in, norm="ortho", axis=0)).
/// `out` must have in's shape and not alias it; throws InvalidArgument otherwise. Allocates
/// nothing once the basis for this H exists and (from kDctSplitHorizon) this thread has seen a
/// chunk of this size or larger.
template <typename S>
void dct_ortho(const Eigen::Ref<const core::Chunk<S>>& in, Eigen::Ref<core::Chunk<S>> out) {
  detail::check_dct_shapes<S>(in, out, "dct_ortho");
  const core::Index h = in.rows();
  if (h < kDctSplitHorizon) {
    out.noalias() = dct_basis<S>(h) * in;
    return;
  }
  const auto& bases = detail::DctBasisCache<S>::get(static_cast<std::int64_t>(h));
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
  out.noalias() = dct_basis<S>(in.rows()).transpose() * in;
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
