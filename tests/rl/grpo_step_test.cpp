#include "lrft/rl/grpo_step.hpp"
#include "lrft/rl/concepts/policy.hpp"
#include "lrft/rl/concepts/reward.hpp"
#include "support/tiny_decoder.hpp"

#include <lrft/reward/process_reward.hpp>

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numeric>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::rl {
namespace {

using core::ActionChunk;
using core::ChunkShape;
using core::TokenIds;

// A policy with no model at all: an independent categorical distribution per position, with
// its own logits, trained by plain SGD on the logits. It ignores the prompt.
class TablePolicy {
 public:
  struct Prompt {};

  TablePolicy(std::size_t positions, std::size_t vocab, double learning_rate)
      : positions_(positions),
        vocab_(vocab),
        lr_(learning_rate),
        logits_(positions * vocab, 0.0),
        grad_(positions * vocab, 0.0) {}

  void sample(const Prompt&, double temperature, core::Rng& rng, Completion& out) const {
    out.ids.clear();
    out.logp.clear();
    std::vector<double> p(vocab_);
    for (std::size_t l = 0; l < positions_; ++l) {
      probs(l, temperature, p);
      const auto k = rng.categorical(p);
      out.ids.push_back(static_cast<core::TokenId>(k));
      out.logp.push_back(std::log(p[k]));
    }
  }

  void log_probs(const Prompt&, core::TokenSpan ids, double temperature,
                 std::span<double> logp) const {
    std::vector<double> p(vocab_);
    for (std::size_t l = 0; l < ids.size(); ++l) {
      probs(l, temperature, p);
      logp[l] = std::log(p[static_cast<std::size_t>(ids[l])]);
    }
  }

  // d logp(a) / d logit_v = ([v == a] - p_v) / temperature.
  void backward(const Prompt&, core::TokenSpan ids, double temperature,
                std::span<const double> J_loss_logp) {
    std::vector<double> p(vocab_);
    for (std::size_t l = 0; l < ids.size(); ++l) {
      probs(l, temperature, p);
      for (std::size_t v = 0; v < vocab_; ++v) {
        const double indicator = static_cast<std::size_t>(ids[l]) == v ? 1.0 : 0.0;
        grad_[l * vocab_ + v] += J_loss_logp[l] * (indicator - p[v]) / temperature;
      }
    }
  }

  void step() {
    for (std::size_t i = 0; i < logits_.size(); ++i) {
      logits_[i] -= lr_ * grad_[i];
      grad_[i] = 0.0;
    }
    ++steps_;
  }

  [[nodiscard]] TablePolicy snapshot() const { return *this; }
  [[nodiscard]] int steps() const { return steps_; }
  [[nodiscard]] double logit(std::size_t l, std::size_t v) const { return logits_[l * vocab_ + v]; }

 private:
  void probs(std::size_t l, double temperature, std::vector<double>& p) const {
    double top = logits_[l * vocab_];
    for (std::size_t v = 0; v < vocab_; ++v) top = std::max(top, logits_[l * vocab_ + v]);
    double sum = 0;
    for (std::size_t v = 0; v < vocab_; ++v) {
      p[v] = std::exp((logits_[l * vocab_ + v] - top) / temperature);
      sum += p[v];
    }
    for (auto& x : p) x /= sum;
  }

  std::size_t positions_;
  std::size_t vocab_;
  double lr_;
  std::vector<double> logits_;
  std::vector<double> grad_;
  int steps_ = 0;
};

using testing_support::TinyDecoder;

using TinyReward = reward::ProcessReward<TinyDecoder>;
static_assert(Policy<TablePolicy>);
static_assert(Reward<TinyReward>);

TEST(GrpoStep, RewardRisesOnATablePolicy) {
  const TinyDecoder decoder;
  const TinyReward reward(decoder);
  TinyReward::Workspace ws;
  const TokenIds target_ids = {3, 17, 12, 8, 10, 20};  // a 2 x 3 chunk
  const auto target = reward.decode_target(target_ids, ChunkShape{2, 3}, ws);
  ASSERT_TRUE(target);
  const std::vector<TablePolicy::Prompt> prompts(2);
  const std::vector<TinyReward::Target> targets = {*target, *target};

  TablePolicy policy(6, 21, 40.0);
  const TablePolicy reference = policy.snapshot();
  core::Rng rng(2024);
  GrpoStepOptions options;
  options.group_size = 8;
  options.temperature = 1.0;
  options.num_iterations = 2;
  std::vector<double> means;
  // 160 steps: enough for the argmax check below at every position for any seed tried (at 80
  // steps a neighbouring token, nearly as good for CTAR, still led at one position for 2 of 40
  // seeds).
  for (int step = 0; step < 160; ++step) {
    const auto stats =
        grpo_step(policy, reference, reward, std::span(prompts), std::span(targets), rng, options);
    ASSERT_TRUE(stats) << stats.error().message;
    EXPECT_EQ(stats->valid_rate, 1.0);  // six ids in range always decode
    ASSERT_EQ(stats->terms.size(), 3U);
    EXPECT_EQ(stats->terms[0].first, "fcr");
    EXPECT_DOUBLE_EQ(stats->terms[0].second, 1.0);
    EXPECT_NEAR(
        stats->mean_reward,
        0.7 * stats->terms[1].second + 0.3 * stats->terms[2].second + 0.1 * stats->terms[0].second,
        1e-12);
    EXPECT_GE(stats->kl, 0.0);  // k3 is non-negative
    means.push_back(stats->mean_reward);
  }
  EXPECT_EQ(policy.steps(), 320);
  const double first = std::accumulate(means.begin(), means.begin() + 10, 0.0) / 10.0;
  const double last = std::accumulate(means.end() - 10, means.end(), 0.0) / 10.0;
  EXPECT_GT(last, first + 0.3) << "first 10 steps " << first << ", last 10 " << last;
  RecordProperty("mean_reward_first_10_steps",
                 std::to_string(first));  // the figures docs/grpo.md quotes
  RecordProperty("mean_reward_last_10_steps", std::to_string(last));
  // The policy now prefers the target's token at every position.
  for (std::size_t l = 0; l < 6; ++l) {
    const auto want = static_cast<std::size_t>(target_ids[l]);
    for (std::size_t v = 0; v < 21; ++v) {
      if (v != want) {
        EXPECT_GT(policy.logit(l, want), policy.logit(l, v)) << "position " << l;
      }
    }
  }
  // The reference did not move.
  EXPECT_EQ(reference.logit(0, 3), 0.0);
}

TEST(GrpoStep, FirstIterationHasUnitRatios) {
  const TinyDecoder decoder;
  const TinyReward reward(decoder);
  TinyReward::Workspace ws;
  const auto target = reward.decode_target(TokenIds{1, 2, 3, 4, 5, 6}, ChunkShape{2, 3}, ws);
  ASSERT_TRUE(target);
  const std::vector<TablePolicy::Prompt> prompts(1);
  const std::vector<TinyReward::Target> targets = {*target};
  TablePolicy policy(6, 21, 1.0);
  const TablePolicy reference = policy.snapshot();
  core::Rng rng(5);
  GrpoStepOptions options;
  options.grpo.kl_coef = 0.0;
  const auto stats =
      grpo_step(policy, reference, reward, std::span(prompts), std::span(targets), rng, options);
  ASSERT_TRUE(stats);
  // ratio 1 everywhere: no clipping, and the loss of -A summed per group is 0 for grpo.
  EXPECT_EQ(stats->clip_fraction, 0.0);
  EXPECT_NEAR(stats->loss, 0.0, 1e-9);
  EXPECT_EQ(stats->mean_length, 6.0);
}

TEST(GrpoStep, BadInput) {
  const TinyDecoder decoder;
  const TinyReward reward(decoder);
  TinyReward::Workspace ws;
  const auto target = reward.decode_target(TokenIds{1, 2, 3, 4, 5, 6}, ChunkShape{2, 3}, ws);
  ASSERT_TRUE(target);
  TablePolicy policy(6, 21, 1.0);
  const TablePolicy reference = policy.snapshot();
  core::Rng rng(5);
  const std::vector<TablePolicy::Prompt> prompts(2), none;
  const std::vector<TinyReward::Target> one = {*target}, no_targets;
  EXPECT_THROW((void)grpo_step(policy, reference, reward, std::span(prompts), std::span(one), rng),
               core::InvalidArgument);
  EXPECT_THROW(
      (void)grpo_step(policy, reference, reward, std::span(none), std::span(no_targets), rng),
      core::InvalidArgument);
  GrpoStepOptions bad;
  bad.group_size = 0;
  const std::vector<TablePolicy::Prompt> one_prompt(1);
  EXPECT_THROW(
      (void)grpo_step(policy, reference, reward, std::span(one_prompt), std::span(one), rng, bad),
      core::InvalidArgument);
  bad = {};
  bad.temperature = 0.0;
  EXPECT_THROW(
      (void)grpo_step(policy, reference, reward, std::span(one_prompt), std::span(one), rng, bad),
      core::InvalidArgument);
  EXPECT_EQ(policy.steps(), 0);
}

// A reward of one-token completions read from a table: token k scores kScores[k] and is valid
// unless kValid[k] is false; for the step statistics.
struct TableReward {
  struct Target {};
  struct Breakdown {
    double total = 0;
    bool valid = false;
    [[nodiscard]] std::array<double, 0> terms() const { return {}; }
  };
  static constexpr std::array<std::string_view, 0> term_names() { return {}; }
  std::vector<double> scores;
  std::vector<bool> valid;
  void score_group(const Target&, std::span<const TokenIds> completions,
                   std::span<Breakdown> out) const {
    for (std::size_t i = 0; i < completions.size(); ++i) {
      const auto k = static_cast<std::size_t>(completions[i].at(0));
      out[i] = {scores.at(k), valid.at(k)};
    }
  }
};
static_assert(Reward<TableReward>);

// The statistics recomputed from the scores grpo_step hands back: groups of G, ANOVA by validity.
void expect_step_statistics(const GrpoStepStats& stats,
                            const std::vector<TableReward::Breakdown>& scores, std::size_t group) {
  ASSERT_EQ(scores.size() % group, 0U);
  double constant = 0, within = 0, between = 0;
  const std::size_t groups = scores.size() / group;
  for (std::size_t b = 0; b < groups; ++b) {
    double mean = 0;
    for (std::size_t k = 0; k < group; ++k)
      mean += scores[b * group + k].total / static_cast<double>(group);
    bool all_equal = true;
    for (int side = 0; side < 2; ++side) {
      double sum = 0, count = 0;
      for (std::size_t k = 0; k < group; ++k) {
        const auto& s = scores[b * group + k];
        if (s.valid != (side == 0)) continue;
        sum += s.total;
        count += 1;
      }
      if (count > 0) between += count * (sum / count - mean) * (sum / count - mean);
    }
    for (std::size_t k = 0; k < group; ++k) {
      within += (scores[b * group + k].total - mean) * (scores[b * group + k].total - mean);
      all_equal = all_equal && scores[b * group + k].total == scores[b * group].total;
    }
    constant += all_equal ? 1.0 : 0.0;
  }
  EXPECT_DOUBLE_EQ(stats.zero_variance_groups, constant / static_cast<double>(groups));
  EXPECT_NEAR(stats.validity_explained, within > 0 ? between / within : 0.0, 1e-12);
}

TEST(GrpoStep, StatisticsSayWhetherValidityCarriesTheSignal) {
  TablePolicy policy(1, 4, 0.0);  // uniform over 4 tokens, learning rate 0: the policy stays
  const TablePolicy reference = policy.snapshot();
  const std::vector<TablePolicy::Prompt> prompts(16);
  const std::vector<TableReward::Target> targets(16);
  GrpoStepOptions options;
  options.group_size = 8;
  options.temperature = 1.0;
  core::Rng rng(99);
  std::vector<TableReward::Breakdown> scores;

  // Reward = validity: validity explains all of the variance.
  const TableReward binary{{0.0, 1.0, 1.0, 1.0}, {false, true, true, true}};
  auto stats = grpo_step(policy, reference, binary, std::span(prompts), std::span(targets), rng,
                         options, &scores);
  ASSERT_TRUE(stats);
  ASSERT_EQ(scores.size(), 128U);
  EXPECT_DOUBLE_EQ(stats->validity_explained, 1.0);
  expect_step_statistics(*stats, scores, 8);

  // Valid completions differ among themselves: validity explains part of it.
  const TableReward graded{{0.0, 0.2, 0.6, 1.0}, {false, true, true, true}};
  stats = grpo_step(policy, reference, graded, std::span(prompts), std::span(targets), rng, options,
                    &scores);
  ASSERT_TRUE(stats);
  EXPECT_GT(stats->validity_explained, 0.05);
  EXPECT_LT(stats->validity_explained, 0.95);
  expect_step_statistics(*stats, scores, 8);

  // Every completion equally good: every group constant, nothing explained.
  const TableReward flat{{0.5, 0.5, 0.5, 0.5}, {false, true, true, true}};
  stats = grpo_step(policy, reference, flat, std::span(prompts), std::span(targets), rng, options,
                    &scores);
  ASSERT_TRUE(stats);
  EXPECT_DOUBLE_EQ(stats->zero_variance_groups, 1.0);
  EXPECT_DOUBLE_EQ(stats->validity_explained, 0.0);
  EXPECT_DOUBLE_EQ(stats->reward_std, 0.0);
}

}  // namespace
}  // namespace lrft::rl
