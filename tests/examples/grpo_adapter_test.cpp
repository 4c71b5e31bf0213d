// The example policy behind lrft::rl::Policy: it models the concept, its batched backward
// equals one completion at a time, and the generic GRPO step trains it.
#include "policy/grpo_adapter.hpp"
#include "support/policy_configs.hpp"
#include "support/toy_rewards.hpp"

#include <lrft/rl/concepts/policy.hpp>
#include <lrft/rl/grpo_step.hpp>

#include <gtest/gtest.h>

#include <vector>

namespace {

using lrft::core::Index;
using lrft::core::Rng;
using lrft::core::TokenId;
using lrft::core::TokenIds;
using lrft::testing_support::MatchReward;
using lrft::testing_support::one_block_policy_config;
using namespace lrft::examples::policy;

static_assert(lrft::rl::Policy<GrpoPolicy<float>>);
static_assert(lrft::rl::Policy<GrpoPolicy<double>>);
static_assert(!lrft::rl::Policy<TransformerPolicy<float>>,
              "the bare transformer has no optimizer step");

TEST(GrpoPolicy, SamplesWithLogProbsThatTeacherForcingReproduces) {
  GrpoPolicy<double> policy(TransformerPolicy<double>(one_block_policy_config(), 1));
  const GrpoPolicy<double>::Prompt prompt{{0.3, -0.4}, {2, 3}};
  Rng rng(2);
  lrft::rl::Completion completion;
  policy.sample(prompt, 0.8, rng, completion);
  ASSERT_FALSE(completion.ids.empty());
  std::vector<double> logp(completion.ids.size());
  policy.log_probs(prompt, completion.ids, 0.8, logp);
  for (std::size_t t = 0; t < logp.size(); ++t) EXPECT_NEAR(logp[t], completion.logp[t], 1e-10);
  EXPECT_THROW(policy.log_probs(prompt, completion.ids, 0.8, std::span(logp).first(0)),
               lrft::core::InvalidArgument);
}

TEST(GrpoPolicy, BatchedBackwardEqualsOneCompletionAtATime) {
  const TransformerPolicy<double> model(one_block_policy_config(), 3);
  GrpoPolicy<double>::Options one_by_one;
  one_by_one.backward_batch = 1;
  one_by_one.max_grad_norm = 0;
  GrpoPolicy<double>::Options batched = one_by_one;
  batched.backward_batch = 64;
  GrpoPolicy<double> a(model, one_by_one), b(model, batched);
  const std::vector<GrpoPolicy<double>::Prompt> prompts = {
      {{0.1, 0.2}, {2}}, {{-1.0, 0.5}, {}}, {{0.0, 0.0}, {3, 2}}};
  const std::vector<TokenIds> ids = {{1, 2, 3}, {4, 7}, {0, 0, 0, 5, 7}};
  Rng rng(4);
  for (std::size_t i = 0; i < prompts.size(); ++i) {
    std::vector<double> J(ids[i].size());
    for (double& x : J) x = rng.normal();
    a.backward(prompts[i], ids[i], 0.9, J);
    b.backward(prompts[i], ids[i], 0.9, J);
  }
  a.step();
  b.step();
  EXPECT_GT(a.last_grad_norm(), 0.0);
  EXPECT_NEAR(a.last_grad_norm(), b.last_grad_norm(), 1e-12);
  EXPECT_TRUE(a.model().parameters().isApprox(b.model().parameters(), 1e-12));
  EXPECT_FALSE(a.model().parameters().isApprox(model.parameters(), 1e-6));
  // The snapshot is frozen: stepping the original leaves it unchanged.
  const auto frozen = a.snapshot();
  std::vector<double> J(ids[0].size(), 1.0);
  a.backward(prompts[0], ids[0], 0.9, J);
  a.step();
  EXPECT_FALSE(frozen.model().parameters().isApprox(a.model().parameters(), 1e-9));
}

TEST(GrpoPolicy, TheGenericGrpoStepTrainsItTowardsTheReward) {
  GrpoPolicy<float>::Options options;
  options.adamw.learning_rate = 3e-2;
  options.adamw.weight_decay = 0.0;
  options.min_tokens = 3;  // exactly three tokens: eos is forbidden before 3, and 3 is the most
  options.max_tokens = 3;
  GrpoPolicy<float> policy(TransformerPolicy<float>(one_block_policy_config(), 5), options);
  const auto reference = policy.snapshot();
  const std::vector<GrpoPolicy<float>::Prompt> prompts = {{{1.0f, 0.0f}, {2}}, {{0.0f, 1.0f}, {3}}};
  const std::vector<TokenId> targets = {4, 1};
  lrft::rl::GrpoStepOptions step;
  step.group_size = 8;
  step.temperature = 1.0;
  Rng rng(6);
  double first = 0, last = 0;
  for (int i = 0; i < 40; ++i) {
    auto stats = lrft::rl::grpo_step(policy, reference, MatchReward{}, std::span(prompts),
                                     std::span(targets), rng, step);
    ASSERT_TRUE(stats) << stats.error().message;
    EXPECT_DOUBLE_EQ(stats->mean_length, 3.0);
    if (i == 0) first = stats->mean_reward;
    last = stats->mean_reward;
  }
  EXPECT_LT(first, 0.4);
  EXPECT_GT(last, 0.8);
}

}  // namespace
