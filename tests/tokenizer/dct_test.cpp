#include "support_dct.hpp"

#include <lrft/tokenizer/dct.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <thread>
#include <vector>

namespace {

using lrft::core::Chunk;
using lrft::testing_support::naive_dct;
using lrft::testing_support::naive_idct;
using lrft::tokenizer::dct_ortho;
using lrft::tokenizer::idct_ortho;

TEST(Dct, MatchesTheDefinition) {
  // Below kDctSplitHorizon the plain product, from it the symmetric one (odd and even H).
  static_assert(lrft::tokenizer::kDctSplitHorizon == 48);
  for (int h : {1, 2, 3, 5, 10, 16, 47, 48, 49, 50, 63, 99, 100}) {
    Eigen::MatrixXd x = Eigen::MatrixXd::Random(h, 7);
    Eigen::MatrixXd out(h, 7);
    dct_ortho<double>(x, out);
    EXPECT_LE((out - naive_dct(x)).cwiseAbs().maxCoeff(), 1e-13) << "H=" << h;
  }
}

TEST(Dct, InverseMatchesTheDefinition) {
  for (int h : {1, 2, 3, 10, 47, 48, 49, 50, 100, 129}) {
    const Eigen::MatrixXd x = Eigen::MatrixXd::Random(h, 5);
    EXPECT_LE((idct_ortho<double>(x) - naive_idct(x)).cwiseAbs().maxCoeff(), 1e-13) << "H=" << h;
  }
}

TEST(Dct, InverseRoundTripsAndBasisIsOrthonormal) {
  for (int h : {1, 4, 10, 33, 128, 150}) {
    Eigen::MatrixXd x = Eigen::MatrixXd::Random(h, 3);
    const Eigen::MatrixXd back = idct_ortho<double>(Eigen::MatrixXd(dct_ortho<double>(x)));
    EXPECT_LE((back - x).cwiseAbs().maxCoeff(), 1e-13) << "H=" << h;
    const auto& c = lrft::tokenizer::dct_basis<double>(h);
    EXPECT_LE((c * c.transpose() - Eigen::MatrixXd::Identity(h, h)).cwiseAbs().maxCoeff(), 1e-13);
  }
}

TEST(Dct, ConstantSignalHasOnlyTheZeroFrequency) {
  for (int h : {10, 51, 64}) {
    Eigen::MatrixXd x = Eigen::MatrixXd::Constant(h, 2, 0.5);
    const Eigen::MatrixXd c = dct_ortho<double>(x);
    EXPECT_NEAR(c(0, 0), 0.5 * std::sqrt(double(h)), 1e-14) << "H=" << h;
    EXPECT_LE(c.bottomRows(h - 1).cwiseAbs().maxCoeff(), 1e-15) << "H=" << h;
  }
}

TEST(Dct, FloatAgreesWithDouble) {
  for (int h : {10, 50, 51}) {
    Eigen::MatrixXd x = Eigen::MatrixXd::Random(h, 7);
    Eigen::MatrixXf xf = x.cast<float>();
    Eigen::MatrixXf cf(h, 7);
    dct_ortho<float>(xf, cf);
    EXPECT_LE((cf.cast<double>() - dct_ortho<double>(x)).cwiseAbs().maxCoeff(), 2e-5) << "H=" << h;
  }
}

TEST(Dct, WorksOnBlocksOfLargerMatrices) {
  Eigen::MatrixXd big = Eigen::MatrixXd::Random(20, 9);
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(20, 9);
  dct_ortho<double>(big.topLeftCorner(10, 4), out.bottomRightCorner(10, 4));
  EXPECT_LE(
      (out.bottomRightCorner(10, 4) - naive_dct(big.topLeftCorner(10, 4))).cwiseAbs().maxCoeff(),
      1e-13);
  EXPECT_EQ(out.topLeftCorner(10, 5).cwiseAbs().maxCoeff(), 0.0);
  // The symmetric product on blocks: its halves and reversal go through the strides.
  Eigen::MatrixXd tall = Eigen::MatrixXd::Random(130, 9);
  Eigen::MatrixXd tall_out = Eigen::MatrixXd::Zero(130, 9);
  dct_ortho<double>(tall.block(3, 2, 61, 5), tall_out.block(60, 4, 61, 5));
  EXPECT_LE(
      (tall_out.block(60, 4, 61, 5) - naive_dct(tall.block(3, 2, 61, 5))).cwiseAbs().maxCoeff(),
      1e-13);
  EXPECT_EQ(tall_out.topRows(60).cwiseAbs().maxCoeff(), 0.0);
}

TEST(Dct, RejectsBadShapes) {
  Eigen::MatrixXd empty(0, 3);
  Eigen::MatrixXd out(0, 3);
  EXPECT_THROW(dct_ortho<double>(empty, out), lrft::core::InvalidArgument);
  Eigen::MatrixXd no_dims(4, 0);
  Eigen::MatrixXd out2(4, 0);
  EXPECT_THROW(idct_ortho<double>(no_dims, out2), lrft::core::InvalidArgument);
  Eigen::MatrixXd x = Eigen::MatrixXd::Random(4, 3);
  Eigen::MatrixXd wrong(4, 2);
  EXPECT_THROW(dct_ortho<double>(x, wrong), lrft::core::InvalidArgument);
  EXPECT_THROW(dct_ortho<double>(x, x), lrft::core::InvalidArgument);
  EXPECT_THROW((void)lrft::tokenizer::dct_basis<double>(0), lrft::core::InvalidArgument);
}

TEST(Dct, ThreadsShareTheCacheSafely) {
  std::vector<std::thread> threads;
  std::vector<double> errors(8, 1.0);
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([t, &errors] {
      double worst = 0;
      for (int h = 1; h <= 140; h += 3) {
        Eigen::MatrixXd x = Eigen::MatrixXd::Constant(h, 2, 1.0 + t);
        Eigen::MatrixXd c(h, 2);
        dct_ortho<double>(x, c);
        worst = std::max(worst, std::abs(c(0, 0) - (1.0 + t) * std::sqrt(double(h))));
      }
      errors[static_cast<std::size_t>(t)] = worst;
    });
  }
  for (auto& th : threads) th.join();
  for (double e : errors) EXPECT_LE(e, 1e-12);
}

}  // namespace
