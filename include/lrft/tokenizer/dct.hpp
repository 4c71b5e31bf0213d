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
///
/// Where the compiler targets AVX-512, the symmetric DCT-II in double precision (H from
/// kDctSplitHorizon to 128) is one kernel instead of Eigen's two products: both halves of the
/// basis are stored with each column padded to whole registers, and a pass over the time steps
/// keeps the even and the odd frequencies of two dimensions in registers (one dimension from
/// H = 97), then interleaves them into the output column. 2.1 times faster than the two
/// products at H = 50, D = 14 (1 270 against 2 700 cycles). The DCT-III uses the same symmetry
/// there, x[n] = E[n] + O[n] and x[H-1-n] = E[n] - O[n] with E and O the sums over the even and
/// the odd frequencies: a pass over the frequency pairs keeps E and O of the first ceil(H/2)
/// time steps of two dimensions in registers (transposed padded bases), then stores their sum
/// and their reversed difference; it took FAST's 50 x 14 decode from about 7 500 to 4 500
/// cycles per chunk (Eigen's product of the whole transposed basis before). Below
/// kDctSplitHorizon both transforms are one more kernel there, the product with the padded
/// columns of C (or of C^T) accumulated in registers for up to four dimensions at a time, in
/// place of Eigen's product and its packing (FAST's 10 x 7 encode 9 % and decode 40 % less
/// time). Past kDctKernelHorizon, in single precision and without AVX-512, Eigen's products.

#include "lrft/core/errors.hpp"
#include "lrft/core/types.hpp"

#include <Eigen/Core>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <type_traits>
#include <vector>

namespace lrft::tokenizer {

/// The horizon from which dct_ortho uses the basis's symmetry (see the file comment).
inline constexpr core::Index kDctSplitHorizon = 48;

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

/// The largest H with padded bases for the AVX-512 kernel: 64 even frequencies, 8 registers
/// per column.
inline constexpr std::int64_t kDctKernelHorizon = 128;

/// The bases of one horizon H for Scalar: the H x H basis (rows: frequencies, columns: time
/// steps), its halves for the symmetric DCT-II, and the padded layouts the AVX-512 kernels
/// read (see the file comment).
template <typename Scalar>
struct DctBases {
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  Matrix full;    ///< C, H x H.
  Matrix even;    ///< C(2i, n) for n < H/2: ceil(H/2) x floor(H/2).
  Matrix odd;     ///< C(2i+1, n) for n < H/2: floor(H/2) x floor(H/2).
  Matrix middle;  ///< C(2i, (H-1)/2) for odd H (the odd rows are 0 there): ceil(H/2) x 1; empty for even H.
  /// For the AVX-512 kernel (dct_split_kernel; double, H from kDctSplitHorizon to
  /// kDctKernelHorizon, else empty): the even
  /// rows as ceil(H/2) columns, the middle column last for odd H, each of padded_rows entries
  /// (ceil(H/2) rounded up to 8, the rest zero) ...
  std::vector<Scalar, Eigen::aligned_allocator<Scalar>> padded_even;
  std::vector<Scalar, Eigen::aligned_allocator<Scalar>> padded_odd;  ///< ... and the odd rows alike (a zero last column for odd H).
  /// For the AVX-512 DCT-III kernel (idct_split_kernel), the transposes: even row 2i as column
  /// i over the ceil(H/2) first time steps (the middle one included for odd H), padded alike ...
  std::vector<Scalar, Eigen::aligned_allocator<Scalar>> padded_inverse_even;
  /// ... and odd row 2i+1 as column i over the floor(H/2) first time steps (zero past them,
  /// and a zero last column for odd H).
  std::vector<Scalar, Eigen::aligned_allocator<Scalar>> padded_inverse_odd;
  /// For the AVX-512 product kernel below kDctSplitHorizon (product_kernel; double only, else
  /// empty): C's columns, each of padded_rows entries (H rounded up to 8, the rest zero) ...
  std::vector<Scalar, Eigen::aligned_allocator<Scalar>> padded_columns;
  /// ... and C's rows alike (the columns of C^T, for the DCT-III).
  std::vector<Scalar, Eigen::aligned_allocator<Scalar>> padded_inverse_columns;
  std::int64_t padded_rows = 0;

  explicit DctBases(std::int64_t h) : full(h, h) {
    for (std::int64_t k = 0; k < h; ++k) {
      for (std::int64_t n = 0; n < h; ++n) full(k, n) = Scalar(static_cast<double>(dct_basis_entry(k, n, h)));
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
    const auto at = [&](std::int64_t column, std::int64_t row) { return static_cast<std::size_t>(column * padded_rows + row); };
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

#if defined(__AVX512F__)

/// The mask of a register's first n doubles: none for n <= 0, all eight from n = 8.
inline __mmask8 first_lanes(Eigen::Index n) noexcept {
  return static_cast<__mmask8>(n >= 8 ? 0xFF : n <= 0 ? 0 : (1u << n) - 1);
}

/// The accumulation both split kernels share: for m < terms, even[q][j] += column m of
/// `even_basis` times even_value(j, m) and odd[q][j] += column m of `odd_basis` times
/// odd_value(j, m), each column P registers of 8 rows (the padded layouts of DctBases).
/// Always inlined: called out of line, the accumulators went through memory (decode 2 to 3 %
/// slower).
template <int P, int C, typename EvenValue, typename OddValue>
[[gnu::always_inline]] inline void accumulate_halves(const double* even_basis, const double* odd_basis, Eigen::Index terms, EvenValue even_value,
                       OddValue odd_value, __m512d (&even)[P][C], __m512d (&odd)[P][C]) {
  for (int q = 0; q < P; ++q) {
    for (int j = 0; j < C; ++j) even[q][j] = odd[q][j] = _mm512_setzero_pd();
  }
  for (Eigen::Index m = 0; m < terms; ++m) {
    const double* e = even_basis + m * 8 * P;
    const double* o = odd_basis + m * 8 * P;
    __m512d s[C];
    __m512d d[C];
    for (int j = 0; j < C; ++j) {
      s[j] = _mm512_set1_pd(even_value(j, m));
      d[j] = _mm512_set1_pd(odd_value(j, m));
    }
    for (int q = 0; q < P; ++q) {
      const __m512d ev = _mm512_loadu_pd(e + 8 * q);
      const __m512d od = _mm512_loadu_pd(o + 8 * q);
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
void dct_split_kernel(const DctBases<double>& b, Eigen::Index h, const double* const* x, double* const* y) {
  const Eigen::Index half = h / 2;
  const Eigen::Index terms = h - half;
  alignas(64) double sums[C][8 * P];
  alignas(64) double differences[C][8 * P];
  for (int j = 0; j < C; ++j) {
    for (Eigen::Index n = 0; n < half; ++n) {
      sums[j][n] = x[j][n] + x[j][h - 1 - n];
      differences[j][n] = x[j][n] - x[j][h - 1 - n];
    }
    if (terms > half) {
      sums[j][half] = x[j][half];
      differences[j][half] = 0.0;
    }
  }
  __m512d even[P][C];
  __m512d odd[P][C];
  accumulate_halves<P, C>(
      b.padded_even.data(), b.padded_odd.data(), terms, [&](int j, Eigen::Index n) { return sums[j][n]; },
      [&](int j, Eigen::Index n) { return differences[j][n]; }, even, odd);
  // Rows 16q .. 16q+15 of a column are even[q] and odd[q] interleaved.
  const __m512i low = _mm512_set_epi64(11, 3, 10, 2, 9, 1, 8, 0);
  const __m512i high = _mm512_set_epi64(15, 7, 14, 6, 13, 5, 12, 4);
  for (int j = 0; j < C; ++j) {
    for (int q = 0; q < P; ++q) {
      const Eigen::Index at = 16 * q;
      if (at >= h) break;
      _mm512_mask_storeu_pd(y[j] + at, first_lanes(h - at), _mm512_permutex2var_pd(even[q][j], low, odd[q][j]));
      _mm512_mask_storeu_pd(y[j] + at + 8, first_lanes(h - at - 8), _mm512_permutex2var_pd(even[q][j], high, odd[q][j]));
    }
  }
}

/// The symmetric DCT-III of C columns (x[j], stride-free, H = h) into y[j], the inverse of
/// dct_split_kernel with the transposed padded bases of `b`: the registers hold the even part
/// E[n] = sum_i C(2i, n) X[2i] and the odd part O[n] = sum_i C(2i+1, n) X[2i+1] of the first
/// ceil(H/2) time steps of two columns, one frequency pair at a time; then y[n] = E[n] + O[n]
/// and y[h-1-n] = E[n] - O[n] (reversed in the register), stored under masks.
template <int P, int C>
void idct_split_kernel(const DctBases<double>& b, Eigen::Index h, const double* const* x, double* const* y) {
  const Eigen::Index half = h / 2;
  const Eigen::Index terms = h - half;
  __m512d even[P][C];
  __m512d odd[P][C];
  accumulate_halves<P, C>(
      b.padded_inverse_even.data(), b.padded_inverse_odd.data(), terms,
      [&](int j, Eigen::Index i) { return x[j][2 * i]; },
      [&](int j, Eigen::Index i) { return i < half ? x[j][2 * i + 1] : 0.0; },  // odd H: no frequency H
      even, odd);
  const __m512i reverse = _mm512_set_epi64(0, 1, 2, 3, 4, 5, 6, 7);
  for (int j = 0; j < C; ++j) {
    for (int q = 0; q < P; ++q) {
      const Eigen::Index at = 8 * q;
      if (at >= terms) break;
      _mm512_mask_storeu_pd(y[j] + at, first_lanes(terms - at), _mm512_add_pd(even[q][j], odd[q][j]));
      if (at >= half) continue;
      // Lane m of the reversed difference is time step h-8-at+m, mirror of n = at+7-m; only
      // n < half is stored. (h-8-at >= 0: at < half and h >= kDctSplitHorizon.)
      const auto second = static_cast<__mmask8>(~first_lanes(at + 8 - half));
      _mm512_mask_storeu_pd(y[j] + (h - 8 - at), second,
                            _mm512_permutexvar_pd(reverse, _mm512_sub_pd(even[q][j], odd[q][j])));
    }
  }
}

/// The product out = M in with the padded columns of M (C for the DCT-II, C^T for the
/// DCT-III) below kDctSplitHorizon, for C columns (x[j], stride-free, H = h) into y[j]: per
/// time step (or frequency) m, column m of M times x[j][m], accumulated in P registers per
/// column; stored under a mask past row h.
template <int P, int C>
void product_kernel(const double* padded, Eigen::Index h, const double* const* x, double* const* y) {
  __m512d sum[P][C];
  for (int q = 0; q < P; ++q) {
    for (int j = 0; j < C; ++j) sum[q][j] = _mm512_setzero_pd();
  }
  for (Eigen::Index m = 0; m < h; ++m) {
    const double* column = padded + m * 8 * P;
    __m512d v[C];
    for (int j = 0; j < C; ++j) v[j] = _mm512_set1_pd(x[j][m]);
    for (int q = 0; q < P; ++q) {
      const __m512d c = _mm512_loadu_pd(column + 8 * q);
      for (int j = 0; j < C; ++j) sum[q][j] = _mm512_fmadd_pd(c, v[j], sum[q][j]);
    }
  }
  for (int j = 0; j < C; ++j) {
    for (int q = 0; q < P; ++q) {
      _mm512_mask_storeu_pd(y[j] + 8 * q, first_lanes(h - 8 * q), sum[q][j]);
    }
  }
}

/// A kernel (given as `kernel(columns, x, y)` with columns a std::integral_constant) over all
/// columns of `in`, Group at a time and the rest one by one.
template <int Group, typename Kernel>
void column_groups(const Eigen::Ref<const core::Chunk<double>>& in, Eigen::Ref<core::Chunk<double>> out,
                   Kernel&& kernel) {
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
      column_groups<P <= 3 ? 4 : 2>(in, out, [&](auto columns, const double* const* x, double* const* y) {
        product_kernel<P, decltype(columns)::value>(padded, h, x, y);
      });
      return true;
    }
    column_groups<P <= 6 ? 2 : 1>(in, out, [&](auto columns, const double* const* x, double* const* y) {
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
    case 1: return run(std::integral_constant<int, 1>{});
    case 2: return run(std::integral_constant<int, 2>{});
    case 3: return run(std::integral_constant<int, 3>{});
    case 4: return run(std::integral_constant<int, 4>{});
    case 5: return run(std::integral_constant<int, 5>{});
    case 6: return run(std::integral_constant<int, 6>{});
    case 7: return run(std::integral_constant<int, 7>{});
    case 8: return run(std::integral_constant<int, 8>{});
    default: return false;
  }
}
#endif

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

/// out = DCT-II(in) along columns, orthonormal (scipy.fft.dct(in, norm="ortho", axis=0)).
/// `out` must have in's shape and not alias it; throws InvalidArgument otherwise. Allocates
/// nothing once the basis for this H exists and (from kDctSplitHorizon) this thread has seen a
/// chunk of this size or larger.
template <typename S>
void dct_ortho(const Eigen::Ref<const core::Chunk<S>>& in, Eigen::Ref<core::Chunk<S>> out) {
  detail::check_dct_shapes<S>(in, out, "dct_ortho");
  const core::Index h = in.rows();
  const auto& bases = detail::DctBasisCache<S>::get(static_cast<std::int64_t>(h));
#if defined(__AVX512F__)
  if constexpr (std::is_same_v<S, double>) {
    if (detail::dct_avx512<false>(bases, in, out)) return;
  }
#endif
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
#if defined(__AVX512F__)
  if constexpr (std::is_same_v<S, double>) {
    if (detail::dct_avx512<true>(bases, in, out)) return;
  }
#endif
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
