// Tests of the Ceres-tuned per-dimension quantization scales (lrft/tokenizer/scale_fit.hpp) on
// synthetic chunks whose structure is known: a smooth small dimension, a rough large one, a
// medium one and a +-1 gripper.

#include "lrft/tokenizer/scale_fit.hpp"

#include "cli/scale_tuning.hpp"
#include "lrft/core/rng.hpp"
#include "lrft/tokenizer/dct.hpp"

#include <ceres/jet.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

namespace {

using lrft::core::ActionChunk;
using lrft::core::Errc;
using lrft::core::Index;
using lrft::core::Rng;
using lrft::tokenizer::ErrorMetric;
using lrft::tokenizer::quantization_errors;
using lrft::tokenizer::ScaleFitOptions;
using lrft::tokenizer::tune_scales;

constexpr Index kH = 10;

/// dim 0: smooth, amplitude 0.2; dim 1: rough (white noise 0.5 on a slope); dim 2: a medium
/// sinusoid with noise 0.05; dim 3: a gripper at -1 that may close to +1 at a random step.
std::vector<ActionChunk> synthetic(std::size_t n, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<ActionChunk> chunks;
  for (std::size_t i = 0; i < n; ++i) {
    ActionChunk c(kH, 4);
    const double phase = rng.uniform(0.0, 2.0 * std::numbers::pi);
    const double slope = rng.uniform(-0.05, 0.05);
    const double offset = rng.uniform(-0.5, 0.5);
    const auto close_at = static_cast<Index>(rng.below(2 * kH));
    for (Index t = 0; t < kH; ++t) {
      const double tt = static_cast<double>(t);
      c(t, 0) = 0.2 * std::sin(0.15 * tt + phase);
      c(t, 1) = offset + slope * tt + 0.5 * rng.normal();
      c(t, 2) = 0.6 * std::sin(0.6 * tt + phase) + 0.05 * rng.normal();
      c(t, 3) = t >= close_at ? 1.0 : -1.0;
    }
    chunks.push_back(std::move(c));
  }
  return chunks;
}

/// A lossless stand-in for BPE: one token per non-zero rounded coefficient plus one per chunk.
double nonzero_tokens(const std::vector<ActionChunk>& chunks, std::span<const double> scales) {
  double total = 0.0;
  for (const auto& chunk : chunks) {
    const ActionChunk coeff = lrft::tokenizer::dct_ortho<double>(chunk);
    total += 1.0;
    for (Index d = 0; d < coeff.cols(); ++d) {
      for (Index k = 0; k < coeff.rows(); ++k) {
        if (std::nearbyint(coeff(k, d) * scales[static_cast<std::size_t>(d)]) != 0.0) total += 1.0;
      }
    }
  }
  return total / static_cast<double>(chunks.size());
}

lrft::tokenizer::detail::MagnitudeBins bins_of(std::vector<double> values, double chunks) {
  return lrft::tokenizer::detail::bin_magnitudes(values, chunks);
}

TEST(ScaleFitModel, JetDerivativeMatchesFiniteDifferences) {
  using Jet = ceres::Jet<double, 1>;
  const auto bins = bins_of({0.001, -0.02, 0.04, 0.3, -1.5, 2.0, 0.0}, 1.0);
  for (const double u : {-3.0, 0.0, std::log(10.0), 5.0}) {
    const Jet mse = lrft::tokenizer::detail::model_mse(bins, Jet(u, 0), 4.0);
    const Jet bits = lrft::tokenizer::detail::model_bits(bins, Jet(u, 0), 4.0);
    const double h = 1e-6;
    const double mse_fd = (lrft::tokenizer::detail::model_mse(bins, u + h, 4.0) -
                           lrft::tokenizer::detail::model_mse(bins, u - h, 4.0)) /
                          (2 * h);
    const double bits_fd = (lrft::tokenizer::detail::model_bits(bins, u + h, 4.0) -
                            lrft::tokenizer::detail::model_bits(bins, u - h, 4.0)) /
                           (2 * h);
    EXPECT_NEAR(mse.a, lrft::tokenizer::detail::model_mse(bins, u, 4.0), 1e-15);
    EXPECT_NEAR(mse.v[0], mse_fd, 1e-6 * std::max(1.0, std::abs(mse_fd)));
    EXPECT_NEAR(bits.v[0], bits_fd, 1e-6 * std::max(1.0, std::abs(bits_fd)));
    EXPECT_LT(mse.v[0], 0.0) << "the model's error must fall as the scale grows";
    EXPECT_GT(bits.v[0], 0.0) << "the model's rate must grow with the scale";
    EXPECT_TRUE(std::isfinite(mse.v[0]) && std::isfinite(bits.v[0]));
  }
}

TEST(ScaleFitModel, FloatAgreesWithDouble) {
  const auto bins = bins_of({0.01, 0.2, -0.7, 1.3}, 1.0);
  for (const double u : {-1.0, 1.0, 3.0}) {
    const double d = lrft::tokenizer::detail::model_mse(bins, u, 4.0);
    const float f = lrft::tokenizer::detail::model_mse(bins, static_cast<float>(u), 4.0);
    EXPECT_NEAR(f, d, 1e-3 * d);
  }
}

TEST(ScaleFitModel, LimitsAreTheRoundingRegimes) {
  // Far below 1/(2s) a coefficient's whole value is error and it costs nothing; far above it
  // leaves 1/(12 s^2) of squared error and about log2(2 m s) bits.
  const auto bins = bins_of({0.5, -0.5}, 1.0);
  const double tiny = std::log(1e-4);
  EXPECT_NEAR(lrft::tokenizer::detail::model_mse(bins, tiny, 4.0), 0.25, 1e-6);
  EXPECT_NEAR(lrft::tokenizer::detail::model_bits(bins, tiny, 4.0), 0.0, 1e-6);
  const double s = 1e4;
  EXPECT_NEAR(lrft::tokenizer::detail::model_mse(bins, std::log(s), 4.0), 1.0 / (12 * s * s),
              1e-3 / (12 * s * s));
  EXPECT_NEAR(lrft::tokenizer::detail::model_bits(bins, std::log(s), 4.0), 2 * std::log2(1 + s),
              1e-3);
}

TEST(ScaleFit, OrdersScalesByRoughnessAndTarget) {
  const auto chunks = synthetic(1500, 1);
  ScaleFitOptions options;
  options.max_error = {0.01};
  const auto fit = tune_scales(chunks, options);
  ASSERT_TRUE(fit) << fit.error().message;
  // The smooth, small dimension leaves most coefficients below 1/(2s) at little cost in error;
  // the rough one needs the high-resolution scale 1/(sqrt(12) E).
  EXPECT_LT(fit->scales[0], fit->scales[2]);
  EXPECT_LT(fit->scales[2], fit->scales[1]);
  EXPECT_NEAR(fit->scales[1], 1.0 / (std::sqrt(12.0) * 0.01), 0.1 / (std::sqrt(12.0) * 0.01));
  // A tighter target for one dimension raises only that dimension's scale.
  options.max_error = {0.01, 0.01, 0.002, 0.01};
  const auto tighter = tune_scales(chunks, options);
  ASSERT_TRUE(tighter) << tighter.error().message;
  EXPECT_GT(tighter->scales[2], 2.0 * fit->scales[2]);
  EXPECT_EQ(tighter->scales[0], fit->scales[0]);
  EXPECT_EQ(tighter->scales[1], fit->scales[1]);
}

TEST(ScaleFit, GuaranteeHoldsOnFitAndWithinFivePercentOnHeldOut) {
  const auto chunks = synthetic(2000, 2);
  const auto held_out = synthetic(2000, 3);
  for (const auto metric : {ErrorMetric::rmse, ErrorMetric::max_abs}) {
    ScaleFitOptions options;
    options.metric = metric;
    options.max_error = metric == ErrorMetric::rmse ? std::vector<double>{0.02, 0.005, 0.01}
                                                    : std::vector<double>{0.05, 0.02, 0.03};
    options.max_error.push_back(0.01);
    options.state_dims = {3};
    const auto fit = tune_scales(chunks, options);
    ASSERT_TRUE(fit) << fit.error().message;
    const auto fitting = quantization_errors(chunks, fit->scales, options.state_dims);
    const auto other = quantization_errors(held_out, fit->scales, options.state_dims);
    for (std::size_t d = 0; d < 3; ++d) {
      const double target = options.max_error[d];
      const double on_fit = metric == ErrorMetric::rmse ? fitting[d].rmse : fitting[d].max_abs;
      EXPECT_LE(on_fit, target) << "dimension " << d;
      EXPECT_EQ(on_fit,
                metric == ErrorMetric::rmse ? fit->dims[d].error.rmse : fit->dims[d].error.max_abs);
      // Not far from the target either: the search found (nearly) the smallest scale.
      EXPECT_GT(on_fit, 0.5 * target) << "dimension " << d;
      if (metric == ErrorMetric::rmse) {
        EXPECT_LE(other[d].rmse, 1.05 * target) << "dimension " << d;
      }
    }
    EXPECT_EQ(fitting[3].state_mismatches, 0U);
    EXPECT_EQ(fit->dims[3].error.state_mismatches, 0U);
    EXPECT_TRUE(fit->dims[3].state);
    // A +-1 gripper keeps its state with a far coarser scale than the pose dimensions.
    EXPECT_LT(fit->scales[3], fit->scales[1]);
    // The state test is not vacuous: a much coarser scale flips states.
    std::vector<double> coarse = fit->scales;
    coarse[3] = fit->scales[3] / 3.0;
    EXPECT_GT(quantization_errors(chunks, coarse, options.state_dims)[3].state_mismatches, 0U);
  }
}

TEST(ScaleFit, DeterministicForASeed) {
  ScaleFitOptions options;
  options.max_error = {0.01};
  options.state_dims = {3};
  const auto a = tune_scales(synthetic(800, 7), options);
  const auto b = tune_scales(synthetic(800, 7), options);
  const auto c = tune_scales(synthetic(800, 8), options);
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(a->scales, b->scales);
  EXPECT_NE(a->scales, c->scales);
}

TEST(ScaleFit, QuantizationErrorsMatchTheTimeDomain) {
  const auto chunks = synthetic(50, 4);
  const std::vector<double> scales = {3.0, 17.0, 8.5, 0.7};
  const auto errors = quantization_errors(chunks, scales, std::vector<Index>{3});
  std::vector<double> sum_sq(4, 0.0);
  std::vector<double> max_abs(4, 0.0);
  std::vector<std::size_t> flips(4, 0);
  for (const auto& chunk : chunks) {
    ActionChunk q = lrft::tokenizer::dct_ortho<double>(chunk);
    for (Index d = 0; d < 4; ++d) {
      for (Index k = 0; k < kH; ++k) q(k, d) = std::nearbyint(q(k, d) * scales[d]) / scales[d];
    }
    const ActionChunk back = lrft::tokenizer::idct_ortho<double>(q);
    for (Index d = 0; d < 4; ++d) {
      for (Index t = 0; t < kH; ++t) {
        const double e = chunk(t, d) - back(t, d);
        sum_sq[d] += e * e;
        max_abs[d] = std::max(max_abs[d], std::abs(e));
        if ((chunk(t, d) > 0) != (back(t, d) > 0)) ++flips[d];
      }
    }
  }
  for (std::size_t d = 0; d < 4; ++d) {
    EXPECT_NEAR(errors[d].rmse, std::sqrt(sum_sq[d] / (50.0 * kH)), 1e-12);
    EXPECT_NEAR(errors[d].max_abs, max_abs[d], 1e-12);
  }
  EXPECT_EQ(errors[3].state_mismatches, flips[3]);
}

TEST(ScaleFit, BudgetModeSpendsAtMostTheBudget) {
  const auto chunks = synthetic(300, 5);
  auto counter = [&](std::span<const double> scales) { return nonzero_tokens(chunks, scales); };
  ScaleFitOptions options;
  options.state_dims = {3};
  double previous_error = 0.0;
  for (const double budget : {30.0, 20.0, 12.0}) {
    options.token_budget = budget;
    const auto fit = tune_scales(chunks, options, counter);
    ASSERT_TRUE(fit) << fit.error().message;
    EXPECT_LE(fit->mean_tokens, budget);
    EXPECT_EQ(fit->mean_tokens, nonzero_tokens(chunks, fit->scales));
    EXPECT_GT(fit->mean_tokens, 0.9 * budget) << "the budget should be nearly spent";
    EXPECT_LE(fit->token_evaluations, options.max_token_evaluations);
    EXPECT_EQ(fit->dims[3].error.state_mismatches, 0U);
    const double pose_error =
        fit->dims[0].error.rmse + fit->dims[1].error.rmse + fit->dims[2].error.rmse;
    EXPECT_GT(pose_error, previous_error) << "a smaller budget must cost accuracy";
    previous_error = pose_error;
  }
}

TEST(ScaleFitBadInput, ErrorBelowTheRoundingFloor) {
  ScaleFitOptions options;
  options.max_error = {1e-9};
  const auto fit = tune_scales(synthetic(100, 1), options);
  ASSERT_FALSE(fit);
  EXPECT_EQ(fit.error().code, Errc::unreachable);
  EXPECT_THAT(fit.error().message, testing::HasSubstr("rounding floor"));
}

TEST(ScaleFitBadInput, BudgetUnderOneTokenPerDimension) {
  const auto chunks = synthetic(100, 1);
  auto counter = [&](std::span<const double> scales) { return nonzero_tokens(chunks, scales); };
  ScaleFitOptions options;
  options.token_budget = 3.5;
  const auto fit = tune_scales(chunks, options, counter);
  ASSERT_FALSE(fit);
  EXPECT_EQ(fit.error().code, Errc::unreachable);
  EXPECT_THAT(fit.error().message, testing::HasSubstr("under one token per dimension"));
  // Above D but below what the coarsest scales need (the +-1 gripper held exactly).
  options.token_budget = 4.0;
  options.state_dims = {3};
  const auto coarse = tune_scales(
      chunks, options, [&](std::span<const double> s) { return 4.0 + nonzero_tokens(chunks, s); });
  ASSERT_FALSE(coarse);
  EXPECT_EQ(coarse.error().code, Errc::unreachable);
  EXPECT_THAT(coarse.error().message, testing::HasSubstr("smallest scale"));
}

TEST(ScaleFitBadInput, ConstantDimensionsGetFiniteScalesAndANote) {
  auto chunks = synthetic(200, 6);
  for (auto& c : chunks) {
    c.col(0).setConstant(-1.0);  // what QuantileNormalizer makes of a constant dimension
    c.col(2).setZero();
  }
  ScaleFitOptions options;
  options.max_error = {0.01};
  const auto fit = tune_scales(chunks, options);
  ASSERT_TRUE(fit) << fit.error().message;
  EXPECT_TRUE(fit->dims[0].constant);
  EXPECT_TRUE(fit->dims[2].constant);
  EXPECT_FALSE(fit->dims[1].constant);
  EXPECT_EQ(fit->scales[2], 1.0);
  EXPECT_EQ(fit->dims[2].error.rmse, 0.0);
  EXPECT_LE(fit->dims[0].error.rmse, 0.01);
  for (const double s : fit->scales) EXPECT_TRUE(std::isfinite(s) && s > 0.0);
  EXPECT_TRUE(std::isfinite(fit->model_bits));
  ASSERT_EQ(fit->notes.size(), 2U);
  EXPECT_THAT(fit->notes[0], testing::HasSubstr("dimension 0 is constant"));
  EXPECT_THAT(fit->notes[1], testing::HasSubstr("dimension 2 is constant"));
}

TEST(ScaleFitBadInput, TooFewChunksAndMalformedOptions) {
  ScaleFitOptions options;
  options.max_error = {0.01};
  const auto few = tune_scales(synthetic(3, 1), options);
  ASSERT_FALSE(few);
  EXPECT_EQ(few.error().code, Errc::invalid_argument);
  EXPECT_THAT(few.error().message, testing::HasSubstr("3 chunks are too few"));
  EXPECT_FALSE(tune_scales(std::vector<ActionChunk>{}, options));

  const auto chunks = synthetic(20, 1);
  auto broken = options;
  broken.max_error = {0.01, 0.01};
  EXPECT_THROW((void)tune_scales(chunks, broken), lrft::core::InvalidArgument);
  broken.max_error = {-1.0};
  EXPECT_THROW((void)tune_scales(chunks, broken), lrft::core::InvalidArgument);
  broken.max_error = {std::nan("")};
  EXPECT_THROW((void)tune_scales(chunks, broken), lrft::core::InvalidArgument);
  broken = options;
  broken.token_budget = 20.0;  // both targets
  EXPECT_THROW((void)tune_scales(chunks, broken), lrft::core::InvalidArgument);
  broken.max_error.clear();  // budget without a counter
  EXPECT_THROW((void)tune_scales(chunks, broken), lrft::core::InvalidArgument);
  broken = options;
  broken.state_dims = {4};
  EXPECT_THROW((void)tune_scales(chunks, broken), lrft::core::InvalidArgument);
  broken = options;
  broken.min_scale = 10.0;
  broken.max_scale = 1.0;
  EXPECT_THROW((void)tune_scales(chunks, broken), lrft::core::InvalidArgument);

  auto bad = chunks;
  bad[5](2, 1) = std::numeric_limits<double>::infinity();
  EXPECT_THROW((void)tune_scales(bad, options), lrft::core::InvalidArgument);
  bad = chunks;
  bad[7] = ActionChunk::Zero(kH, 3);
  EXPECT_THROW((void)tune_scales(bad, options), lrft::core::InvalidArgument);
}

TEST(TuneFastTokenizer, GuaranteeHoldsThroughTheTruePipeline) {
  const auto chunks = synthetic(400, 11);
  ScaleFitOptions options;
  options.max_error = {0.02, 0.01, 0.015, 0.0};
  options.max_error.back() = 1.0;  // ignored: dimension 3 is a state dimension
  options.state_dims = {3};
  options.token_refinements = 4;
  lrft::tokenizer::FastFitOptions fast;
  fast.vocab_size = 512;
  const auto tuned = lrft::tokenizer::tune_fast_tokenizer(chunks, options, fast);
  ASSERT_TRUE(tuned) << tuned.error().message;
  EXPECT_EQ(tuned->tokenizer.scale(), tuned->fit.scales);
  const auto measured =
      lrft::tokenizer::measure_tokenizer(tuned->tokenizer, chunks, options.state_dims);
  EXPECT_EQ(measured.failures, 0U);
  for (std::size_t d = 0; d < 3; ++d) {
    EXPECT_LE(measured.dims[d].rmse, options.max_error[d]) << "dimension " << d;
    EXPECT_EQ(measured.dims[d].rmse, tuned->fit.dims[d].error.rmse);
  }
  EXPECT_EQ(measured.dims[3].state_mismatches, 0U);
  EXPECT_EQ(measured.mean_tokens, tuned->fit.mean_tokens);
  EXPECT_GE(tuned->fit.token_evaluations, 1);
  // The coefficient range fits the vocabulary (FastTokenizer::fit would have thrown).
  EXPECT_LE(*tuned->tokenizer.max_token() - tuned->tokenizer.min_token(), 512);
}

TEST(TuneFastTokenizer, PreTokenizerAwareCandidatesNeverCostTokens) {
  const auto chunks = synthetic(300, 14);
  ScaleFitOptions options;
  options.max_error = {0.02};
  options.state_dims = {3};
  lrft::tokenizer::FastFitOptions fast;
  fast.vocab_size = 512;
  options.token_refinements = 1;
  const auto plain = lrft::tokenizer::tune_fast_tokenizer(chunks, options, fast);
  options.token_refinements = 6;
  const auto refined = lrft::tokenizer::tune_fast_tokenizer(chunks, options, fast);
  ASSERT_TRUE(plain && refined);
  EXPECT_LE(refined->fit.mean_tokens, plain->fit.mean_tokens);
  EXPECT_EQ(plain->fit.token_evaluations, 1);
  EXPECT_EQ(refined->fit.token_evaluations, 7);
  for (std::size_t d = 0; d < 3; ++d) {
    EXPECT_LE(refined->fit.dims[d].error.rmse, 0.02);
    // Candidates only raise scales above the smallest ones that meet the targets.
    EXPECT_GE(refined->fit.scales[d], plain->fit.scales[d]);
  }
  EXPECT_EQ(refined->fit.dims[3].error.state_mismatches, 0U);
}

TEST(TuneFastTokenizer, BudgetWithTheTrueBpe) {
  const auto chunks = synthetic(300, 12);
  lrft::tokenizer::FastFitOptions fast;
  fast.vocab_size = 512;
  const auto scalar = lrft::tokenizer::FastTokenizer::fit(chunks, fast);
  const double scalar_tokens = lrft::tokenizer::measure_tokenizer(scalar, chunks).mean_tokens;
  ScaleFitOptions options;
  options.state_dims = {3};
  options.token_budget = 0.7 * scalar_tokens;
  const auto tuned = lrft::tokenizer::tune_fast_tokenizer(chunks, options, fast);
  ASSERT_TRUE(tuned) << tuned.error().message;
  const auto measured =
      lrft::tokenizer::measure_tokenizer(tuned->tokenizer, chunks, options.state_dims);
  EXPECT_LE(measured.mean_tokens, *options.token_budget);
  EXPECT_EQ(measured.dims[3].state_mismatches, 0U);
}

TEST(ScaleTuningCli, ParsesAndRejectsOptionCombinations) {
  using lrft::cli::Args;
  using lrft::cli::parse_scale_tuning_options;
  using lrft::cli::UsageError;
  auto valued = lrft::cli::scale_tuning_valued_options();
  valued.insert("scale");
  const auto flags = lrft::cli::scale_tuning_flag_options();
  auto parse = [&](std::vector<std::string> argv) {
    return parse_scale_tuning_options(Args(argv, valued, flags));
  };
  const auto o = parse({"--tune-scales", "--max-error", "0.01,0.02", "--state-dims", "6",
                        "--error-metric", "max-abs"});
  EXPECT_TRUE(o.tune);
  EXPECT_EQ(o.fit.max_error, (std::vector<double>{0.01, 0.02}));
  EXPECT_EQ(o.fit.state_dims, (std::vector<Index>{6}));
  EXPECT_EQ(o.fit.metric, ErrorMetric::max_abs);
  const auto b = parse({"--tune-scales", "--token-budget", "20"});
  EXPECT_EQ(b.fit.token_budget, 20.0);
  EXPECT_FALSE(parse({}).tune);
  EXPECT_THROW(parse({"--max-error", "0.01"}), UsageError);
  EXPECT_THROW(parse({"--tune-scales"}), UsageError);
  EXPECT_THROW(parse({"--tune-scales", "--max-error", "0.01", "--token-budget", "3"}), UsageError);
  EXPECT_THROW(parse({"--tune-scales", "--max-error", "0.01", "--scale", "10"}), UsageError);
  EXPECT_THROW(parse({"--tune-scales", "--max-error", "-0.01"}), UsageError);
  EXPECT_THROW(parse({"--tune-scales", "--max-error", "0.01", "--error-metric", "l1"}), UsageError);
  EXPECT_THROW(parse({"--tune-scales", "--max-error", "0.01", "--state-dims", "-1"}), UsageError);
}

TEST(ScaleTuningCli, ReportsTunedAndScalarSideBySide) {
  const auto chunks = synthetic(200, 13);
  lrft::cli::ScaleTuningOptions options;
  options.tune = true;
  options.compare_scalar = true;
  options.fit.max_error = {0.02};
  options.fit.state_dims = {3};
  options.fit.token_refinements = 3;
  lrft::tokenizer::FastFitOptions fast;
  fast.vocab_size = 512;
  std::ostringstream out;
  const auto tokenizer = lrft::cli::tune_scales_for_fit(options, chunks, fast, out);
  ASSERT_EQ(tokenizer.scale().size(), 4U);
  const std::string report = out.str();
  EXPECT_THAT(report, testing::HasSubstr("tuned scales (max RMSE per dimension"));
  EXPECT_THAT(report, testing::HasSubstr("state, 0 flips"));
  EXPECT_THAT(report, testing::HasSubstr("compared with scale 10"));
  EXPECT_THAT(report, testing::HasSubstr("at scale 10's largest per-dimension RMSE"));
  EXPECT_THAT(report, testing::HasSubstr("mean tokens / chunk:"));
  options.fit.max_error = {1e-9};
  std::ostringstream ignored;
  EXPECT_THROW((void)lrft::cli::tune_scales_for_fit(options, chunks, fast, ignored),
               std::runtime_error);
}

}  // namespace
