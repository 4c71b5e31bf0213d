#pragma once
// Included by grpo_loss_kernel_test.cpp (the build's own flags) and
// grpo_loss_kernel_native_test.cpp
// (-march=native, so that the widest packet paths the build machine has are tested too).
//
// The GRPO loss's vectorized token kernel against a plain scalar transcription of the formulas
// in docs/grpo.md (std::exp, one token at a time, no packets, no fast paths), for every loss
// type, KL estimator and mask shape: the sign-unified surrogate, the zero-advantage rows, the
// prefix-mask paths and the batch-wide sums must give the transcription's values to rounding.
// Also: a non-finite log-prob named in every array under every estimator. (The exponentials'
// kernels are tested in tests/core/exp_kernels_test.cpp.)
#include <lrft/core/rng.hpp>
#include <lrft/rl/grpo_loss.hpp>

#include "support/grpo_batches.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <tuple>
#include <vector>

// A namespace of its own: the unity build (asan preset) puts several test files in one unit.
namespace lrft::rl::grpo_loss_kernel_test {
namespace {

using core::Index;

// ---------------------------------------------------------------- the scalar transcription

template <typename Scalar>
using M = TokenMatrix<Scalar>;

template <typename Scalar>
using Batch = testing_support::GrpoTestBatch<Scalar>;

struct Expected {
  double loss = 0, policy = 0, kl = 0, clip_fraction = 0;
  Index tokens = 0;
  M<double> grad;
};

// docs/grpo.md, token ratios, one token at a time in double.
template <typename Scalar>
Expected transcription(const Batch<Scalar>& b, const GrpoOptions& o) {
  const Index n = b.lp.rows(), t = b.lp.cols();
  Expected e;
  e.grad = M<double>::Zero(n, t);
  double total = 0;
  for (Index i = 0; i < n; ++i) total += static_cast<double>(b.mask.row(i).sum());
  const double lo = 1.0 - o.clip_low, hi = 1.0 + o.clip_high;
  double clipped = 0, kl_sum = 0;
  for (Index i = 0; i < n; ++i) {
    const double len = static_cast<double>(b.mask.row(i).sum());
    double w = 0;
    switch (o.loss_type) {
      case LossType::grpo:
        w = 1.0 / (static_cast<double>(n) * std::max(1.0, len));
        break;
      case LossType::bnpo:
        w = 1.0 / std::max(1.0, total);
        break;
      case LossType::dr_grpo:
        w = 1.0 / (static_cast<double>(n) * static_cast<double>(o.max_len.value_or(t)));
        break;
      case LossType::dapo:
        w = 1.0 / std::max(1.0, total);
        break;
    }
    const double a = static_cast<double>(b.adv[static_cast<std::size_t>(i)]);
    for (Index k = 0; k < t; ++k) {
      if (b.mask(i, k) == Scalar(0)) continue;
      const double lp = static_cast<double>(b.lp(i, k)), old = static_cast<double>(b.old(i, k)),
                   ref = static_cast<double>(b.ref(i, k));
      const double x = lp - old;
      const double bound = o.log_ratio_clamp.value_or(std::numeric_limits<double>::infinity());
      const double ratio = std::exp(std::clamp(x, -bound, bound));
      const double clip = std::clamp(ratio, lo, hi);
      double pg = -std::min(ratio * a, clip * a);
      // Rows with A = 0 have no surrogate, so nothing of theirs counts as clipped.
      bool stopped =
          (a > 0 && ratio > hi) || (a < 0 && ratio < lo) || (a != 0 && std::abs(x) > bound);
      if (o.clip_ratio_c && a < 0 && pg > -a * *o.clip_ratio_c) {  // verl's dual clip
        pg = -a * *o.clip_ratio_c;
        stopped = true;
      }
      const double g_pg = stopped ? 0.0 : -a * ratio;
      const double diff = ref - lp;
      double kl = 0, dkl = 0;
      switch (o.kl) {
        case KlEstimator::k1:
          kl = -diff;
          dkl = 1;
          break;
        case KlEstimator::k2:
          kl = 0.5 * diff * diff;
          dkl = -diff;
          break;
        case KlEstimator::k3:
          kl = std::exp(diff) - diff - 1;
          dkl = 1 - std::exp(diff);
          break;
        case KlEstimator::low_var_kl: {
          const double c = std::clamp(diff, -20.0, 20.0);
          const double raw = std::exp(c) - c - 1;
          kl = std::clamp(raw, -10.0, 10.0);
          dkl = (std::abs(diff) <= 20 && std::abs(raw) <= 10) ? 1 - std::exp(c) : 0.0;
          break;
        }
        case KlEstimator::abs:
          kl = std::abs(diff);
          dkl = diff < 0 ? 1.0 : diff > 0 ? -1.0 : 0.0;
          break;
      }
      e.policy += w * pg;
      e.loss += w * (pg + o.kl_coef * kl);
      kl_sum += kl;
      clipped += stopped ? 1.0 : 0.0;
      e.grad(i, k) = w * (g_pg + o.kl_coef * dkl);
    }
  }
  e.tokens = static_cast<Index>(total);
  e.kl = kl_sum / std::max(1.0, total);
  e.clip_fraction = clipped / std::max(1.0, total);
  return e;
}

using Masks = testing_support::GrpoMasks;

// Random batch: lengths 0, T and between; advantages of both signs and exactly 0; NaN at padding.
template <typename Scalar>
Batch<Scalar> random_batch(std::uint64_t seed, Index n, Index t, Masks masks) {
  return testing_support::random_grpo_batch<Scalar>(seed, n, t, {.masks = masks});
}

template <typename Scalar>
void expect_matches_transcription(const Batch<Scalar>& b, const GrpoOptions& o, double tol,
                                  const std::string& what) {
  const Expected e = transcription(b, o);
  M<Scalar> g =
      M<Scalar>::Constant(b.lp.rows(), b.lp.cols(), Scalar(7));  // every entry must be written
  const auto r = grpo_loss(GrpoBatch<Scalar>{b.lp, b.old, b.ref, b.mask, b.adv}, o, g);
  ASSERT_TRUE(r) << what << ": " << r.error().message;
  const auto near = [&](double got, double want) {
    return std::abs(got - want) <= tol * (1.0 + std::abs(want));
  };
  EXPECT_TRUE(near(r->loss, e.loss)) << what << " loss " << r->loss << " vs " << e.loss;
  EXPECT_TRUE(near(r->policy_loss, e.policy))
      << what << " policy " << r->policy_loss << " vs " << e.policy;
  EXPECT_TRUE(near(r->kl, e.kl)) << what << " kl " << r->kl << " vs " << e.kl;
  EXPECT_TRUE(near(r->clip_fraction, e.clip_fraction))
      << what << " clip " << r->clip_fraction << " vs " << e.clip_fraction;
  EXPECT_EQ(r->tokens, e.tokens) << what;
  EXPECT_GT(e.clip_fraction, 0.0) << what;  // both sides of the clip are exercised
  double scale = 0;
  for (Index i = 0; i < g.rows(); ++i) scale = std::max(scale, e.grad.row(i).cwiseAbs().maxCoeff());
  for (Index i = 0; i < g.rows(); ++i) {
    for (Index k = 0; k < g.cols(); ++k) {
      if (b.mask(i, k) == Scalar(0)) {
        ASSERT_EQ(g(i, k), Scalar(0)) << what << " padding " << i << "," << k;
      } else {
        ASSERT_LE(std::abs(static_cast<double>(g(i, k)) - e.grad(i, k)), tol * scale)
            << what << " token " << i << "," << k << ": " << g(i, k) << " vs " << e.grad(i, k);
      }
    }
  }
  const auto loss_only = grpo_loss(GrpoBatch<Scalar>{b.lp, b.old, b.ref, b.mask, b.adv}, o);
  ASSERT_TRUE(loss_only);
  EXPECT_EQ(loss_only->loss, r->loss) << what;
}

using Case = std::tuple<LossType, KlEstimator, Index, Masks>;

class GrpoLossKernel : public ::testing::TestWithParam<Case> {};

TEST_P(GrpoLossKernel, MatchesTheScalarTranscription) {
  const auto [loss_type, kl, t, masks] = GetParam();
  GrpoOptions o;
  o.loss_type = loss_type;
  o.kl = kl;
  o.kl_coef = 0.05;
  o.clip_low = 0.2;
  o.clip_high = 0.28;
  const std::string what = std::string(to_string(loss_type)) + "/" + std::string(to_string(kl)) +
                           "/T" + std::to_string(t) + "/masks" +
                           std::to_string(static_cast<int>(masks));
  for (std::uint64_t seed = 1; seed <= 2; ++seed) {
    expect_matches_transcription(
        random_batch<double>(seed * 31 + static_cast<std::uint64_t>(t), 37, t, masks), o, 1e-13,
        what + " double");
    expect_matches_transcription(
        random_batch<float>(seed * 37 + static_cast<std::uint64_t>(t), 37, t, masks), o, 2e-5,
        what + " float");
  }
}

// verl's dual clip and log-ratio clamp take the kernel's third surrogate; bounds tight enough
// that both stop the gradient of some tokens.
TEST_P(GrpoLossKernel, DualClipAndLogRatioClampMatchTheScalarTranscription) {
  const auto [loss_type, kl, t, masks] = GetParam();
  GrpoOptions o;
  o.loss_type = loss_type;
  o.kl = kl;
  o.kl_coef = 0.05;
  o.clip_high = 0.28;
  o.clip_ratio_c = 1.2;
  o.log_ratio_clamp = 0.35;
  const std::string what = std::string(to_string(loss_type)) + "/" + std::string(to_string(kl)) +
                           "/T" + std::to_string(t) + "/masks" +
                           std::to_string(static_cast<int>(masks)) + "/dual";
  const auto b = random_batch<double>(91 + static_cast<std::uint64_t>(t), 37, t, masks);
  expect_matches_transcription(b, o, 1e-13, what + " double");
  expect_matches_transcription(
      random_batch<float>(97 + static_cast<std::uint64_t>(t), 37, t, masks), o, 2e-5,
      what + " float");
  int capped = 0, clamped = 0;
  for (Index i = 0; i < b.lp.rows(); ++i) {
    for (Index k = 0; k < t; ++k) {
      if (b.mask(i, k) == 0.0) continue;
      const double x = b.lp(i, k) - b.old(i, k);
      clamped += std::abs(x) > 0.35 ? 1 : 0;
      capped += b.adv[static_cast<std::size_t>(i)] < 0 && std::exp(std::min(x, 0.35)) > 1.2 ? 1 : 0;
    }
  }
  if (t > 5) {
    EXPECT_GT(capped, 0) << what;
    EXPECT_GT(clamped, 0) << what;
  }
}

INSTANTIATE_TEST_SUITE_P(
    EveryOption, GrpoLossKernel,
    ::testing::Combine(::testing::Values(LossType::grpo, LossType::bnpo, LossType::dr_grpo,
                                         LossType::dapo),
                       ::testing::Values(KlEstimator::k1, KlEstimator::k2, KlEstimator::k3,
                                         KlEstimator::low_var_kl, KlEstimator::abs),
                       ::testing::Values(Index{64}, Index{37}, Index{5}),
                       ::testing::Values(Masks::prefix, Masks::holes, Masks::mixed)));

TEST(GrpoLossKernel, WithoutReferenceAndWithZeroCoefficient) {
  GrpoOptions o;
  o.kl_coef = 0.0;
  const auto b = random_batch<double>(3, 20, 29, Masks::mixed);
  expect_matches_transcription(b, o, 1e-13, "kl_coef 0 with ref");
  const M<double> none(0, 0);
  M<double> g(20, 29);
  const auto with_ref = grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o);
  const auto without = grpo_loss(GrpoBatch<double>{b.lp, b.old, none, b.mask, b.adv}, o, g);
  ASSERT_TRUE(with_ref && without);
  EXPECT_EQ(with_ref->policy_loss, without->policy_loss);
  EXPECT_EQ(without->kl, 0.0);
}

// Rows of T^2 beyond float's exact integers: the index-sum prefix test is not used, every row
// takes the general kernel, and the values are still the transcription's.
TEST(GrpoLossKernel, LongFloatRowsTakeTheGeneralKernel) {
  GrpoOptions o;
  o.kl_coef = 0.05;
  expect_matches_transcription(random_batch<float>(5, 4, 4100, Masks::mixed), o, 2e-5,
                               "T 4100 float");
}

// Masks with the count of a prefix but not its shape (ones after a zero) are not taken as one.
TEST(GrpoLossKernel, RowsThatOnlyLookLikePrefixes) {
  auto b = random_batch<double>(9, 6, 16, Masks::prefix);
  for (Index i = 0; i < 6; ++i) {
    b.mask.row(i).setZero();
    for (Index k = 0; k < 4 + i; ++k) b.mask(i, k) = 1.0;
    b.mask(i, 2) = 0.0;  // a hole ...
    b.mask(i, 8 + i) =
        1.0;  // ... and a one after the padding starts: same count as a prefix of 4 + i
    for (Index k = 0; k < 16; ++k) {
      if (b.mask(i, k) == 1.0 && std::isnan(b.lp(i, k))) {
        b.old(i, k) = -1.0;
        b.lp(i, k) = -0.6;
        b.ref(i, k) = -1.2;
      }
    }
    b.lp(i, 2) = std::numeric_limits<double>::quiet_NaN();  // at the hole: must not be read
  }
  GrpoOptions o;
  expect_matches_transcription(b, o, 1e-13, "prefix look-alikes");
}

// ---------------------------------------------------------------- non-finite inputs

using BadCase =
    std::tuple<KlEstimator, int, int>;  // estimator, array (0 logp, 1 old, 2 ref), value

class GrpoLossNonFinite : public ::testing::TestWithParam<BadCase> {};

TEST_P(GrpoLossNonFinite, IsNamedWhereverItIs) {
  const auto [kl, array, value] = GetParam();
  const double values[] = {std::numeric_limits<double>::quiet_NaN(),
                           std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity()};
  const char* names[] = {"logp", "old_logp", "ref_logp"};
  for (const LossType loss_type : {LossType::grpo, LossType::bnpo}) {
    for (const double adv : {0.7, -0.7, 0.0}) {
      auto b = random_batch<double>(4, 9, 21, Masks::prefix);
      b.adv.assign(9, adv);
      // Row 6 is long enough for token 12 (both an all-on packet for 2- and 4-lane packets and
      // a mixed one for 8 lanes when the row is 13..15 long).
      b.mask.row(6).setZero();
      for (Index k = 0; k < 14; ++k) {
        b.mask(6, k) = 1.0;
        b.old(6, k) = -1.0;
        b.lp(6, k) = -0.9;
        b.ref(6, k) = -1.1;
      }
      M<double>* target[] = {&b.lp, &b.old, &b.ref};
      (*target[array])(6, 12) = values[value];
      GrpoOptions o;
      o.kl = kl;
      o.loss_type = loss_type;
      M<double> g(9, 21);
      const auto r = grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o, g);
      ASSERT_FALSE(r) << names[array] << " = " << values[value];
      EXPECT_EQ(r.error().code, core::Errc::non_finite);
      EXPECT_NE(r.error().message.find(std::string(names[array]) + "[6][12]"), std::string::npos)
          << r.error().message;
      // The same value at a padded token is never read.
      b.mask(6, 12) = 0.0;
      EXPECT_TRUE(grpo_loss(GrpoBatch<double>{b.lp, b.old, b.ref, b.mask, b.adv}, o, g));
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    EveryEstimator, GrpoLossNonFinite,
    ::testing::Combine(::testing::Values(KlEstimator::k1, KlEstimator::k2, KlEstimator::k3,
                                         KlEstimator::low_var_kl, KlEstimator::abs),
                       ::testing::Range(0, 3), ::testing::Range(0, 3)));

}  // namespace
}  // namespace lrft::rl::grpo_loss_kernel_test
