// The DCT compiled with -march=native (the native test kind, tests/CMakeLists.txt), so that
// its AVX-512 kernels (in double precision: the product with the padded basis below
// kDctSplitHorizon, the symmetric DCT-II and DCT-III from it to kDctKernelHorizon) run
// wherever the build machine has AVX-512 (that the native binary is compiled for it where the
// machine has it is checked once, in merge_pass_native_test.cpp); dct_test.cpp covers the
// Eigen products with the build's flags.
#include "support_dct.hpp"

#include <lrft/tokenizer/dct.hpp>

#include <gtest/gtest.h>

namespace {

using lrft::testing_support::naive_dct;
using lrft::testing_support::naive_idct;
using lrft::tokenizer::dct_ortho;
using lrft::tokenizer::idct_ortho;

TEST(DctNative, EveryKernelShapeMatchesTheDefinition) {
  // Every register count (H 1 .. 47: 1 to 6 registers of frequencies or time steps; H 48 ..
  // 128: 3 to 8 registers of even frequencies), odd and even H, one to four dimensions per
  // kernel call and the rest one by one, and H past the kernels (Eigen's products again).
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
}

TEST(DctNative, KernelWritesOnlyItsBlockOfALargerMatrix) {
  // Columns with an outer stride, and rows past H that must stay untouched (the masked stores).
  // The inverse kernel's mirrored stores too (odd and even H, the middle row of odd H).
  const Eigen::MatrixXd big = Eigen::MatrixXd::Random(140, 9);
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
}

}  // namespace
