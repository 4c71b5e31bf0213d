#pragma once
/// \file
/// The bases of the DCT (dct.hpp): the orthonormal DCT-II basis of a horizon H, its halves for
/// the symmetric DCT-II and the padded layouts of the AVX-512 kernels (detail/dct_avx512.hpp),
/// built once per H and scalar type and shared by all threads; and the symmetric DCT-II's
/// per-thread buffer.

#include "lrft/core/detail/cache_aligned.hpp"
#include "lrft/core/types.hpp"

#include <Eigen/Core>

#include <array>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <type_traits>
#include <vector>

namespace lrft::tokenizer::detail {

/// The horizon from which the DCT-II uses the basis's symmetry (tokenizer::kDctSplitHorizon).
inline constexpr core::Index kDctSplitHorizon = 48;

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

/// The largest H with padded bases for the AVX-512 kernel: 64 even frequencies, 8 registers
/// per column.
inline constexpr std::int64_t kDctKernelHorizon = 128;

/// The bases of one horizon H for Scalar: the H x H basis (rows: frequencies, columns: time
/// steps), its halves for the symmetric DCT-II, and the padded layouts the AVX-512 kernels
/// read (see dct.hpp).
template <typename Scalar>
struct DctBases {
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  Matrix full;    ///< C, H x H.
  Matrix even;    ///< C(2i, n) for n < H/2: ceil(H/2) x floor(H/2).
  Matrix odd;     ///< C(2i+1, n) for n < H/2: floor(H/2) x floor(H/2).
  Matrix middle;  ///< C(2i, (H-1)/2) for odd H (the odd rows are 0 there): ceil(H/2) x 1; empty for
                  ///< even H.
  /// For the AVX-512 kernel (dct_split_kernel; double, H from kDctSplitHorizon to
  /// kDctKernelHorizon, else empty): the even
  /// rows as ceil(H/2) columns, the middle column last for odd H, each of padded_rows entries
  /// (ceil(H/2) rounded up to 8, the rest zero) ...
  core::detail::CacheAlignedVector<Scalar> padded_even;
  core::detail::CacheAlignedVector<Scalar>
      padded_odd;  ///< ... and the odd rows alike (a zero last column for odd H).
  /// For the AVX-512 DCT-III kernel (idct_split_kernel), the transposes: even row 2i as column
  /// i over the ceil(H/2) first time steps (the middle one included for odd H), padded alike ...
  core::detail::CacheAlignedVector<Scalar> padded_inverse_even;
  /// ... and odd row 2i+1 as column i over the floor(H/2) first time steps (zero past them,
  /// and a zero last column for odd H).
  core::detail::CacheAlignedVector<Scalar> padded_inverse_odd;
  /// For the AVX-512 product kernel below kDctSplitHorizon (product_kernel; double only, else
  /// empty): C's columns, each of padded_rows entries (H rounded up to 8, the rest zero) ...
  core::detail::CacheAlignedVector<Scalar> padded_columns;
  /// ... and C's rows alike (the columns of C^T, for the DCT-III).
  core::detail::CacheAlignedVector<Scalar> padded_inverse_columns;
  std::int64_t padded_rows = 0;

  explicit DctBases(std::int64_t h) : full(h, h) {
    for (std::int64_t k = 0; k < h; ++k) {
      for (std::int64_t n = 0; n < h; ++n)
        full(k, n) = Scalar(static_cast<double>(dct_basis_entry(k, n, h)));
    }
    const std::int64_t half = h / 2;
    const std::int64_t evens = (h + 1) / 2;
    even = full(Eigen::seqN(0, evens, 2), Eigen::seqN(0, half));
    odd = full(Eigen::seqN(1, half, 2), Eigen::seqN(0, half));
    if (h % 2 == 1) middle = full(Eigen::seqN(0, evens, 2), Eigen::seqN(half, 1));
    if (!std::is_same_v<Scalar, double> || h > kDctKernelHorizon) return;
    if (h < kDctSplitHorizon) {
      padded_rows = (h + 7) / 8 * 8;
      padded_columns.assign(static_cast<std::size_t>(padded_rows * h), Scalar(0));
      padded_inverse_columns.assign(static_cast<std::size_t>(padded_rows * h), Scalar(0));
      for (std::int64_t k = 0; k < h; ++k) {
        for (std::int64_t n = 0; n < h; ++n) {
          padded_columns[static_cast<std::size_t>(n * padded_rows + k)] = full(k, n);
          padded_inverse_columns[static_cast<std::size_t>(k * padded_rows + n)] = full(k, n);
        }
      }
      return;
    }
    padded_rows = (evens + 7) / 8 * 8;
    padded_even.assign(static_cast<std::size_t>(padded_rows * evens), Scalar(0));
    padded_odd.assign(static_cast<std::size_t>(padded_rows * evens), Scalar(0));
    padded_inverse_even.assign(static_cast<std::size_t>(padded_rows * evens), Scalar(0));
    padded_inverse_odd.assign(static_cast<std::size_t>(padded_rows * evens), Scalar(0));
    const auto at = [&](std::int64_t column, std::int64_t row) {
      return static_cast<std::size_t>(column * padded_rows + row);
    };
    for (std::int64_t n = 0; n < evens; ++n) {
      for (std::int64_t i = 0; i < evens; ++i) {
        padded_even[at(n, i)] = full(2 * i, n);
        padded_inverse_even[at(i, n)] = full(2 * i, n);
      }
      if (n == half) continue;  // the middle time step of odd H: no odd rows
      for (std::int64_t i = 0; i < half; ++i) {
        padded_odd[at(n, i)] = full(2 * i + 1, n);
        padded_inverse_odd[at(i, n)] = full(2 * i + 1, n);
      }
    }
  }
};

/// The symmetric DCT-II's inputs of one column x (H = h, from kDctSplitHorizon), the same in
/// every kernel: sums[n] = x[n] + x[h-1-n] and differences[n] = x[n] - x[h-1-n] for n < h/2,
/// and for odd h also sums[h/2] = x[h/2], differences[h/2] = 0.
inline void symmetric_inputs(const double* x, Eigen::Index h, double* sums, double* differences) {
  const Eigen::Index half = h / 2;
  for (Eigen::Index n = 0; n < half; ++n) {
    sums[n] = x[n] + x[h - 1 - n];
    differences[n] = x[n] - x[h - 1 - n];
  }
  if (h % 2 == 1) {
    sums[half] = x[half];
    differences[half] = 0.0;
  }
}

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
      const DctBases<Scalar>* found =
          direct_[static_cast<std::size_t>(h)].load(std::memory_order_acquire);
      if (found != nullptr) return *found;
    }
    const std::lock_guard lock(mutex_);
    auto& slot = built_[h];
    if (!slot) {
      slot = std::make_unique<DctBases<Scalar>>(h);
      if (h <= kDirect)
        direct_[static_cast<std::size_t>(h)].store(slot.get(), std::memory_order_release);
    }
    return *slot;
  }

  std::array<std::atomic<const DctBases<Scalar>*>, kDirect + 1> direct_{};
  std::mutex mutex_;
  std::map<std::int64_t, std::unique_ptr<DctBases<Scalar>>> built_;
};

/// The symmetric DCT-II's per-thread storage (see dct.hpp): one buffer that only grows,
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

}  // namespace lrft::tokenizer::detail
