// The DCT's kernels (detail/dct_kernels.hpp; in double precision: the product with the padded
// basis below kDctSplitHorizon, the symmetric DCT-II and DCT-III from it to
// kDctKernelHorizon), each instruction set's the machine has: against the definition, within
// their block of a larger matrix, and bit for bit against each other. dct_test.cpp covers the
// rest (Eigen's products past the kernels and in single precision).
#include "support/isa.hpp"
#include "support_dct.hpp"

#include <lrft/tokenizer/dct.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>

namespace {

using lrft::testing_support::for_each_isa;

using lrft::testing_support::naive_dct;
using lrft::testing_support::naive_idct;
using lrft::tokenizer::dct_ortho;
using lrft::tokenizer::idct_ortho;

TEST(DctKernels, EveryKernelShapeMatchesTheDefinition) {
  // Every register count (H 1 .. 47: 1 to 6 registers of frequencies or time steps; H 48 ..
  // 128: 3 to 8 registers of even frequencies), odd and even H, one to four dimensions per
  // kernel call and the rest one by one, and H past the kernels (Eigen's products again).
  for_each_isa([](lrft::core::Isa) {
    for (int h = 1; h <= 131; ++h) {
      for (int d : {1, 2, 5, 7, 14}) {
        const Eigen::MatrixXd x = Eigen::MatrixXd::Random(h, d);
        Eigen::MatrixXd out = Eigen::MatrixXd::Constant(h, d, 7.0);
        dct_ortho<double>(x, out);
        ASSERT_LE((out - naive_dct(x)).cwiseAbs().maxCoeff(), 1e-13) << "H=" << h << " D=" << d;
        out.setConstant(7.0);
        idct_ortho<double>(x, out);
        ASSERT_LE((out - naive_idct(x)).cwiseAbs().maxCoeff(), 1e-13)
            << "inverse, H=" << h << " D=" << d;
      }
    }
  });
}

// Equal bits, so that -0.0 and 0.0 differ; any NaN equals any NaN (which of two NaN operands
// an instruction passes on depends on the operand order the compiler picks, not on the kernel).
bool kernel_bits_equal(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
  for (long i = 0; i < a.size(); ++i) {
    const double x = a.data()[i];
    const double y = b.data()[i];
    if (std::isnan(x) && std::isnan(y)) continue;
    if (std::memcmp(&x, &y, sizeof(double)) != 0) return false;
  }
  return true;
}

TEST(DctKernels, EveryInstructionSetGivesTheSameBits) {
  // Random chunks of every kernel H, with values of mixed magnitudes, signed zeros, and
  // infinities and NaNs: each instruction set's kernels against the baseline's, bit for bit.
  std::mt19937 rng(5);
  std::normal_distribution<double> value(0.0, 1.0);
  std::uniform_int_distribution<int> exponent(-30, 30);
  for (int h = 1; h <= 128; ++h) {
    for (int d : {1, 3, 7, 14}) {
      Eigen::MatrixXd x(h, d);
      for (long i = 0; i < x.size(); ++i) x.data()[i] = std::ldexp(value(rng), exponent(rng));
      if (h % 5 == 0) x(h / 2, 0) = -0.0;
      if (h % 17 == 0) x(0, d - 1) = std::numeric_limits<double>::infinity();
      if (h % 23 == 0) x(h - 1, 0) = std::numeric_limits<double>::quiet_NaN();
      Eigen::MatrixXd forward_base(h, d);
      Eigen::MatrixXd inverse_base(h, d);
      {
        const lrft::core::IsaLimit baseline(lrft::core::Isa::sse2);
        dct_ortho<double>(x, forward_base);
        idct_ortho<double>(x, inverse_base);
      }
      for_each_isa([&](lrft::core::Isa) {
        Eigen::MatrixXd out(h, d);
        dct_ortho<double>(x, out);
        EXPECT_TRUE(kernel_bits_equal(out, forward_base)) << "H=" << h << " D=" << d;
        idct_ortho<double>(x, out);
        EXPECT_TRUE(kernel_bits_equal(out, inverse_base)) << "inverse, H=" << h << " D=" << d;
      });
      if (testing::Test::HasFailure()) return;
    }
  }
}

TEST(DctKernels, KernelWritesOnlyItsBlockOfALargerMatrix) {
  // Columns with an outer stride, and rows past H that must stay untouched (the masked stores).
  // The inverse kernel's mirrored stores too (odd and even H, the middle row of odd H).
  const Eigen::MatrixXd big = Eigen::MatrixXd::Random(140, 9);
  for_each_isa([&](lrft::core::Isa) {
    for (int h : {1, 7, 8, 9, 10, 24, 47, 48, 49, 50, 63, 65, 97, 128}) {
      const auto expect_block_only = [&](auto transform, auto definition, const char* what) {
        Eigen::MatrixXd out = Eigen::MatrixXd::Zero(140, 9);
        transform(big.block(5, 1, h, 5), out.block(3, 2, h, 5));
        EXPECT_LE((out.block(3, 2, h, 5) - definition(big.block(5, 1, h, 5))).cwiseAbs().maxCoeff(),
                  1e-13)
            << what << h;
        EXPECT_EQ(out.topRows(3).cwiseAbs().maxCoeff(), 0.0) << what << h;
        EXPECT_EQ(out.bottomRows(140 - 3 - h).cwiseAbs().maxCoeff(), 0.0) << what << h;
        EXPECT_EQ(out.leftCols(2).cwiseAbs().maxCoeff(), 0.0) << what << h;
        EXPECT_EQ(out.rightCols(2).cwiseAbs().maxCoeff(), 0.0) << what << h;
      };
      expect_block_only([](const auto& in, auto out) { dct_ortho<double>(in, out); }, naive_dct,
                        "H=");
      expect_block_only([](const auto& in, auto out) { idct_ortho<double>(in, out); }, naive_idct,
                        "inverse, H=");
    }
  });
}

}  // namespace
