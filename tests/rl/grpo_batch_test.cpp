// grpo_step over a BatchPolicy: the batched calls are used, and they give bit for bit the same
// step as the per-completion calls of the same policy; a batch policy that breaks the contract
// (sizes, non-finite log-probs) gets the same errors as a plain one.
#include "lrft/rl/concepts/policy.hpp"
#include "lrft/rl/concepts/reward.hpp"
#include "lrft/rl/grpo_step.hpp"
#include "support/single_call_view.hpp"
#include "support/tiny_decoder.hpp"

#include <lrft/reward/process_reward.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstddef>
#include <limits>
#include <span>
#include <vector>

namespace lrft::rl {
namespace {

using core::ActionChunk;
using core::ChunkShape;
using core::TokenIds;

// An independent categorical per position and per prompt class (the prompt's `shift` rotates
// the logits), trained by SGD on the logits. Its completions have a random length in [1, L]
// (position l ends the completion with probability 1/4 after the first token), so padding is
// exercised. It models BatchPolicy by looping over the per-completion calls, so the batched and
// the single paths give identical numbers; it counts the calls of each kind.
class LoopBatchPolicy {
 public:
  struct Prompt {
    std::size_t shift = 0;
  };

  LoopBatchPolicy(std::size_t positions, std::size_t vocab, double learning_rate)
      : positions_(positions),
        vocab_(vocab),
        lr_(learning_rate),
        logits_(positions * vocab, 0.0),
        grad_(positions * vocab, 0.0) {
    for (std::size_t i = 0; i < logits_.size(); ++i)
      logits_[i] = 0.1 * std::sin(static_cast<double>(i));
  }

  void sample(const Prompt& prompt, double temperature, core::Rng& rng, Completion& out) const {
    ++single_calls;
    out.ids.clear();
    out.logp.clear();
    std::vector<double> p(vocab_);
    for (std::size_t l = 0; l < positions_; ++l) {
      if (l > 0 && rng.uniform() < 0.25) break;
      probs(prompt, l, temperature, p);
      const auto k = rng.categorical(p);
      out.ids.push_back(static_cast<core::TokenId>(k));
      out.logp.push_back(std::log(p[k]));
    }
  }

  void log_probs(const Prompt& prompt, core::TokenSpan ids, double temperature,
                 std::span<double> logp) const {
    ++single_calls;
    std::vector<double> p(vocab_);
    for (std::size_t l = 0; l < ids.size(); ++l) {
      probs(prompt, l, temperature, p);
      logp[l] = std::log(p[static_cast<std::size_t>(ids[l])]);
    }
  }

  void sample_batch(std::span<const Prompt> prompts, std::size_t group, double temperature,
                    std::span<core::Rng> rngs, std::span<Completion> out) const {
    ++batch_calls;
    EXPECT_EQ(rngs.size(), prompts.size() * group);
    EXPECT_EQ(out.size(), prompts.size() * group);
    const long before = single_calls;
    for (std::size_t i = 0; i < out.size(); ++i)
      sample(prompts[i / group], temperature, rngs[i], out[i]);
    single_calls = before;
    if (corrupt_sizes) out.back().logp.push_back(0.0);
  }

  void log_probs_batch(std::span<const Prompt> prompts, std::size_t group,
                       std::span<const TokenIds> ids, double temperature,
                       std::span<const std::span<double>> logp) const {
    ++batch_calls;
    EXPECT_EQ(ids.size(), prompts.size() * group);
    EXPECT_EQ(logp.size(), prompts.size() * group);
    const long before = single_calls;
    for (std::size_t i = 0; i < ids.size(); ++i) {
      EXPECT_EQ(logp[i].size(), ids[i].size());
      log_probs(prompts[i / group], ids[i], temperature, logp[i]);
    }
    single_calls = before;
    if (nan_logp && !logp.back().empty()) logp.back()[0] = std::numeric_limits<double>::quiet_NaN();
  }

  void backward(const Prompt& prompt, core::TokenSpan ids, double temperature,
                std::span<const double> J_loss_logp) {
    std::vector<double> p(vocab_);
    for (std::size_t l = 0; l < ids.size(); ++l) {
      probs(prompt, l, temperature, p);
      for (std::size_t v = 0; v < vocab_; ++v) {
        const double indicator = static_cast<std::size_t>(ids[l]) == v ? 1.0 : 0.0;
        grad_[l * vocab_ + (v + prompt.shift) % vocab_] +=
            J_loss_logp[l] * (indicator - p[v]) / temperature;
      }
    }
  }

  void step() {
    for (std::size_t i = 0; i < logits_.size(); ++i) {
      logits_[i] -= lr_ * grad_[i];
      grad_[i] = 0.0;
    }
  }

  [[nodiscard]] LoopBatchPolicy snapshot() const { return *this; }
  [[nodiscard]] const std::vector<double>& logits() const { return logits_; }

  mutable long single_calls = 0;  ///< Calls of sample / log_probs from outside the batch calls.
  mutable long batch_calls = 0;   ///< Calls of sample_batch / log_probs_batch.
  bool corrupt_sizes = false;     ///< sample_batch returns one log-prob too many.
  bool nan_logp = false;          ///< log_probs_batch writes a NaN.

 private:
  // p_v = softmax(logits[l][(v + shift) % V] / temperature).
  void probs(const Prompt& prompt, std::size_t l, double temperature,
             std::vector<double>& p) const {
    double top = -std::numeric_limits<double>::infinity();
    for (std::size_t v = 0; v < vocab_; ++v) top = std::max(top, logit(prompt, l, v));
    double sum = 0;
    for (std::size_t v = 0; v < vocab_; ++v) {
      p[v] = std::exp((logit(prompt, l, v) - top) / temperature);
      sum += p[v];
    }
    for (auto& x : p) x /= sum;
  }
  [[nodiscard]] double logit(const Prompt& prompt, std::size_t l, std::size_t v) const {
    return logits_[l * vocab_ + (v + prompt.shift) % vocab_];
  }

  std::size_t positions_;
  std::size_t vocab_;
  double lr_;
  std::vector<double> logits_;
  std::vector<double> grad_;
};

// The same policy seen as a plain Policy only: grpo_step takes the per-completion path.
using PlainView = testing_support::SingleCallView<LoopBatchPolicy>;

static_assert(BatchPolicy<LoopBatchPolicy>);
static_assert(Policy<PlainView> && !BatchPolicy<PlainView>);

using BatchTestDecoder = testing_support::TinyDecoder;
using BatchTestReward = reward::ProcessReward<BatchTestDecoder>;

struct BatchFixture {
  BatchTestDecoder decoder;
  BatchTestReward reward{decoder};
  std::vector<LoopBatchPolicy::Prompt> prompts = {{0}, {3}, {7}};
  std::vector<BatchTestReward::Target> targets;
  BatchFixture() {
    BatchTestReward::Workspace ws;
    for (const TokenIds& ids :
         {TokenIds{3, 17, 12, 8}, TokenIds{10, 10, 1, 20}, TokenIds{5, 6, 7, 8}}) {
      targets.push_back(*reward.decode_target(ids, ChunkShape{2, 2}, ws));
    }
  }
};

void expect_same_stats(const GrpoStepStats& a, const GrpoStepStats& b) {
  EXPECT_EQ(a.mean_reward, b.mean_reward);
  EXPECT_EQ(a.reward_std, b.reward_std);
  ASSERT_EQ(a.terms.size(), b.terms.size());
  for (std::size_t k = 0; k < a.terms.size(); ++k) {
    EXPECT_EQ(a.terms[k].first, b.terms[k].first);
    EXPECT_EQ(a.terms[k].second, b.terms[k].second);
  }
  EXPECT_EQ(a.valid_rate, b.valid_rate);
  EXPECT_EQ(a.kl, b.kl);
  EXPECT_EQ(a.clip_fraction, b.clip_fraction);
  EXPECT_EQ(a.loss, b.loss);
  EXPECT_EQ(a.mean_length, b.mean_length);
}

TEST(GrpoBatch, BatchedAndSinglePathsGiveTheSameSteps) {
  const BatchFixture fx;
  LoopBatchPolicy batched(4, 21, 5.0);
  PlainView single(batched.snapshot());
  const LoopBatchPolicy batched_ref = batched.snapshot();
  const PlainView single_ref = single.snapshot();
  core::Rng rng_a(99), rng_b(99);
  GrpoStepOptions options;
  options.group_size = 5;
  options.temperature = 0.9;
  options.num_iterations = 2;
  options.grpo.kl_coef = 0.05;
  double first_reward = 0, last_reward = 0, length_sum = 0;
  for (int step = 0; step < 12; ++step) {
    const auto a = grpo_step(batched, batched_ref, fx.reward, std::span(fx.prompts),
                             std::span(fx.targets), rng_a, options);
    const auto b = grpo_step(single, single_ref, fx.reward, std::span(fx.prompts),
                             std::span(fx.targets), rng_b, options);
    ASSERT_TRUE(a) << a.error().message;
    ASSERT_TRUE(b) << b.error().message;
    expect_same_stats(*a, *b);
    EXPECT_EQ(batched.logits(), single.inner().logits()) << "step " << step;
    if (step == 0) first_reward = a->mean_reward;
    last_reward = a->mean_reward;
    length_sum += a->mean_length;
  }
  // The steps did something: the parameters moved and completions of several lengths occurred.
  EXPECT_NE(batched.logits(), batched_ref.logits());
  EXPECT_NE(first_reward, last_reward);
  EXPECT_GT(length_sum / 12, 1.0);
  EXPECT_LT(length_sum / 12, 4.0);
  // The batched path made only batched calls: one sample_batch and 1 + num_iterations
  // log_probs_batch (reference, then each iteration) per step; the single path none.
  EXPECT_EQ(batched.single_calls, 0);
  EXPECT_EQ(batched.batch_calls, 12 * 3);
  EXPECT_EQ(batched_ref.single_calls, 0);
  EXPECT_EQ(batched_ref.batch_calls, 12);
  EXPECT_EQ(single.inner().batch_calls, 0);
  EXPECT_GT(single.inner().single_calls, 12 * 15);
}

TEST(GrpoBatch, EachCompletionDrawsFromItsOwnStreamOfOneSeedDraw) {
  const BatchFixture fx;
  LoopBatchPolicy policy(4, 21, 1.0);
  const LoopBatchPolicy reference = policy.snapshot();
  GrpoStepOptions options;
  options.group_size = 4;
  options.grpo.kl_coef = 0.0;
  core::Rng rng(7);
  core::Rng copy = rng;
  const auto stats = grpo_step(policy, reference, fx.reward, std::span(fx.prompts),
                               std::span(fx.targets), rng, options);
  ASSERT_TRUE(stats);
  // grpo_step took exactly one draw from rng.
  (void)copy();
  EXPECT_EQ(rng(), copy());
  // Its completions are those of Rng(s).split(i): recompute the mean length from them.
  core::Rng seed_source(7);
  const core::Rng base(seed_source());
  const LoopBatchPolicy fresh(4, 21, 1.0);
  double length = 0;
  for (std::size_t i = 0; i < fx.prompts.size() * 4; ++i) {
    core::Rng stream = base.split(i);
    Completion c;
    fresh.sample(fx.prompts[i / 4], options.temperature, stream, c);
    length += static_cast<double>(c.ids.size());
  }
  EXPECT_EQ(stats->mean_length, length / static_cast<double>(fx.prompts.size() * 4));
}

TEST(GrpoBatch, ContractBreachesGetTheSameErrors) {
  const BatchFixture fx;
  GrpoStepOptions options;
  options.group_size = 3;
  {
    LoopBatchPolicy policy(4, 21, 1.0);
    const LoopBatchPolicy reference = policy.snapshot();
    policy.corrupt_sizes = true;
    core::Rng rng(1);
    EXPECT_THROW((void)grpo_step(policy, reference, fx.reward, std::span(fx.prompts),
                                 std::span(fx.targets), rng, options),
                 core::InvalidArgument);
  }
  {
    LoopBatchPolicy policy(4, 21, 1.0);
    LoopBatchPolicy reference = policy.snapshot();
    reference.nan_logp = true;  // the reference's log-probs (the KL term) hold a NaN
    core::Rng rng(1);
    const auto stats = grpo_step(policy, reference, fx.reward, std::span(fx.prompts),
                                 std::span(fx.targets), rng, options);
    ASSERT_FALSE(stats);
    EXPECT_EQ(stats.error().code, core::Errc::non_finite);
    EXPECT_EQ(policy.logits(), reference.logits()) << "no step was taken";
  }
}

}  // namespace
}  // namespace lrft::rl
