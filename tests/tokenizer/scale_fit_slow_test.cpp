// What tuned per-dimension scales must reach on recorded robot actions
// (data/real_actions): with the pose dimensions held to the largest
// per-dimension RMSE that scale 10 reaches on the fitting episodes and the gripper as a state
// dimension, tuned scales need at least 10% fewer tokens per chunk than scale 10 on held-out
// Panda episodes, and never more on any of the samples. Chunks are H = 10 consecutive steps
// (stride 1) inside an episode, normalized with the quantile statistics of the fitting
// episodes; even-numbered episodes fit, odd-numbered ones are held out.

#include "lrft/tokenizer/scale_fit.hpp"

#include "lrft/core/normalizer.hpp"
#include "lrft/core/npy.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace {

using lrft::core::ActionChunk;
using lrft::core::Index;
namespace tok = lrft::tokenizer;

constexpr Index kH = 10;

struct Split {
  std::vector<ActionChunk> fit;
  std::vector<ActionChunk> held_out;
};

Split load(const std::string& name) {
  const std::filesystem::path dir = lrft::testing_support::data_dir() / "real_actions" / name;
  const auto actions = lrft::core::read_npy(dir / "actions.npy");
  const auto ends = lrft::core::read_npy(dir / "episode_ends.npy");
  EXPECT_EQ(actions.shape.size(), 2U);
  const auto rows = static_cast<Index>(actions.shape[0]);
  const auto dim = static_cast<Index>(actions.shape[1]);
  Eigen::MatrixXd all(rows, dim);
  for (Index r = 0; r < rows; ++r) {
    for (Index d = 0; d < dim; ++d) all(r, d) = actions.data[static_cast<std::size_t>(r * dim + d)];
  }
  std::vector<std::pair<Index, Index>> episodes;
  Index begin = 0;
  for (const double end : ends.data) {
    episodes.emplace_back(begin, static_cast<Index>(end));
    begin = static_cast<Index>(end);
  }
  Index fit_rows = 0;
  for (std::size_t e = 0; e < episodes.size(); e += 2)
    fit_rows += episodes[e].second - episodes[e].first;
  Eigen::MatrixXd fit_samples(fit_rows, dim);
  Index r = 0;
  for (std::size_t e = 0; e < episodes.size(); e += 2) {
    const Index n = episodes[e].second - episodes[e].first;
    fit_samples.middleRows(r, n) = all.middleRows(episodes[e].first, n);
    r += n;
  }
  const auto normalizer = lrft::core::QuantileNormalizer::fit(fit_samples);
  Split split;
  for (std::size_t e = 0; e < episodes.size(); ++e) {
    for (Index t = episodes[e].first; t + kH <= episodes[e].second; ++t) {
      const ActionChunk raw = all.middleRows(t, kH);
      auto normalized = normalizer.normalize<double>(raw);
      EXPECT_TRUE(normalized);
      (e % 2 == 0 ? split.fit : split.held_out).push_back(*normalized);
    }
  }
  return split;
}

void print_table(const std::string& name, const tok::TokenizerMeasurement& scalar_fit,
                 const tok::TokenizerMeasurement& scalar_held, const tok::TunedTokenizer& tuned,
                 const tok::TokenizerMeasurement& tuned_held) {
  std::printf("\n%s: %zu dims, target RMSE %.5f, tuning %.2f s (%d Ceres solves)\n", name.c_str(),
              tuned.fit.dims.size(), tuned.fit.dims.front().target, tuned.fit.seconds,
              tuned.fit.solver_runs);
  std::printf(
      "  dim  scale10 rmse fit/held        tuned scale  rmse fit/held        max_abs fit   flips "
      "fit/held\n");
  for (std::size_t d = 0; d < tuned.fit.dims.size(); ++d) {
    const auto& f = tuned.fit.dims[d];
    std::printf("  %3zu  %.5f / %.5f   %9.3f  %.5f / %.5f   %.4f%s   %zu/%zu\n", d,
                scalar_fit.dims[d].rmse, scalar_held.dims[d].rmse, f.scale, f.error.rmse,
                tuned_held.dims[d].rmse, f.error.max_abs, f.state ? " (state)" : "",
                f.error.state_mismatches, tuned_held.dims[d].state_mismatches);
  }
  std::printf(
      "  tokens per chunk: scale 10 %.3f fit / %.3f held-out; tuned %.3f fit / %.3f held-out "
      "(%+.1f%% held-out)\n",
      scalar_fit.mean_tokens, scalar_held.mean_tokens, tuned.measured.mean_tokens,
      tuned_held.mean_tokens, 100.0 * (tuned_held.mean_tokens / scalar_held.mean_tokens - 1.0));
  std::fflush(stdout);
}

/// Runs the comparison on one sample; returns held-out tokens (scale 10, tuned).
std::pair<double, double> compare(const std::string& name, const std::vector<Index>& state_dims) {
  const Split split = load(name);
  EXPECT_GE(split.fit.size(), 8U);
  EXPECT_FALSE(split.held_out.empty());
  tok::FastFitOptions fast;
  const auto scalar = tok::FastTokenizer::fit(split.fit, fast);
  const auto scalar_fit = tok::measure_tokenizer(scalar, split.fit, state_dims);
  const auto scalar_held = tok::measure_tokenizer(scalar, split.held_out, state_dims);
  double target = 0.0;
  for (std::size_t d = 0; d < scalar_fit.dims.size(); ++d) {
    if (std::find(state_dims.begin(), state_dims.end(), static_cast<Index>(d)) ==
        state_dims.end()) {
      target = std::max(target, scalar_fit.dims[d].rmse);
    }
  }
  tok::ScaleFitOptions options;
  options.max_error = {target};
  options.state_dims = state_dims;
  const auto tuned = tok::tune_fast_tokenizer(split.fit, options, fast);
  if (!tuned) {
    ADD_FAILURE() << name << ": " << tuned.error().message;
    return {0.0, 0.0};
  }
  const auto tuned_held = tok::measure_tokenizer(tuned->tokenizer, split.held_out, state_dims);
  print_table(name, scalar_fit, scalar_held, *tuned, tuned_held);
  std::printf(
      "  held-out chunks that do not round-trip (a coefficient outside the fitted alphabet): scale "
      "10 %zu, tuned %zu of %zu\n",
      scalar_held.failures, tuned_held.failures, split.held_out.size());
  for (std::size_t d = 0; d < tuned->fit.dims.size(); ++d) {
    const auto& f = tuned->fit.dims[d];
    if (f.state) {
      EXPECT_EQ(f.error.state_mismatches, 0U) << name << " dimension " << d;
    } else {
      EXPECT_LE(f.error.rmse, target) << name << " dimension " << d;
    }
  }
  EXPECT_LE(tuned_held.mean_tokens, scalar_held.mean_tokens) << name;
  EXPECT_LE(tuned->measured.mean_tokens, scalar_fit.mean_tokens) << name;
  return {scalar_held.mean_tokens, tuned_held.mean_tokens};
}

TEST(ScaleFitRealData, PandaNeedsAtLeastTenPercentFewerTokens) {
  const auto [scalar, tuned] = compare("robosuite_v1_panda", {6});
  EXPECT_LE(tuned, 0.9 * scalar);
}

TEST(ScaleFitRealData, BridgeNeverNeedsMoreTokens) {
  (void)compare("bridge_v1_widowx", {6});
}

TEST(ScaleFitRealData, AdroitNeverNeedsMoreTokens) {
  (void)compare("adroit_door_human", {});
}

}  // namespace
