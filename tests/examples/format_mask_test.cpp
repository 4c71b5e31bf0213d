// The example policy under a FAST format constraint: constrained sampling from an untrained
// policy always decodes strictly, teacher forcing reproduces the sampled (masked) log-probs, the
// constrained backward pass matches finite differences, greedy evaluation proposals are valid,
// and mismatched constraints or ids are refused.
#include "policy/format_mask.hpp"
#include "policy/grpo_adapter.hpp"
#include "policy/sampler.hpp"
#include "support/chunks.hpp"
#include "support/policy_configs.hpp"
#include "trainer/evaluate.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/format_constraint.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <span>
#include <vector>

namespace {

using lrft::core::ChunkShape;
using lrft::core::Index;
using lrft::core::Rng;
using lrft::core::TokenId;
using lrft::core::TokenIds;
using lrft::tokenizer::FastTokenizer;
using lrft::tokenizer::FormatConstraint;
using namespace lrft::examples::policy;

constexpr ChunkShape kMaskShape{2, 3};

const FastTokenizer& mask_tokenizer() {
  static const FastTokenizer tok = [] {
    const auto chunks = lrft::testing_support::uniform_chunks(
        300, kMaskShape.horizon, kMaskShape.dim, 4, lrft::testing_support::FillOrder::by_row);
    return FastTokenizer::fit(chunks,
                              lrft::tokenizer::FastFitOptions{.vocab_size = 64, .scale = {8.0}});
  }();
  return tok;
}

// The GRPO adapter's shape over the mask tokenizer's vocabulary, with room for 24 tokens.
PolicyConfig mask_config() {
  return lrft::testing_support::one_block_policy_config(
      static_cast<Index>(mask_tokenizer().vocab_size()), 24);
}

FormatConstraintPtr mask_constraint() {
  return std::make_shared<const FormatConstraint>(
      mask_tokenizer(), kMaskShape,
      lrft::tokenizer::FormatConstraintOptions{.eos_id =
                                                   static_cast<TokenId>(mask_config().eos_id())});
}

// The ids before eos decode strictly to the chunk shape.
bool decodes_strictly(const TokenIds& ids, TokenId eos) {
  if (ids.empty() || ids.back() != eos) return false;
  const TokenIds body(ids.begin(), ids.end() - 1);
  return static_cast<bool>(mask_tokenizer().decode(body, kMaskShape));
}

TEST(FormatMask, ConstrainedSamplingFromAnUntrainedPolicyAlwaysDecodes) {
  const TransformerPolicy<float> model(mask_config(), 7);
  const auto eos = static_cast<TokenId>(mask_config().eos_id());
  const std::vector<float> state = {0.1f, -0.2f};
  const std::vector<std::int32_t> words = {2, 3};
  std::vector<Prompt<float>> prompts(64, Prompt<float>{state, words});
  for (const double temperature : {0.0, 0.8, 2.0}) {
    SamplingOptions<float> options;
    options.temperature = temperature;
    Rng rng(5);
    const auto plain = sample(model, std::span<const Prompt<float>>(prompts), options, rng);
    options.constraint = mask_constraint();
    Rng again(5);
    const auto constrained = sample(model, std::span<const Prompt<float>>(prompts), options, again);
    int plain_valid = 0;
    for (std::size_t i = 0; i < prompts.size(); ++i) {
      plain_valid += decodes_strictly(plain[i].ids, eos) ? 1 : 0;
      EXPECT_TRUE(constrained[i].ended);
      EXPECT_TRUE(decodes_strictly(constrained[i].ids, eos))
          << "completion " << i << " at " << temperature;
      for (const float lp : constrained[i].logp) {
        EXPECT_TRUE(std::isfinite(lp));
        EXPECT_LE(lp, 1e-6f);
      }
    }
    if (temperature > 0) {
      EXPECT_LT(plain_valid, 64) << "the untrained policy should fail without the constraint";
    }
  }
}

TEST(FormatMask, TeacherForcedLogProbsEqualTheSampledOnes) {
  GrpoPolicy<double>::Options options;
  options.constraint = mask_constraint();
  options.shards = 2;
  GrpoPolicy<double> constrained(TransformerPolicy<double>(mask_config(), 3), options);
  GrpoPolicy<double> plain(TransformerPolicy<double>(mask_config(), 3));
  const std::vector<GrpoPolicy<double>::Prompt> prompts = {{{0.3, -0.4}, {2, 3}},
                                                           {{-0.5, 0.9}, {1}}};
  const std::size_t group = 6;
  std::vector<Rng> rngs;
  for (std::size_t i = 0; i < prompts.size() * group; ++i) rngs.push_back(Rng(100 + i));
  std::vector<lrft::rl::Completion> completions(rngs.size());
  constrained.sample_batch(prompts, group, 0.9, rngs, completions);
  std::vector<TokenIds> ids;
  std::vector<std::vector<double>> batched, unconstrained;
  for (const auto& c : completions) {
    ids.push_back(c.ids);
    batched.emplace_back(c.ids.size());
    unconstrained.emplace_back(c.ids.size());
  }
  std::vector<std::span<double>> out, out_plain;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    out.emplace_back(batched[i]);
    out_plain.emplace_back(unconstrained[i]);
  }
  constrained.log_probs_batch(prompts, group, ids, 0.9, out);
  plain.log_probs_batch(prompts, group, ids, 0.9, out_plain);
  for (std::size_t i = 0; i < ids.size(); ++i) {
    ASSERT_TRUE(decodes_strictly(ids[i], static_cast<TokenId>(mask_config().eos_id())));
    std::vector<double> single(ids[i].size());
    constrained.log_probs(prompts[i / group], ids[i], 0.9, single);
    for (std::size_t t = 0; t < ids[i].size(); ++t) {
      EXPECT_NEAR(batched[i][t], completions[i].logp[t], 1e-9) << i << ", " << t;
      EXPECT_NEAR(single[t], completions[i].logp[t], 1e-9) << i << ", " << t;
      // Renormalizing over the allowed ids never lowers a probability.
      EXPECT_GE(batched[i][t], unconstrained[i][t] - 1e-12);
    }
    // The eos comes only where it is the one allowed id: probability 1.
    EXPECT_NEAR(batched[i].back(), 0.0, 1e-12);
  }
}

TEST(FormatMask, ConstrainedBackwardMatchesFiniteDifferences) {
  TransformerPolicy<double> model(mask_config(), 11);
  const FormatConstraintPtr constraint = mask_constraint();
  const Index max_tokens = mask_config().max_completion();
  // Completions drawn under the constraint.
  const std::vector<double> state = {0.2, 0.7};
  const std::vector<std::int32_t> words = {3};
  std::vector<Prompt<double>> prompts(3, Prompt<double>{state, words});
  SamplingOptions<double> options;
  options.temperature = 1.0;
  options.constraint = constraint;
  Rng rng(9);
  const auto drawn = sample(model, std::span<const Prompt<double>>(prompts), options, rng);
  std::vector<Sequence<double>> batch;
  Index longest = 0;
  for (std::size_t i = 0; i < drawn.size(); ++i) {
    batch.push_back({prompts[i], drawn[i].ids, {}});
    longest = std::max(longest, static_cast<Index>(drawn[i].ids.size()));
  }
  using Matrix = TransformerPolicy<double>::Matrix;
  Matrix J = Matrix::Zero(static_cast<Index>(batch.size()), longest);
  Rng jr(3);
  for (Index b = 0; b < J.rows(); ++b) {
    for (Index t = 0; t < static_cast<Index>(drawn[static_cast<std::size_t>(b)].ids.size()); ++t) {
      J(b, t) = jr.uniform(-1.0, 1.0);
    }
  }
  const double tau = 0.7;
  const LogitsMask<double> mask = teacher_forced_mask<double>(constraint, max_tokens);
  ShardedTape<double> tapes;
  TransformerPolicy<double>::Vector gradient;
  (void)data_parallel_log_prob_backward<double>(model, batch, tau, J, gradient, tapes, 1, mask);
  const auto objective = [&] {
    const Matrix logp = data_parallel_log_probs<double>(model, batch, tau, tapes, 1, mask);
    return (logp.array() * J.array()).sum();
  };
  const auto& layout = model.layout();
  const Index head = layout.tensors[static_cast<std::size_t>(layout.w_head)].offset;
  const Index embed = layout.tensors[static_cast<std::size_t>(layout.token_embedding)].offset;
  for (const Index p : {head, head + 5, head + 37, embed + 3, embed + 50, Index{17}}) {
    const double h = 1e-5;
    const double saved = model.parameters()(p);
    model.parameters()(p) = saved + h;
    const double up = objective();
    model.parameters()(p) = saved - h;
    const double down = objective();
    model.parameters()(p) = saved;
    EXPECT_NEAR(gradient(p), (up - down) / (2 * h), 1e-6 * std::max(1.0, std::abs(gradient(p))))
        << "parameter " << p;
  }
  // The masked gradient differs from the unconstrained one (the mask is not all-allowing).
  TransformerPolicy<double>::Vector plain;
  (void)data_parallel_log_prob_backward<double>(model, batch, tau, J, plain, tapes, 1);
  EXPECT_GT((plain - gradient).norm(), 1e-8);
}

TEST(FormatMask, GreedyEvaluationProposalsDecodeStrictly) {
  const TransformerPolicy<float> model(mask_config(), 13);
  const auto source = lrft::examples::trainer::greedy_source(model, 0, 1, mask_constraint());
  const std::vector<float> state_a = {0.5f, 0.5f}, state_b = {-1.0f, 0.25f};
  const std::vector<std::int32_t> words = {1, 2};
  std::vector<lrft::examples::trainer::EpisodeView> views = {{nullptr, {state_a, words}, 0},
                                                             {nullptr, {state_b, words}, 1}};
  std::vector<TokenIds> out;
  source(views, out);
  ASSERT_EQ(out.size(), 2u);
  for (const auto& ids : out)
    EXPECT_TRUE(decodes_strictly(ids, static_cast<TokenId>(mask_config().eos_id())));
}

TEST(FormatMask, MismatchedConstraintsAndIdsAreRefused) {
  using lrft::core::InvalidArgument;
  GrpoPolicy<float>::Options wrong_eos;
  wrong_eos.constraint = std::make_shared<const FormatConstraint>(
      mask_tokenizer(), kMaskShape,
      lrft::tokenizer::FormatConstraintOptions{
          .eos_id = static_cast<TokenId>(mask_config().eos_id() + 1)});
  EXPECT_THROW(GrpoPolicy<float>(TransformerPolicy<float>(mask_config(), 1), wrong_eos),
               InvalidArgument);
  GrpoPolicy<float>::Options too_short;
  too_short.constraint = mask_constraint();
  too_short.max_tokens = 1;  // no room for a chunk and its eos
  EXPECT_THROW(GrpoPolicy<float>(TransformerPolicy<float>(mask_config(), 1), too_short),
               InvalidArgument);
  GrpoPolicy<float>::Options options;
  options.constraint = mask_constraint();
  const GrpoPolicy<float> policy(TransformerPolicy<float>(mask_config(), 1), options);
  const GrpoPolicy<float>::Prompt prompt{{0.1f, 0.2f}, {1}};
  const auto eos = static_cast<TokenId>(mask_config().eos_id());
  std::vector<double> logp(2);
  EXPECT_THROW(policy.log_probs(prompt, TokenIds{0, eos}, 1.0, logp),
               InvalidArgument);  // eos too early
}

}  // namespace
