// The run-time exp kernels (lrft/core/detail/exp_kernels.hpp): within 1 ulp of std::exp for every
// finite input, overflow, underflow and the specials exactly, and the same bits on every
// instruction set this machine has, at every array length (the tails of each width) and in
// place; and, on x86-64, the bits of Eigen's SSE2 packets running the same formulas (what the
// GRPO loss computed before its exponentials moved here).
#include <lrft/core/detail/exp_kernels.hpp>
#include <lrft/core/rng.hpp>

#include "support/isa.hpp"

#include <gtest/gtest.h>
#include <Eigen/Core>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace lrft::core::exp_kernels_test {
namespace {

using detail::exp_into;

// Distance in units in the last place between two finite doubles or equal specials.
std::int64_t ulp_distance(double a, double b) {
  if (a == b) return 0;
  if (std::isnan(a) || std::isnan(b)) return std::numeric_limits<std::int64_t>::max();
  const auto ordered = [](double x) {
    const auto bits = std::bit_cast<std::int64_t>(x);
    return bits < 0 ? std::numeric_limits<std::int64_t>::min() - bits : bits;
  };
  const std::int64_t d = ordered(a) - ordered(b);
  return d < 0 ? -d : d;
}

std::vector<double> inputs() {
  Rng rng(11);
  std::vector<double> xs = {0.0,
                            -0.0,
                            1.0,
                            -1.0,
                            0.5 * std::log(2.0),
                            -0.5 * std::log(2.0),
                            1e-300,
                            -1e-300,
                            std::log(2.0) * 1023.5,
                            709.78,
                            -708.39,
                            -708.4,
                            -720.0,
                            -740.0,
                            -745.0,
                            -745.13};
  for (int i = 0; i < 20000; ++i) xs.push_back(rng.uniform(-1.0, 1.0));
  for (int i = 0; i < 20000; ++i) xs.push_back(rng.uniform(-40.0, 40.0));
  for (int i = 0; i < 20000; ++i) xs.push_back(rng.uniform(-745.0, 709.7));
  for (int n = -1074; n <= 1023; ++n) xs.push_back(n * std::log(2.0));  // reduction boundaries
  return xs;
}

std::vector<double> exp_of(const std::vector<double>& xs) {
  std::vector<double> out(xs.size(), -1.0);
  exp_into(xs.data(), out.data(), xs.size());
  return out;
}

TEST(ExpKernels, WithinOneUlpOfStdExpOnEveryInstructionSet) {
  const std::vector<double> xs = inputs();
  testing_support::for_each_isa([&](Isa) {
    const std::vector<double> got = exp_of(xs);
    for (std::size_t i = 0; i < xs.size(); ++i) {
      ASSERT_LE(ulp_distance(got[i], std::exp(xs[i])), 1)
          << "exp(" << xs[i] << ") = " << got[i] << ", std::exp " << std::exp(xs[i]);
    }
  });
}

TEST(ExpKernels, OverflowUnderflowAndSpecialsExactly) {
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<double> special = {709.79,
                                       710.0,
                                       1e300,
                                       inf,
                                       -745.2,
                                       -800.0,
                                       -1e300,
                                       -inf,
                                       std::numeric_limits<double>::quiet_NaN(),
                                       -std::numeric_limits<double>::quiet_NaN()};
  testing_support::for_each_isa([&](Isa) {
    // Each value in every lane position of the widest kernel (and in its tails).
    for (std::size_t shift = 0; shift < 9; ++shift) {
      std::vector<double> xs(shift, 0.0);
      xs.insert(xs.end(), special.begin(), special.end());
      const std::vector<double> s = exp_of(xs);
      for (std::size_t i = 0; i < shift; ++i) EXPECT_EQ(s[i], 1.0);
      for (std::size_t i = 0; i < 4; ++i) EXPECT_EQ(s[shift + i], inf) << special[i];
      for (std::size_t i = 4; i < 8; ++i) {
        EXPECT_EQ(s[shift + i], 0.0) << special[i];
        EXPECT_FALSE(std::signbit(s[shift + i])) << special[i];
      }
      EXPECT_TRUE(std::isnan(s[shift + 8]));
      EXPECT_TRUE(std::isnan(s[shift + 9]));
    }
  });
}

TEST(ExpKernels, TheSameBitsOnEveryInstructionSetAtEveryLengthAndInPlace) {
  const std::vector<double> xs = inputs();
  const std::vector<double> expected = [&] {
    const IsaLimit baseline(Isa::sse2);
    return exp_of(xs);
  }();
  // Element by element through the one-lane kernel: what every wider kernel must equal.
  for (std::size_t i = 0; i < xs.size(); ++i) {
    ASSERT_EQ(std::bit_cast<std::uint64_t>(detail::exp_kernels::exp_one(xs[i])),
              std::bit_cast<std::uint64_t>(expected[i]))
        << "exp(" << xs[i] << ")";
  }
  testing_support::for_each_isa([&](Isa) {
    const std::vector<double> got = exp_of(xs);
    for (std::size_t i = 0; i < xs.size(); ++i) {
      ASSERT_EQ(std::bit_cast<std::uint64_t>(got[i]), std::bit_cast<std::uint64_t>(expected[i]))
          << "exp(" << xs[i] << ")";
    }
    // Every length up to two of the widest vectors and more, from every offset: the tails.
    for (std::size_t offset = 0; offset < 8; ++offset) {
      for (std::size_t n = 0; n <= 19; ++n) {
        std::vector<double> y(n + 2, -7.0);
        exp_into(xs.data() + 1000 + offset, y.data() + 1, n);
        EXPECT_EQ(y[0], -7.0);
        EXPECT_EQ(y[n + 1], -7.0) << "wrote past the end at n = " << n;
        for (std::size_t i = 0; i < n; ++i) {
          ASSERT_EQ(std::bit_cast<std::uint64_t>(y[i + 1]),
                    std::bit_cast<std::uint64_t>(expected[1000 + offset + i]));
        }
      }
    }
    std::vector<double> in_place(xs.begin(), xs.begin() + 777);
    exp_into(in_place.data(), in_place.data(), in_place.size());
    for (std::size_t i = 0; i < in_place.size(); ++i) {
      ASSERT_EQ(std::bit_cast<std::uint64_t>(in_place[i]),
                std::bit_cast<std::uint64_t>(expected[i]));
    }
  });
}

#if defined(EIGEN_VECTORIZE_SSE2) && !defined(EIGEN_VECTORIZE_FMA)
// Eigen's SSE2 packets, with a product and a sum where the formula multiplies and adds (Eigen's
// pmadd without FMA), as the GRPO loss's packet exp computed them in a default build.
double eigen_sse2_exp(double x) {
  namespace ei = Eigen::internal;
  using P = ei::Packet2d;
  const P xc = ei::pmin(ei::pmax(ei::pset1<P>(x), ei::pset1<P>(-746.0)), ei::pset1<P>(710.0));
  const P shifter = ei::pset1<P>(6755399441055744.0);
  const P n = ei::psub(ei::pmadd(xc, ei::pset1<P>(1.4426950408889634074), shifter), shifter);
  P r = ei::pmadd(n, ei::pset1<P>(-0.693145751953125), xc);
  r = ei::pmadd(n, ei::pset1<P>(-1.42860682030941723212e-6), r);
  P p = ei::pset1<P>(detail::exp_kernels::kPoly[0]);
  for (int k = 1; k < 12; ++k) p = ei::pmadd(p, r, ei::pset1<P>(detail::exp_kernels::kPoly[k]));
  const P magic = ei::pset1<P>(4503599627370496.0 + 1023.0);
  const P h = ei::psub(ei::pmadd(n, ei::pset1<P>(0.5), shifter), shifter);
  const auto pow2 = [&](const P& k) {
    return _mm_castsi128_pd(_mm_slli_epi64(_mm_castpd_si128(ei::padd(k, magic)), 52));
  };
  return ei::pfirst(ei::pmul(ei::pmul(p, pow2(h)), pow2(ei::psub(n, h))));
}

TEST(ExpKernels, TheBitsOfEigensSse2PacketsRunningTheSameFormulas) {
  const std::vector<double> xs = inputs();
  const std::vector<double> got = exp_of(xs);
  for (std::size_t i = 0; i < xs.size(); ++i) {
    ASSERT_EQ(std::bit_cast<std::uint64_t>(got[i]),
              std::bit_cast<std::uint64_t>(eigen_sse2_exp(xs[i])))
        << "exp(" << xs[i] << ")";
  }
}
#endif

}  // namespace
}  // namespace lrft::core::exp_kernels_test
