#pragma once
/// \file
/// exp of a SIMD packet of doubles without a division, for the GRPO loss's token kernel (two
/// exponentials per token with the k3 estimator). Eigen 3.4's pexp for double evaluates a
/// rational approximation (one division per packet) and scales by 2^n in four factors; this one
/// evaluates a polynomial and scales in one step where the instruction set has one:
///
///     n = round(x / ln 2),  r = x - n ln 2 (Cody-Waite: ln 2 = C1 + C2, n C1 exact),  |r| <= ln 2
///     / 2 exp(x) = 2^n * p(r),  p the degree-11 Chebyshev interpolant of exp on [-ln 2 / 2, ln 2 /
///     2]
///
/// p's relative error is 4.2e-18 (0.02 ulp); with the rounding of its Horner evaluation the
/// result is within 1 ulp of exp(x) for every finite x, as accurate as Eigen's pexp. x is
/// clamped to [-746, 710] first, so that exp(x) is +inf above ln(DBL_MAX) = 709.78, rounds to a
/// subnormal or to +0 below -708.4, +inf for x = +inf, +0 for -inf, and NaN for NaN.

#include <Eigen/Core>

namespace lrft::rl::detail {

// Eigen's packet types are SIMD vector types whose alignment attributes GCC reports as ignored
// when they are template arguments; Eigen silences the same warning in its own headers.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wignored-attributes"
#endif

/// p * 2^n for a packet of integer-valued n in [-1076, 1025]: Eigen's ldexp (exact, handles
/// overflow, underflow and subnormals) for packet types without a faster path below.
template <typename Packet>
EIGEN_STRONG_INLINE Packet scale_by_pow2(const Packet& p, const Packet& n) {
  return Eigen::internal::pldexp(p, n);
}

#if defined(EIGEN_VECTORIZE_AVX512)
/// p * 2^n in one instruction (vscalefpd: exact, overflows to inf, rounds once into subnormals).
EIGEN_STRONG_INLINE Eigen::internal::Packet8d scale_by_pow2(const Eigen::internal::Packet8d& p,
                                                            const Eigen::internal::Packet8d& n) {
  return _mm512_scalef_pd(p, n);
}
#endif

/// 1.5 * 2^52: x + this - this is x rounded to an integer (to nearest) for |x| < 2^51.
inline constexpr double kRoundShifter = 6755399441055744.0;

#if defined(EIGEN_VECTORIZE_SSE2) || defined(EIGEN_VECTORIZE_AVX2)
/// 2^k for integer-valued doubles k in [-1022, 1023]: k + 1023 lands in the low mantissa bits
/// of k + (2^52 + 1023), and a 64-bit shift by 52 moves it into the exponent field.
inline constexpr double kPow2Magic = 4503599627370496.0 + 1023.0;
#endif

#if defined(EIGEN_VECTORIZE_AVX2)
/// p * 2^n as p * 2^h * 2^(n - h), h = n / 2 rounded to an integer: both factors normal, each
/// product exact unless the result is subnormal.
EIGEN_STRONG_INLINE Eigen::internal::Packet4d scale_by_pow2(const Eigen::internal::Packet4d& p,
                                                            const Eigen::internal::Packet4d& n) {
  namespace ei = Eigen::internal;
  const ei::Packet4d magic = ei::pset1<ei::Packet4d>(kPow2Magic);
  const ei::Packet4d shifter = ei::pset1<ei::Packet4d>(kRoundShifter);
  const ei::Packet4d h = ei::psub(ei::pmadd(n, ei::pset1<ei::Packet4d>(0.5), shifter), shifter);
  const auto pow2 = [&](const ei::Packet4d& k) {
    return _mm256_castsi256_pd(_mm256_slli_epi64(_mm256_castpd_si256(ei::padd(k, magic)), 52));
  };
  return ei::pmul(ei::pmul(p, pow2(h)), pow2(ei::psub(n, h)));
}
#endif

#if defined(EIGEN_VECTORIZE_SSE2)
/// p * 2^n as p * 2^h * 2^(n - h), h = n / 2 rounded to an integer (SSE2: two doubles per packet).
EIGEN_STRONG_INLINE Eigen::internal::Packet2d scale_by_pow2(const Eigen::internal::Packet2d& p,
                                                            const Eigen::internal::Packet2d& n) {
  namespace ei = Eigen::internal;
  const ei::Packet2d magic = ei::pset1<ei::Packet2d>(kPow2Magic);
  const ei::Packet2d shifter = ei::pset1<ei::Packet2d>(kRoundShifter);
  const ei::Packet2d h = ei::psub(ei::pmadd(n, ei::pset1<ei::Packet2d>(0.5), shifter), shifter);
  const auto pow2 = [&](const ei::Packet2d& k) {
    return _mm_castsi128_pd(_mm_slli_epi64(_mm_castpd_si128(ei::padd(k, magic)), 52));
  };
  return ei::pmul(ei::pmul(p, pow2(h)), pow2(ei::psub(n, h)));
}
#endif

/// exp of every lane of a packet of doubles (the formulas at the top of this header).
template <typename Packet>
EIGEN_STRONG_INLINE Packet packet_exp(const Packet& x) {
  namespace ei = Eigen::internal;
  // Eigen's pmin / pmax return their first argument when a lane is NaN, so NaN passes through.
  const Packet xc = ei::pmin(ei::pmax(x, ei::pset1<Packet>(-746.0)), ei::pset1<Packet>(710.0));
  // Round to nearest: adding 1.5 * 2^52 leaves no fraction bits (|x / ln 2| < 1077).
  const Packet shifter = ei::pset1<Packet>(kRoundShifter);
  const Packet n =
      ei::psub(ei::pmadd(xc, ei::pset1<Packet>(1.4426950408889634074), shifter), shifter);
  // C1 has 15 significant bits, so n * C1 is exact with or without a fused multiply-add.
  Packet r = ei::pmadd(n, ei::pset1<Packet>(-0.693145751953125), xc);
  r = ei::pmadd(n, ei::pset1<Packet>(-1.42860682030941723212e-6), r);
  Packet p = ei::pset1<Packet>(2.5110049204818658e-08);
  p = ei::pmadd(p, r, ei::pset1<Packet>(2.763265472252779e-07));
  p = ei::pmadd(p, r, ei::pset1<Packet>(2.755724088722987e-06));
  p = ei::pmadd(p, r, ei::pset1<Packet>(2.4801485441561313e-05));
  p = ei::pmadd(p, r, ei::pset1<Packet>(1.9841269890076403e-04));
  p = ei::pmadd(p, r, ei::pset1<Packet>(1.3888888952352863e-03));
  p = ei::pmadd(p, r, ei::pset1<Packet>(8.333333333319589e-03));
  p = ei::pmadd(p, r, ei::pset1<Packet>(4.166666666648795e-02));
  p = ei::pmadd(p, r, ei::pset1<Packet>(1.666666666666668e-01));
  p = ei::pmadd(p, r, ei::pset1<Packet>(5.000000000000019e-01));
  p = ei::pmadd(p, r, ei::pset1<Packet>(1.0));
  p = ei::pmadd(p, r, ei::pset1<Packet>(1.0));
  return scale_by_pow2(p, n);
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

}  // namespace lrft::rl::detail
