// The GRPO loss's mask-dependent fast paths give bit-for-bit the results of its general kernel:
// rows whose mask is a prefix of ones skip the selects on their completion packets and skip
// their padding packets; prepending whole packets of padding makes every row's mask a non-prefix
// (general kernel throughout) while keeping every token in the same lane, so both batches must
// agree exactly. Also: the grpo loss checks each row's mask as it reaches the row, and still
// reports a bad mask before a failure of an earlier row.
#include <lrft/rl/grpo_loss.hpp>

#include "support/grpo_batches.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <tuple>
#include <vector>

namespace lrft::rl {
namespace {

using core::Index;
using Matrix = TokenMatrix<double>;

constexpr Index kPad = 16;  // a multiple of every packet size for double (2, 4, 8)

using Batch = testing_support::GrpoTestBatch<double>;

// Prefix masks of lengths 0, T, and everything between (packet boundaries and not); values drawn
// at the padding too.
Batch prefix_batch(std::uint64_t seed, Index n, Index t) {
  return testing_support::random_grpo_batch<double>(
      seed, n, t, {.padding = testing_support::GrpoPadding::drawn});
}

// kPad columns of padding in front of every row (NaN log-probs there: never read for values).
Batch padded_in_front(const Batch& b) {
  const Index n = b.lp.rows();
  const Index t = b.lp.cols();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Batch p{Matrix::Constant(n, t + kPad, nan), Matrix::Constant(n, t + kPad, nan),
          Matrix::Constant(n, t + kPad, nan), Matrix::Zero(n, t + kPad), b.adv};
  p.lp.rightCols(t) = b.lp;
  p.old.rightCols(t) = b.old;
  p.ref.rightCols(t) = b.ref;
  p.mask.rightCols(t) = b.mask;
  return p;
}

using Case = std::tuple<LossType, KlEstimator, Index>;

class GrpoMaskPaths : public ::testing::TestWithParam<Case> {};

TEST_P(GrpoMaskPaths, PrefixMasksGiveTheGeneralKernelsBits) {
  const auto [loss_type, kl, t] = GetParam();
  const Batch a = prefix_batch(17 + static_cast<std::uint64_t>(t), 40, t);
  const Batch b = padded_in_front(a);
  GrpoOptions o;
  o.loss_type = loss_type;
  o.kl = kl;
  o.max_len = t + kPad;  // dr_grpo: the same normalizer for both
  Matrix ga(a.lp.rows(), a.lp.cols());
  Matrix gb(b.lp.rows(), b.lp.cols());
  const auto ra = grpo_loss(GrpoBatch<double>{a.lp, a.old, a.ref, a.mask, a.adv}, o, ga);
  const auto rb = grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o, gb);
  ASSERT_TRUE(ra && rb);
  EXPECT_EQ(ra->loss, rb->loss);
  EXPECT_EQ(ra->policy_loss, rb->policy_loss);
  EXPECT_EQ(ra->kl, rb->kl);
  EXPECT_EQ(ra->clip_fraction, rb->clip_fraction);
  EXPECT_EQ(ra->tokens, rb->tokens);
  EXPECT_TRUE(std::isfinite(ra->loss));
  EXPECT_GT(ra->clip_fraction, 0.0);
  for (Index i = 0; i < a.lp.rows(); ++i) {
    for (Index k = 0; k < kPad; ++k) EXPECT_EQ(gb(i, k), 0.0);
    for (Index k = 0; k < t; ++k)
      ASSERT_EQ(ga(i, k), gb(i, kPad + k)) << "row " << i << " token " << k;
  }
  // The loss without the gradient is the same loss.
  const auto la = grpo_loss(GrpoBatch<double>{a.lp, a.old, a.ref, a.mask, a.adv}, o);
  ASSERT_TRUE(la);
  EXPECT_EQ(la->loss, ra->loss);
}

INSTANTIATE_TEST_SUITE_P(
    LossTypesAndEstimators, GrpoMaskPaths,
    ::testing::Combine(::testing::Values(LossType::grpo, LossType::bnpo, LossType::dr_grpo,
                                         LossType::dapo),
                       ::testing::Values(KlEstimator::k1, KlEstimator::k2, KlEstimator::k3,
                                         KlEstimator::low_var_kl, KlEstimator::abs),
                       ::testing::Values(Index{64}, Index{37})));

TEST(GrpoMaskPaths, ABadMaskIsReportedBeforeAnEarlierRowsFailure) {
  Batch b = prefix_batch(5, 4, 16);
  b.lp(1, 0) = std::numeric_limits<double>::quiet_NaN();
  b.mask(1, 0) = 1.0;
  b.mask(3, 5) = 0.5;
  const GrpoOptions o;  // grpo: the mask is checked row by row
  try {
    (void)grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o);
    FAIL() << "expected InvalidArgument";
  } catch (const core::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("mask[3][5]"), std::string::npos) << e.what();
  }
  // Also before a bad num_items_in_batch.
  b.lp(1, 0) = -1.0;
  try {
    (void)grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv, -1.0}, o);
    FAIL() << "expected InvalidArgument";
  } catch (const core::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("mask[3][5]"), std::string::npos) << e.what();
  }
  // With the mask repaired, the NaN is reported as a failure naming it.
  b.mask(3, 5) = 1.0;
  b.lp(1, 0) = std::numeric_limits<double>::quiet_NaN();
  const auto r = grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("logp[1][0]"), std::string::npos) << r.error().message;
}

TEST(GrpoMaskPaths, NonPrefixMasksStillCountEveryToken) {
  Batch b = prefix_batch(6, 6, 24);
  b.mask.setZero();
  for (Index k = 0; k < 24; k += 3) b.mask.col(k).setOnes();  // holes everywhere
  GrpoOptions o;
  Matrix g(6, 24);
  const auto r = grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->tokens, 6 * 8);
  for (Index i = 0; i < 6; ++i) {
    for (Index k = 0; k < 24; ++k) {
      if (k % 3 != 0) {
        EXPECT_EQ(g(i, k), 0.0);
      }
    }
  }
}

}  // namespace
}  // namespace lrft::rl
