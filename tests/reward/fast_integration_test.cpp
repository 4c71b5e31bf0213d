// The process reward over a real FastTokenizer fitted on random smooth chunks (H = 10, D = 7).
#include "lrft/reward/fast_decoder.hpp"
#include "lrft/reward/process_reward.hpp"

#include "support/smooth_fast_suite.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace lrft::reward {
namespace {

using core::ActionChunk;
using core::TokenIds;
using tokenizer::FastTokenizer;

class FastRewardTest : public testing_support::SmoothFastSuite<21, 150> {};

TEST_F(FastRewardTest, IdenticalIsMaximalAndNoiseLowersTheReward) {
  using Reward = ProcessReward<FastTokenizer>;
  const Reward reward(*tokenizer_);
  Reward::Workspace ws;
  core::Rng rng(3);
  for (int k = 0; k < 10; ++k) {
    const auto& chunk = (*chunks_)[static_cast<std::size_t>(k)];
    const auto ids = *tokenizer_->encode(chunk);
    const auto target = reward.decode_target(ids, {10, 7}, ws);
    ASSERT_TRUE(target);
    const auto same = reward.score(ids, *target, ws);
    EXPECT_TRUE(same.valid);
    EXPECT_DOUBLE_EQ(same.total, 1.1);
    double previous = same.total;
    for (const double sigma : {0.05, 0.2, 0.6}) {
      ActionChunk noisy = chunk;
      for (core::Index i = 0; i < noisy.size(); ++i)
        noisy(i) = std::clamp(noisy(i) + rng.normal(0.0, sigma), -1.0, 1.0);
      const auto b = reward.score(*tokenizer_->encode(noisy), *target, ws);
      ASSERT_TRUE(b.valid);
      EXPECT_GE(b.total, 0.0);
      EXPECT_LE(b.total, 1.1);
      EXPECT_LT(b.ctar, 1.0);
      EXPECT_LT(b.total, previous + 0.05) << "sigma " << sigma;  // more noise, (about) less reward
      previous = b.total;
    }
    EXPECT_LT(previous, 0.9);
    // Dropping the last token breaks the count, as do foreign ids: invalid, reward 0.
    TokenIds cut(ids.begin(), ids.end() - 1);
    const auto invalid = reward.score(cut, *target, ws);
    EXPECT_FALSE(invalid.valid);
    EXPECT_EQ(invalid.total, 0.0);
    TokenIds foreign = ids;
    foreign[0] = static_cast<core::TokenId>(tokenizer_->vocab_size());
    EXPECT_EQ(*reward.score(foreign, *target, ws).error, core::Errc::id_out_of_range);
  }
}

TEST_F(FastRewardTest, NoraVocabularyAndEos) {
  ProcessRewardOptions o;
  o.lm_map = LmMap::offset(151665);
  o.eos_id = 151643;  // Qwen's <|endoftext|>
  const ProcessReward<FastTokenizer> reward(*tokenizer_, o);
  ProcessReward<FastTokenizer>::Workspace ws;
  const auto ids = *tokenizer_->encode((*chunks_)[0]);
  const auto target = reward.decode_target(ids, {10, 7}, ws);
  ASSERT_TRUE(target);
  TokenIds lm;
  for (const auto k : ids) lm.push_back(151665 + k);
  lm.push_back(151643);
  lm.push_back(7);  // after the eos: ignored
  EXPECT_DOUBLE_EQ(reward.score(lm, *target, ws).total, 1.1);
}

TEST_F(FastRewardTest, BatchOnAllCoresEqualsOneByOne) {
  using Reward = ProcessReward<FastTokenizer, float>;
  const Reward reward(*tokenizer_);
  std::vector<TokenIds> target_ids;
  std::vector<TokenIds> completions;
  for (int b = 0; b < 6; ++b) {
    target_ids.push_back(*tokenizer_->encode((*chunks_)[static_cast<std::size_t>(b)]));
    for (int g = 0; g < 4; ++g)
      completions.push_back(*tokenizer_->encode((*chunks_)[static_cast<std::size_t>(b + g)]));
  }
  const auto targets = reward.decode_targets(target_ids, {10, 7});
  std::vector<RewardBreakdown<float>> out(completions.size());
  reward.score_batch(targets, completions, out);
  Reward::Workspace ws;
  for (std::size_t i = 0; i < completions.size(); ++i) {
    EXPECT_EQ(out[i].total, reward.score(completions[i], targets[i / 4], ws).total);
  }
  EXPECT_FLOAT_EQ(out[0].total, 1.1F);
}

}  // namespace
}  // namespace lrft::reward
