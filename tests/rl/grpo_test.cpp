#include "lrft/rl/advantages.hpp"
#include "lrft/rl/grpo_loss.hpp"
#include "lrft/rl/grpo_options.hpp"

#include <lrft/core/rng.hpp>

#include "support/grpo_batches.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <tuple>
#include <vector>

namespace lrft::rl {
namespace {

using core::Index;
using Matrix = TokenMatrix<double>;

// ---------------------------------------------------------------- advantages

TEST(GroupAdvantages, HandComputedGroupStd) {
  // Groups {1, 2} and {3, 4}: means 1.5 and 3.5, deviations -0.5 / +0.5.
  // Sample std of {1, 2}: sqrt(((0.5)^2 + (0.5)^2) / 1) = sqrt(0.5); population: sqrt(0.5 / 2) =
  // 0.5.
  const std::vector<double> r = {1, 2, 3, 4};
  std::vector<double> a(4);
  ASSERT_TRUE(group_advantages<double>(r, 2, a));
  const double sample = 0.5 / (std::sqrt(0.5) + 1e-4);
  EXPECT_DOUBLE_EQ(a[0], -sample);
  EXPECT_DOUBLE_EQ(a[1], sample);
  EXPECT_DOUBLE_EQ(a[2], -sample);
  EXPECT_DOUBLE_EQ(a[3], sample);

  GrpoOptions o;
  o.std = StdKind::population;
  o.adv_eps = 1e-6;
  ASSERT_TRUE(group_advantages<double>(r, 2, a, o));
  EXPECT_DOUBLE_EQ(a[1], 0.5 / (0.5 + 1e-6));
}

TEST(GroupAdvantages, BatchAndNoScaling) {
  // Batch std of {1, 2, 3, 4}: mean 2.5, squares 2.25 + 0.25 + 0.25 + 2.25 = 5, sample var 5/3.
  const std::vector<double> r = {1, 2, 3, 4};
  std::vector<double> a(4);
  GrpoOptions o;
  o.scale = AdvantageScale::batch;
  ASSERT_TRUE(group_advantages<double>(r, 2, a, o));
  EXPECT_DOUBLE_EQ(a[0], -0.5 / (std::sqrt(5.0 / 3.0) + 1e-4));  // the mean is still the group's
  EXPECT_DOUBLE_EQ(a[3], 0.5 / (std::sqrt(5.0 / 3.0) + 1e-4));
  o.scale = AdvantageScale::none;
  ASSERT_TRUE(group_advantages<double>(r, 2, a, o));
  EXPECT_DOUBLE_EQ(a[0], -0.5);
  EXPECT_DOUBLE_EQ(a[3], 0.5);
}

TEST(GroupAdvantages, SingletonAndConstantGroupsAreExactlyZero) {
  const std::vector<double> r = {0.1, 0.1, 0.1, 0.7};
  std::vector<double> a(4, 99.0);
  ASSERT_TRUE(group_advantages<double>(r, 1, a));
  for (double v : a) EXPECT_EQ(v, 0.0);
  // {0.1, 0.1, 0.1} has mean 0.30000000000000004 / 3 != 0.1 in floating point; still exactly 0.
  const std::vector<double> three = {0.1, 0.1, 0.1};
  std::vector<double> b(3, 99.0);
  ASSERT_TRUE(group_advantages<double>(three, 3, b));
  for (double v : b) EXPECT_EQ(v, 0.0);
  GrpoOptions o;
  o.scale = AdvantageScale::batch;
  const std::vector<double> one = {0.4};
  std::vector<double> c(1, 99.0);
  ASSERT_TRUE(group_advantages<double>(one, 1, c, o));
  EXPECT_EQ(c[0], 0.0);
}

TEST(GroupAdvantages, GroupIdsMatchContiguousGroups) {
  const std::vector<double> r = {0.2, 0.9, 0.4, 0.5, 0.1, 0.3};
  std::vector<double> expected(6);
  ASSERT_TRUE(group_advantages<double>(r, 3, expected));
  // The same completions interleaved: ids 7, 3, 7, 3, 7, 3 hold {r0, r2, r4} and {r1, r3, r5}.
  const std::vector<double> shuffled = {r[0], r[3], r[1], r[4], r[2], r[5]};
  const std::vector<std::int64_t> ids = {7, 3, 7, 3, 7, 3};
  std::vector<double> a(6);
  ASSERT_TRUE(group_advantages<double>(shuffled, ids, a));
  EXPECT_DOUBLE_EQ(a[0], expected[0]);
  EXPECT_DOUBLE_EQ(a[2], expected[1]);
  EXPECT_DOUBLE_EQ(a[4], expected[2]);
  EXPECT_DOUBLE_EQ(a[1], expected[3]);
  EXPECT_DOUBLE_EQ(a[3], expected[4]);
  EXPECT_DOUBLE_EQ(a[5], expected[5]);
  // Groups of different sizes are allowed with ids: {0.2} alone gets 0.
  const std::vector<std::int64_t> uneven = {1, 2, 2, 2, 2, 2};
  ASSERT_TRUE(group_advantages<double>(r, uneven, a));
  EXPECT_EQ(a[0], 0.0);
}

TEST(GroupAdvantages, FloatMatchesDouble) {
  const std::vector<float> rf = {0.25F, 0.5F, 1.0F, 0.0F};
  const std::vector<double> rd = {0.25, 0.5, 1.0, 0.0};
  std::vector<float> af(4);
  std::vector<double> ad(4);
  ASSERT_TRUE(group_advantages<float>(rf, 4, af));
  ASSERT_TRUE(group_advantages<double>(rd, 4, ad));
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(af[i], ad[i], 1e-5);
}

TEST(GroupAdvantages, BadInput) {
  std::vector<double> a(3);
  const std::vector<double> three = {1, 2, 3};
  EXPECT_THROW((void)group_advantages<double>(three, 2, a), core::InvalidArgument);  // 3 is not 2k
  EXPECT_THROW((void)group_advantages<double>(three, 0, a), core::InvalidArgument);
  const std::vector<double> none;
  std::vector<double> no_out;
  EXPECT_THROW((void)group_advantages<double>(none, 1, no_out), core::InvalidArgument);
  std::vector<double> short_out(2);
  EXPECT_THROW((void)group_advantages<double>(three, 3, short_out), core::InvalidArgument);
  const std::vector<std::int64_t> two_ids = {1, 2};
  EXPECT_THROW((void)group_advantages<double>(three, two_ids, a), core::InvalidArgument);
  const std::vector<double> nan = {1, std::numeric_limits<double>::quiet_NaN(), 3};
  const auto r = group_advantages<double>(nan, 3, a);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, core::Errc::non_finite);
  EXPECT_NE(r.error().message.find("rewards[1]"), std::string::npos);
}

// ---------------------------------------------------------------- loss: hand-computed values

TEST(GrpoLoss, ClippedSurrogateByHand) {
  // One token, ratio exp(log 1.5) = 1.5 > 1.2.
  Matrix lp(1, 1), old(1, 1), mask(1, 1);
  lp << std::log(1.5);
  old << 0.0;
  mask << 1.0;
  const Matrix none(0, 0);
  GrpoOptions o;
  o.kl_coef = 0.0;
  Matrix g(1, 1);
  // A = +1: -min(1.5, 1.2) = -1.2, clipped, gradient 0.
  std::vector<double> adv = {1.0};
  auto r = grpo_loss(GrpoBatch<double>{lp, old, none, mask, adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->loss, -1.2, 1e-12);
  EXPECT_EQ(g(0, 0), 0.0);
  EXPECT_EQ(r->clip_fraction, 1.0);
  // A = -1: -min(-1.5, -1.2) = 1.5, unclipped, d/dlogp (-A ratio) = 1.5.
  adv = {-1.0};
  r = grpo_loss(GrpoBatch<double>{lp, old, none, mask, adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->loss, 1.5, 1e-12);
  EXPECT_NEAR(g(0, 0), 1.5, 1e-12);
  EXPECT_EQ(r->clip_fraction, 0.0);
}

TEST(GrpoLoss, KlEstimatorsByHand) {
  // logp = 0, ref = log 2 (so ref - logp = log 2), A = 0: the loss is kl_coef * KL.
  Matrix lp(1, 1), ref(1, 1), mask(1, 1);
  lp << 0.0;
  ref << std::log(2.0);
  mask << 1.0;
  const std::vector<double> adv = {0.0};
  const double l2 = std::log(2.0);
  const std::vector<std::pair<KlEstimator, double>> cases = {
      {KlEstimator::k1, -l2},             // logp - ref
      {KlEstimator::k2, 0.5 * l2 * l2},   // 0.5 (logp - ref)^2
      {KlEstimator::k3, 2.0 - l2 - 1.0},  // exp(log 2) - log 2 - 1
      {KlEstimator::low_var_kl, 2.0 - l2 - 1.0},
      {KlEstimator::abs, l2}};
  for (const auto& [kind, expected] : cases) {
    GrpoOptions o;
    o.kl = kind;
    o.kl_coef = 1.0;
    const auto r = grpo_loss(GrpoBatch<double>{lp, lp, ref, mask, adv}, o);
    ASSERT_TRUE(r);
    EXPECT_NEAR(r->loss, expected, 1e-12) << to_string(kind);
    EXPECT_NEAR(r->kl, expected, 1e-12) << to_string(kind);
  }
  // low_var_kl clamps: ref - logp = 30 -> clamp to 20 -> exp(20) - 21 -> clamp to 10.
  ref << 30.0;
  GrpoOptions o;
  o.kl = KlEstimator::low_var_kl;
  o.kl_coef = 1.0;
  Matrix g(1, 1);
  const auto r = grpo_loss(GrpoBatch<double>{lp, lp, ref, mask, adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_DOUBLE_EQ(r->loss, 10.0);
  EXPECT_EQ(g(0, 0), 0.0);
}

TEST(GrpoLoss, AggregationsByHand) {
  // A = 0 and k1 with kl_coef 1: per-token loss = logp - ref.
  // Row 0 has tokens 1, 2 (third padded), row 1 has token 3. Padding holds NaN: never read.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Matrix lp(2, 3), ref = Matrix::Zero(2, 3), mask(2, 3);
  lp << 1, 2, nan, 3, nan, nan;
  mask << 1, 1, 0, 1, 0, 0;
  const std::vector<double> adv = {0.0, 0.0};
  auto loss_of = [&](LossType type, std::optional<Index> max_len = std::nullopt,
                     std::optional<double> items = std::nullopt) {
    GrpoOptions o;
    o.kl = KlEstimator::k1;
    o.kl_coef = 1.0;
    o.loss_type = type;
    o.max_len = max_len;
    const auto r = grpo_loss(GrpoBatch<double>{lp, lp, ref, mask, adv, items}, o);
    EXPECT_TRUE(r);
    return r ? r->loss : nan;
  };
  EXPECT_DOUBLE_EQ(loss_of(LossType::grpo), ((1.0 + 2.0) / 2.0 + 3.0 / 1.0) / 2.0);  // 2.25
  EXPECT_DOUBLE_EQ(loss_of(LossType::bnpo), 6.0 / 3.0);
  EXPECT_DOUBLE_EQ(loss_of(LossType::dr_grpo), 6.0 / (2.0 * 3.0));  // max_len = T = 3
  EXPECT_DOUBLE_EQ(loss_of(LossType::dr_grpo, 5), 6.0 / (2.0 * 5.0));
  EXPECT_DOUBLE_EQ(loss_of(LossType::dapo), 6.0 / 3.0);
  EXPECT_DOUBLE_EQ(loss_of(LossType::dapo, std::nullopt, 12.0), 6.0 / 12.0);
}

TEST(GrpoLoss, SequenceRatioByHand) {
  // Two tokens with log-ratios 0.1 and 0.2: "sequence_sum" uses exp(0.3), "sequence_mean"
  // exp(0.15).
  Matrix lp(1, 2), old = Matrix::Zero(1, 2), mask = Matrix::Ones(1, 2);
  lp << 0.1, 0.2;
  const Matrix none(0, 0);
  const std::vector<double> adv = {-2.0};
  GrpoOptions o;
  o.kl_coef = 0.0;
  o.clip_high = 1.0;
  o.importance = ImportanceLevel::sequence_sum;
  Matrix g(1, 2);
  auto r = grpo_loss(GrpoBatch<double>{lp, old, none, mask, adv}, o, g);
  ASSERT_TRUE(r);
  // grpo aggregation of a constant per-token term is the term: -min(-2 e^0.3, -2 clip) = 2 e^0.3.
  EXPECT_NEAR(r->loss, 2.0 * std::exp(0.3), 1e-12);
  // d/dlogp_t of 2 exp(sum) = 2 exp(0.3) for each token.
  EXPECT_NEAR(g(0, 0), 2.0 * std::exp(0.3), 1e-12);
  EXPECT_NEAR(g(0, 1), 2.0 * std::exp(0.3), 1e-12);
  o.importance = ImportanceLevel::sequence_mean;
  r = grpo_loss(GrpoBatch<double>{lp, old, none, mask, adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->loss, 2.0 * std::exp(0.15), 1e-12);
  EXPECT_NEAR(g(0, 1), 2.0 * std::exp(0.15) / 2.0, 1e-12);
  // Dual clip at c = 1.2 < e^0.3: the loss is capped at -A c and the gradient stops.
  o.importance = ImportanceLevel::sequence_sum;
  o.clip_ratio_c = 1.2;
  r = grpo_loss(GrpoBatch<double>{lp, old, none, mask, adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->loss, 2.0 * 1.2, 1e-12);
  EXPECT_EQ(g(0, 0), 0.0);
  EXPECT_EQ(r->clip_fraction, 1.0);
  // The log-ratio clamp at 0.25: ratio e^0.25 (below c = 1.3), no gradient.
  o.clip_ratio_c = 1.3;
  o.log_ratio_clamp = 0.25;
  r = grpo_loss(GrpoBatch<double>{lp, old, none, mask, adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->loss, 2.0 * std::exp(0.25), 1e-12);
  EXPECT_EQ(g(0, 1), 0.0);
}

TEST(GrpoLoss, DualClipAndClampByHandWithTokenRatios) {
  // verl's compute_policy_loss: for A < 0, min(-A c, max(-A r, -A clip(r))); the log-ratio
  // clamped to [-L, L] before exp. Tokens: log-ratios 0.1 (inside), 1.5 (r > c = 3? no: e^1.5
  // = 4.48 > 3, capped), 2.5 (clamped to L = 2, e^2 = 7.39 > 3, capped).
  Matrix lp(1, 3), old = Matrix::Zero(1, 3), mask = Matrix::Ones(1, 3);
  lp << 0.1, 1.5, 2.5;
  const Matrix none(0, 0);
  const std::vector<double> adv = {-1.0};
  GrpoOptions o;
  o.kl_coef = 0.0;
  o.loss_type = LossType::bnpo;
  o.clip_ratio_c = 3.0;
  o.log_ratio_clamp = 2.0;
  Matrix g(1, 3);
  auto r = grpo_loss(GrpoBatch<double>{lp, old, none, mask, adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->loss, (std::exp(0.1) + 3.0 + 3.0) / 3.0, 1e-12);
  EXPECT_NEAR(g(0, 0), std::exp(0.1) / 3.0, 1e-12);
  EXPECT_EQ(g(0, 1), 0.0);
  EXPECT_EQ(g(0, 2), 0.0);
  EXPECT_NEAR(r->clip_fraction, 2.0 / 3.0, 1e-12);
  // Off (the default), the same tokens give TRL's unbounded surrogate.
  o.clip_ratio_c.reset();
  o.log_ratio_clamp.reset();
  r = grpo_loss(GrpoBatch<double>{lp, old, none, mask, adv}, o, g);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->loss, (std::exp(0.1) + std::exp(1.5) + std::exp(2.5)) / 3.0, 1e-12);
  EXPECT_NEAR(g(0, 2), std::exp(2.5) / 3.0, 1e-12);
}

TEST(GrpoLoss, DocsWorkedExample) {
  // docs/grpo.md: rewards {1, 2}, one token each, logp log 1.5 and log 0.7, old 0, kl_coef 0.
  const std::vector<double> rewards = {1.0, 2.0};
  std::vector<double> adv(2);
  ASSERT_TRUE(group_advantages<double>(rewards, 2, adv));
  const double a = 0.5 / (std::sqrt(0.5) + 1e-4);
  EXPECT_NEAR(adv[0], -a, 1e-15);
  Matrix lp(2, 1), old = Matrix::Zero(2, 1), mask = Matrix::Ones(2, 1), g(2, 1);
  lp << std::log(1.5), std::log(0.7);
  GrpoOptions o;
  o.kl_coef = 0.0;
  const auto r = grpo_loss(GrpoBatch<double>{lp, old, Matrix(0, 0), mask, adv}, o, g);
  ASSERT_TRUE(r);
  // Token 0: A < 0, unclipped: 1.5 a. Token 1: A > 0, ratio 0.7 < 0.8, unclipped: -0.7 a.
  EXPECT_NEAR(r->loss, (1.5 * a - 0.7 * a) / 2.0, 1e-12);
  EXPECT_NEAR(r->loss, 0.28280, 5e-6);
  EXPECT_NEAR(g(0, 0), 1.5 * a / 2.0, 1e-12);
  EXPECT_NEAR(g(1, 0), -0.7 * a / 2.0, 1e-12);
}

// ---------------------------------------------------------------- loss: finite differences

// Row 0 empty, the others 1 to T tokens long; values drawn at the padding too.
testing_support::GrpoTestBatch<double> random_batch(std::uint64_t seed, Index n, Index t) {
  using testing_support::GrpoPadding;
  using testing_support::GrpoRowLengths;
  return testing_support::random_grpo_batch<double>(seed, n, t,
                                                    {.lengths = GrpoRowLengths::empty_then_any,
                                                     .padding = GrpoPadding::drawn,
                                                     .old_low = 0.1,
                                                     .lp_sigma = 0.25,
                                                     .ref_sigma = 0.5,
                                                     .zero_advantage_every = 4});
}

using Combo = std::tuple<LossType, int, ImportanceLevel>;  // kl: 0..4 estimators, 5 = no ref

class GrpoGradient : public ::testing::TestWithParam<Combo> {};

TEST_P(GrpoGradient, MatchesCentralFiniteDifferences) {
  const auto [loss_type, kl_index, importance] = GetParam();
  const KlEstimator kls[] = {KlEstimator::k1, KlEstimator::k2, KlEstimator::k3,
                             KlEstimator::low_var_kl, KlEstimator::abs};
  GrpoOptions o;
  o.loss_type = loss_type;
  o.importance = importance;
  o.clip_low = 0.2;
  o.clip_high = 0.28;
  const bool with_ref = kl_index < 5;
  o.kl_coef = with_ref ? 0.3 : 0.0;
  if (with_ref) o.kl = kls[kl_index];
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    auto b = random_batch(seed, 6, 7);
    if (importance != ImportanceLevel::token)
      b.lp = b.old + (b.lp - b.old) * 0.2;  // sums stay near the clip
    const Matrix none(0, 0);
    const Matrix& ref = with_ref ? b.ref : none;
    Matrix g(6, 7);
    const auto base = grpo_loss(GrpoBatch<double>{b.lp, b.old, ref, b.mask, b.adv}, o, g);
    ASSERT_TRUE(base);
    const double h = 1e-6;
    int checked = 0;
    for (Index i = 0; i < 6; ++i) {
      for (Index k = 0; k < 7; ++k) {
        Matrix plus = b.lp, minus = b.lp;
        plus(i, k) += h;
        minus(i, k) -= h;
        const auto lp_plus = grpo_loss(GrpoBatch<double>{plus, b.old, ref, b.mask, b.adv}, o);
        const auto lp_minus = grpo_loss(GrpoBatch<double>{minus, b.old, ref, b.mask, b.adv}, o);
        ASSERT_TRUE(lp_plus && lp_minus);
        const double fd = (lp_plus->loss - lp_minus->loss) / (2 * h);
        EXPECT_NEAR(g(i, k), fd, 1e-6 + 1e-5 * std::abs(fd))
            << "seed " << seed << " token " << i << "," << k;
        if (b.mask(i, k) == 0.0) {
          EXPECT_EQ(g(i, k), 0.0);
        }
        checked += g(i, k) != 0.0 ? 1 : 0;
      }
    }
    EXPECT_GT(checked, 5);  // the gradient is not trivially zero
  }
}

INSTANTIATE_TEST_SUITE_P(AllOptions, GrpoGradient,
                         ::testing::Combine(::testing::Values(LossType::grpo, LossType::bnpo,
                                                              LossType::dr_grpo, LossType::dapo),
                                            ::testing::Range(0, 6),
                                            ::testing::Values(ImportanceLevel::token,
                                                              ImportanceLevel::sequence_sum,
                                                              ImportanceLevel::sequence_mean)));

TEST(GrpoGradient, DualClipAndClampMatchFiniteDifferences) {
  for (const auto importance :
       {ImportanceLevel::token, ImportanceLevel::sequence_sum, ImportanceLevel::sequence_mean}) {
    GrpoOptions o;
    o.importance = importance;
    o.kl_coef = 0.3;
    o.clip_ratio_c = 1.1;
    o.log_ratio_clamp = importance == ImportanceLevel::token ? 0.3 : 0.15;
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      const auto b = random_batch(seed, 6, 7);
      Matrix g(6, 7);
      ASSERT_TRUE(grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o, g));
      const double h = 1e-7;
      for (Index i = 0; i < 6; ++i) {
        for (Index k = 0; k < 7; ++k) {
          Matrix plus = b.lp, minus = b.lp;
          plus(i, k) += h;
          minus(i, k) -= h;
          const auto lp_plus = grpo_loss(GrpoBatch<double>{plus, b.old, b.ref, b.mask, b.adv}, o);
          const auto lp_minus = grpo_loss(GrpoBatch<double>{minus, b.old, b.ref, b.mask, b.adv}, o);
          ASSERT_TRUE(lp_plus && lp_minus);
          const double fd = (lp_plus->loss - lp_minus->loss) / (2 * h);
          EXPECT_NEAR(g(i, k), fd, 1e-5 + 1e-5 * std::abs(fd))
              << to_string(importance) << " seed " << seed << " token " << i << "," << k;
        }
      }
    }
  }
}

TEST(GrpoLoss, FloatMatchesDouble) {
  const auto b = random_batch(9, 5, 8);
  GrpoOptions o;
  Matrix g(5, 8);
  const auto d = grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o, g);
  const TokenMatrix<float> lp = b.lp.cast<float>(), old = b.old.cast<float>(),
                           ref = b.ref.cast<float>(), mask = b.mask.cast<float>();
  const std::vector<float> adv(b.adv.begin(), b.adv.end());
  TokenMatrix<float> gf(5, 8);
  const auto f = grpo_loss(GrpoBatch<float>{lp, old, ref, mask, adv}, o, gf);
  ASSERT_TRUE(d && f);
  EXPECT_NEAR(f->loss, d->loss, 1e-5);
  EXPECT_LT((gf.cast<double>() - g).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(GrpoLoss, TileBoundariesDoNotMatter) {
  // 300 tokens span three 128-token tiles; the loss equals that of the same tokens split in rows.
  core::Rng rng(4);
  Matrix lp(1, 300), old(1, 300), ref(1, 300);
  for (Index k = 0; k < 300; ++k) {
    old(0, k) = -rng.uniform(0.1, 2.0);
    lp(0, k) = old(0, k) + rng.normal(0.0, 0.3);
    ref(0, k) = old(0, k) + rng.normal(0.0, 0.3);
  }
  const Matrix mask = Matrix::Ones(1, 300);
  const std::vector<double> adv = {0.7};
  GrpoOptions o;
  o.loss_type = LossType::bnpo;
  const auto whole = grpo_loss(GrpoBatch<double>{lp, old, ref, mask, adv}, o);
  const Matrix lp3 = lp.reshaped<Eigen::RowMajor>(3, 100),
               old3 = old.reshaped<Eigen::RowMajor>(3, 100),
               ref3 = ref.reshaped<Eigen::RowMajor>(3, 100);
  const std::vector<double> adv3 = {0.7, 0.7, 0.7};
  const auto split = grpo_loss(GrpoBatch<double>{lp3, old3, ref3, Matrix::Ones(3, 100), adv3}, o);
  ASSERT_TRUE(whole && split);
  EXPECT_NEAR(whole->loss, split->loss, 1e-12);
}

TEST(GrpoLoss, BadInput) {
  const Matrix lp = Matrix::Zero(2, 3), mask = Matrix::Ones(2, 3), ref = Matrix::Zero(2, 3);
  const std::vector<double> adv = {0.5, -0.5};
  GrpoOptions o;
  using B = GrpoBatch<double>;
  EXPECT_THROW((void)grpo_loss(B{lp, lp, ref, Matrix::Ones(2, 2), adv}, o), core::InvalidArgument);
  EXPECT_THROW((void)grpo_loss(B{lp, Matrix::Zero(3, 3), ref, mask, adv}, o),
               core::InvalidArgument);
  EXPECT_THROW((void)grpo_loss(B{lp, lp, Matrix::Zero(2, 4), mask, adv}, o), core::InvalidArgument);
  EXPECT_THROW((void)grpo_loss(B{lp, lp, Matrix(0, 0), mask, adv}, o),
               core::InvalidArgument);  // kl_coef > 0
  const std::vector<double> one_adv = {0.5};
  EXPECT_THROW((void)grpo_loss(B{lp, lp, ref, mask, one_adv}, o), core::InvalidArgument);
  const Matrix empty(0, 0);
  const std::vector<double> no_adv;
  EXPECT_THROW((void)grpo_loss(B{empty, empty, empty, empty, no_adv}, o), core::InvalidArgument);
  Matrix half = mask;
  half(1, 2) = 0.5;
  EXPECT_THROW((void)grpo_loss(B{lp, lp, ref, half, adv}, o), core::InvalidArgument);
  Matrix g(2, 2);
  EXPECT_THROW((void)grpo_loss(B{lp, lp, ref, mask, adv}, o, g), core::InvalidArgument);
  GrpoOptions short_len;
  short_len.loss_type = LossType::dr_grpo;
  short_len.max_len = 2;
  EXPECT_THROW((void)grpo_loss(B{lp, lp, ref, mask, adv}, short_len), core::InvalidArgument);
  GrpoOptions bad_clip;
  bad_clip.clip_low = 1.5;
  EXPECT_THROW((void)grpo_loss(B{lp, lp, ref, mask, adv}, bad_clip), core::InvalidArgument);

  Matrix nan_lp = lp;
  nan_lp(1, 1) = std::numeric_limits<double>::quiet_NaN();
  auto r = grpo_loss(B{nan_lp, lp, ref, mask, adv}, o);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, core::Errc::non_finite);
  EXPECT_NE(r.error().message.find("logp[1][1]"), std::string::npos) << r.error().message;
  Matrix inf_ref = ref;
  inf_ref(0, 2) = -std::numeric_limits<double>::infinity();
  r = grpo_loss(B{lp, lp, inf_ref, mask, adv}, o);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("ref_logp[0][2]"), std::string::npos) << r.error().message;
  const std::vector<double> nan_adv = {0.5, std::numeric_limits<double>::quiet_NaN()};
  r = grpo_loss(B{lp, lp, ref, mask, nan_adv}, o);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("advantages[1]"), std::string::npos);
  // NaN at a padded position is not an error.
  Matrix padded = mask;
  padded(1, 1) = 0.0;
  EXPECT_TRUE(grpo_loss(B{nan_lp, lp, ref, padded, adv}, o));
}

// ---------------------------------------------------------------- options

TEST(GrpoOptions, JsonRoundTripAndErrors) {
  const auto defaults = grpo_options_from_json(nlohmann::json::object(), "grpo.json");
  EXPECT_EQ(to_json(defaults), to_json(GrpoOptions{}));
  EXPECT_EQ(defaults.adv_eps, 1e-4);
  EXPECT_EQ(defaults.kl_coef, 0.001);
  const auto j = nlohmann::json::parse(
      R"({"std": "population", "adv_eps": 1e-6, "scale": "none", "clip_low": 0.1, "clip_high": 0.3,
          "kl_coef": 0.04, "kl": "low_var_kl", "loss_type": "dr_grpo", "max_len": 64, "importance": "sequence_sum",
          "clip_ratio_c": 3.0, "log_ratio_clamp": 20.0})");
  const auto o = grpo_options_from_json(j, "grpo.json");
  EXPECT_EQ(o.std, StdKind::population);
  EXPECT_EQ(o.scale, AdvantageScale::none);
  EXPECT_EQ(o.kl, KlEstimator::low_var_kl);
  EXPECT_EQ(o.loss_type, LossType::dr_grpo);
  EXPECT_EQ(o.max_len, 64);
  EXPECT_EQ(o.importance, ImportanceLevel::sequence_sum);
  EXPECT_EQ(o.clip_ratio_c, 3.0);
  EXPECT_EQ(o.log_ratio_clamp, 20.0);
  EXPECT_EQ(to_json(o), j);
  EXPECT_FALSE(defaults.clip_ratio_c);  // off unless asked for: TRL has no dual clip
  EXPECT_FALSE(defaults.log_ratio_clamp);
  // "sequence" is TRL's importance_sampling_level="sequence": the mean log-ratio (GSPO).
  const auto trl =
      grpo_options_from_json(nlohmann::json::parse(R"({"importance": "sequence"})"), "grpo.json");
  EXPECT_EQ(trl.importance, ImportanceLevel::sequence_mean);
  EXPECT_EQ(to_json(trl)["importance"], "sequence_mean");
  auto expect_error = [](const char* text, const char* field) {
    try {
      (void)grpo_options_from_json(nlohmann::json::parse(text), "grpo.json");
      ADD_FAILURE() << text;
    } catch (const core::FileError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  expect_error(R"({"clip": 0.2})", "clip");
  expect_error(R"({"kl": "k4"})", "kl");
  expect_error(R"({"adv_eps": "small"})", "adv_eps");
  expect_error(R"({"kl_coef": -1})", "kl_coef");
  expect_error(R"({"importance": "seq"})", "sequence_sum");  // the message lists the spellings
  expect_error(R"({"clip_ratio_c": 1.0})", "clip_ratio_c");
  expect_error(R"({"log_ratio_clamp": 0})", "log_ratio_clamp");
}

}  // namespace
}  // namespace lrft::rl
