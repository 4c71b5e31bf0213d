// GrpoPolicy as an rl::BatchPolicy: its batched sampling and log-probs equal the single calls
// (same ids from the same streams, log-probs to rounding) for every shard count and chunk size,
// bad sizes are refused, and grpo_step takes the same step on the batched and the single path.
#include "policy/grpo_adapter.hpp"
#include "support/policy_configs.hpp"
#include "support/single_call_view.hpp"
#include "support/toy_rewards.hpp"

#include <lrft/rl/concepts/policy.hpp>
#include <lrft/rl/grpo_step.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

namespace {

using lrft::core::Index;
using lrft::core::InvalidArgument;
using lrft::core::Rng;
using lrft::core::TokenId;
using lrft::core::TokenIds;
using lrft::rl::Completion;
using lrft::testing_support::batch_policy_config;
using lrft::testing_support::BelowReward;
using namespace lrft::examples::policy;

static_assert(lrft::rl::BatchPolicy<GrpoPolicy<float>>);
static_assert(lrft::rl::BatchPolicy<GrpoPolicy<double>>);

// A policy with every parameter drawn at random (gains near 1) and a raised eos logit, so that
// its distributions are far from uniform and completions end at many lengths.
template <typename Scalar>
TransformerPolicy<Scalar> scrambled_policy(std::uint64_t seed) {
  TransformerPolicy<Scalar> policy(batch_policy_config(), seed);
  Rng rng(seed + 100);
  for (const TensorInfo& t : policy.layout().tensors) {
    const bool gain = t.name.find("gain") != std::string::npos;
    for (Index i = 0; i < t.size(); ++i) {
      policy.parameters()(t.offset + i) =
          static_cast<Scalar>((gain ? 1.0 : 0.0) + rng.normal(0.0, 0.5));
    }
  }
  const TensorInfo& bias =
      policy.layout().tensors[static_cast<std::size_t>(policy.layout().b_head)];
  policy.parameters()(bias.offset + policy.config().eos_id()) += Scalar(2);  // eos often enough
  return policy;
}

template <typename Scalar>
std::vector<typename GrpoPolicy<Scalar>::Prompt> batch_test_prompts() {
  return {{{Scalar(0.3), Scalar(-0.4), Scalar(1.0)}, {2, 3}},
          {{Scalar(-1.0), Scalar(0.5), Scalar(0.0)}, {}},
          {{Scalar(0.0), Scalar(0.0), Scalar(-0.7)}, {4}}};
}

std::vector<Rng> streams_of(std::uint64_t seed, std::size_t n) {
  std::vector<Rng> out;
  const Rng base(seed);
  for (std::size_t i = 0; i < n; ++i) out.push_back(base.split(i));
  return out;
}

TEST(GrpoPolicyBatch, SampleBatchDrawsWhatSampleDrawsFromTheSameStreams) {
  const auto prompts = batch_test_prompts<double>();
  const std::size_t group = 4, n = prompts.size() * group;
  GrpoPolicy<double>::Options options;
  options.shards = 1;
  std::vector<Completion> single(n);
  {
    const GrpoPolicy<double> policy(scrambled_policy<double>(3), options);
    auto streams = streams_of(11, n);
    for (std::size_t i = 0; i < n; ++i)
      policy.sample(prompts[i / group], 0.9, streams[i], single[i]);
  }
  std::size_t shortest = 1000, longest = 0;
  for (const Completion& c : single) {
    shortest = std::min(shortest, c.ids.size());
    longest = std::max(longest, c.ids.size());
  }
  EXPECT_LT(shortest, longest) << "completions of several lengths";
  for (int shards : {1, 2, 3, 5}) {
    options.shards = shards;
    const GrpoPolicy<double> policy(scrambled_policy<double>(3), options);
    auto streams = streams_of(11, n);
    std::vector<Completion> batched(n);
    policy.sample_batch(std::span(prompts), group, 0.9, std::span(streams), std::span(batched));
    for (std::size_t i = 0; i < n; ++i) {
      ASSERT_EQ(batched[i].ids, single[i].ids) << "completion " << i << ", " << shards << " shards";
      ASSERT_EQ(batched[i].logp.size(), single[i].logp.size());
      for (std::size_t t = 0; t < single[i].logp.size(); ++t) {
        EXPECT_NEAR(batched[i].logp[t], single[i].logp[t], 1e-10)
            << "completion " << i << ", token " << t;
      }
    }
  }
}

TEST(GrpoPolicyBatch, LogProbsBatchEqualsLogProbsForEveryChunkAndShardCount) {
  const auto prompts = batch_test_prompts<double>();
  const std::size_t group = 3, n = prompts.size() * group;
  Rng rng(5);
  std::vector<TokenIds> ids(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t len = i == 4 ? 0 : 1 + rng.below(8);  // completion 4 is empty
    for (std::size_t t = 0; t < len; ++t) ids[i].push_back(static_cast<TokenId>(rng.below(10)));
  }
  const GrpoPolicy<double> reference_policy(scrambled_policy<double>(8));
  std::vector<std::vector<double>> want(n);
  for (std::size_t i = 0; i < n; ++i) {
    want[i].resize(ids[i].size());
    reference_policy.log_probs(prompts[i / group], ids[i], 0.7, want[i]);
  }
  for (Index chunk : {1, 2, 4, 64}) {
    for (int shards : {1, 2, 3}) {
      GrpoPolicy<double>::Options options;
      options.backward_batch = chunk;
      options.shards = shards;
      const GrpoPolicy<double> policy(scrambled_policy<double>(8), options);
      std::vector<std::vector<double>> got(n);
      std::vector<std::span<double>> out(n);
      for (std::size_t i = 0; i < n; ++i) {
        got[i].assign(ids[i].size(), 99.0);
        out[i] = got[i];
      }
      policy.log_probs_batch(std::span(prompts), group, std::span<const TokenIds>(ids), 0.7,
                             std::span<const std::span<double>>(out));
      for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t t = 0; t < ids[i].size(); ++t) {
          EXPECT_NEAR(got[i][t], want[i][t], 1e-10)
              << "chunk " << chunk << ", shards " << shards << ", " << i;
          EXPECT_LT(got[i][t], 0.0);
        }
      }
    }
  }
}

// Runs log_probs_batch over `forward_ids` (unless empty), then backward over `ids` with fixed
// gradients and one step; returns the parameters.
Eigen::VectorXd step_after_forward(GrpoPolicy<double>& policy,
                                   const std::vector<TokenIds>& forward_ids,
                                   const std::vector<TokenIds>& ids,
                                   bool nudge_parameters = false) {
  const auto prompts = batch_test_prompts<double>();
  const std::size_t group = ids.size() / prompts.size();
  if (!forward_ids.empty()) {
    std::vector<std::vector<double>> storage(forward_ids.size());
    std::vector<std::span<double>> out;
    for (std::size_t i = 0; i < forward_ids.size(); ++i) {
      storage[i].resize(forward_ids[i].size());
      out.emplace_back(storage[i]);
    }
    policy.log_probs_batch(std::span(prompts), group, std::span<const TokenIds>(forward_ids), 0.8,
                           std::span<const std::span<double>>(out));
  }
  if (nudge_parameters) policy.model().parameters()(3) += 0.25;
  Rng rng(17);
  for (std::size_t i = 0; i < ids.size(); ++i) {
    std::vector<double> J(ids[i].size());
    for (double& x : J) x = rng.normal();
    policy.backward(prompts[i / group], ids[i], 0.8, J);
  }
  policy.step();
  return policy.model().parameters();
}

TEST(GrpoPolicyBatch, StepThroughTheLastBatchedPassGivesTheSameBitsAsRecomputingIt) {
  const std::vector<TokenIds> ids = {{1, 2, 3}, {4}, {0, 0, 5, 9}, {}, {8, 8}, {2, 6, 1}};
  std::vector<TokenIds> other = ids;
  other[4] = {8, 7};
  GrpoPolicy<double>::Options options;
  options.shards = 2;
  options.max_grad_norm = 0;
  const auto model = scrambled_policy<double>(6);
  GrpoPolicy<double> recomputed(model, options), reused(model, options), stale(model, options);
  const Eigen::VectorXd want = step_after_forward(recomputed, {}, ids);
  EXPECT_FALSE(want.isApprox(model.parameters(), 1e-6));
  EXPECT_EQ(step_after_forward(reused, ids, ids), want);
  // A pass over other completions, or parameters changed since, is not reused.
  EXPECT_EQ(step_after_forward(stale, other, ids), want);
  GrpoPolicy<double> nudged_a(model, options), nudged_b(model, options);
  nudged_b.model().parameters()(3) += 0.25;
  EXPECT_EQ(step_after_forward(nudged_a, ids, ids, true), step_after_forward(nudged_b, {}, ids));
  // One chunk too small for the pass: recomputed in chunks, as without the pass.
  options.backward_batch = 2;
  GrpoPolicy<double> chunked_a(model, options), chunked_b(model, options);
  EXPECT_EQ(step_after_forward(chunked_a, ids, ids), step_after_forward(chunked_b, {}, ids));
}

TEST(GrpoPolicyBatch, RefusesSizesThatDisagree) {
  const auto prompts = batch_test_prompts<float>();
  const GrpoPolicy<float> policy(scrambled_policy<float>(2));
  auto streams = streams_of(1, 6);
  std::vector<Completion> out(6);
  EXPECT_THROW(policy.sample_batch(std::span(prompts), 0, 0.8, std::span(streams).first(0),
                                   std::span(out).first(0)),
               InvalidArgument);
  EXPECT_THROW(
      policy.sample_batch(std::span(prompts), 2, 0.8, std::span(streams).first(5), std::span(out)),
      InvalidArgument);
  EXPECT_THROW(
      policy.sample_batch(std::span(prompts), 2, 0.8, std::span(streams), std::span(out).first(5)),
      InvalidArgument);
  const std::vector<TokenIds> ids(6, TokenIds{1, 2});
  std::vector<std::vector<double>> storage(6, std::vector<double>(2));
  std::vector<std::span<double>> logp(storage.begin(), storage.end());
  EXPECT_THROW(policy.log_probs_batch(std::span(prompts), 2, std::span(ids).first(5), 0.8,
                                      std::span<const std::span<double>>(logp)),
               InvalidArgument);
  logp[3] = logp[3].first(1);
  EXPECT_THROW(policy.log_probs_batch(std::span(prompts), 2, std::span(ids), 0.8,
                                      std::span<const std::span<double>>(logp)),
               InvalidArgument);
  logp[3] = storage[3];
  EXPECT_THROW(policy.log_probs_batch(std::span(prompts), 0, std::span(ids).first(0), 0.8,
                                      std::span<const std::span<double>>(logp).first(0)),
               InvalidArgument);
  const std::vector<TokenIds> out_of_range(6, TokenIds{1, 77});
  EXPECT_THROW(policy.log_probs_batch(std::span(prompts), 2, std::span(out_of_range), 0.8,
                                      std::span<const std::span<double>>(logp)),
               InvalidArgument);
}

// The same GrpoPolicy seen as a plain Policy: grpo_step samples and scores one completion at a
// time through it.
using SingleCall = lrft::testing_support::SingleCallView<GrpoPolicy<double>>;
static_assert(lrft::rl::Policy<SingleCall> && !lrft::rl::BatchPolicy<SingleCall>);

TEST(GrpoPolicyBatch, GrpoStepTakesTheSameStepOnTheBatchedAndTheSinglePath) {
  GrpoPolicy<double>::Options options;
  options.adamw.learning_rate = 1e-2;
  options.shards = 2;
  GrpoPolicy<double> batched(scrambled_policy<double>(4), options);
  SingleCall single(GrpoPolicy<double>(scrambled_policy<double>(4), options));
  const GrpoPolicy<double> batched_ref = batched.snapshot();
  const SingleCall single_ref = single.snapshot();
  const auto prompts = batch_test_prompts<double>();
  const std::vector<TokenId> targets = {3, 5, 7};
  lrft::rl::GrpoStepOptions step;
  step.group_size = 4;
  step.num_iterations = 2;
  step.grpo.kl_coef = 0.02;
  Rng rng_a(21), rng_b(21);
  for (int s = 0; s < 4; ++s) {
    const auto a = lrft::rl::grpo_step(batched, batched_ref, BelowReward{}, std::span(prompts),
                                       std::span(targets), rng_a, step);
    const auto b = lrft::rl::grpo_step(single, single_ref, BelowReward{}, std::span(prompts),
                                       std::span(targets), rng_b, step);
    ASSERT_TRUE(a) << a.error().message;
    ASSERT_TRUE(b) << b.error().message;
    // The same completions (hence rewards and lengths), the same losses to rounding.
    EXPECT_EQ(a->mean_reward, b->mean_reward) << "step " << s;
    EXPECT_EQ(a->mean_length, b->mean_length) << "step " << s;
    EXPECT_NEAR(a->loss, b->loss, 1e-9);
    EXPECT_NEAR(a->kl, b->kl, 1e-9);
    EXPECT_NEAR(a->clip_fraction, b->clip_fraction, 1e-12);
    EXPECT_TRUE(batched.model().parameters().isApprox(single.inner().model().parameters(), 1e-9))
        << "step " << s;
  }
  EXPECT_FALSE(batched.model().parameters().isApprox(batched_ref.model().parameters(), 1e-6));
}

}  // namespace
