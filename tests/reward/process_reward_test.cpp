#include "lrft/reward/process_reward.hpp"
#include "lrft/reward/concepts/chunk_decoder.hpp"
#include "lrft/reward/ctar.hpp"
#include "lrft/reward/format_check.hpp"
#include "lrft/reward/qacr.hpp"
#include "support/tiny_decoder.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

namespace lrft::reward {
namespace {

using core::ActionChunk;
using core::ChunkShape;
using core::Errc;
using core::TokenIds;

using testing_support::TinyDecoder;
static_assert(ChunkDecoder<TinyDecoder>);

TEST(Qacr, HandComputed) {
  const TokenIds pred = {1, 2, 3}, target = {1, 5, 3, 4};
  EXPECT_DOUBLE_EQ(qacr(pred, target), 2.0 / 4.0);  // positions 0 and 2 match, max(U, V) = 4
  EXPECT_DOUBLE_EQ(qacr(target, pred), 2.0 / 4.0);
  EXPECT_DOUBLE_EQ(qacr(target, target), 1.0);
  EXPECT_FLOAT_EQ(qacr<float>(pred, target), 0.5F);
  EXPECT_DOUBLE_EQ(qacr(TokenIds{}, TokenIds{}), 0.0);
}

TEST(Ctar, HandComputed) {
  ActionChunk pred(2, 3), target(2, 3);
  pred << 0, 0, 1,  //
      0.2, 0.4, -1;
  target << 0, 0, 1,  //
      0, 0, 1;
  // t = 0: d = 0, gripper agrees -> 0.8 * 1 + 0.2 * 1 = 1.
  // t = 1: d = (0.2 + 0.4) / 2 = 0.3, gripper -1 vs 1 disagrees -> 0.8 * exp(-5 * 0.3) + 0.
  const double expected = (1.0 + 0.8 * std::exp(-1.5)) / 2.0;
  EXPECT_NEAR(ctar(pred, target, CtarDims{}, CtarParams{}), expected, 1e-12);
  EXPECT_NEAR(ctar<float>(pred, target, CtarDims{}, CtarParams{}), expected, 1e-6);
  // A threshold of 0.5 with gripper values 1 and -1: still different states; with -2 both "open".
  EXPECT_NEAR(ctar(pred, target, CtarDims{}, CtarParams{5.0, 0.8, -2.0}),
              (1.0 + 0.8 * std::exp(-1.5) + 0.2) / 2.0, 1e-12);
  // Explicit dims: pose {1} only, no gripper dims (vacuous agreement).
  const std::vector<core::Index> pose = {1};
  CtarDims dims;
  dims.default_pose = false;
  dims.pose = pose;
  dims.default_gripper = false;
  // t = 1: d = 0.4 -> 0.8 exp(-2) + 0.2.
  EXPECT_NEAR(ctar(pred, target, dims, CtarParams{}), (1.0 + 0.8 * std::exp(-2.0) + 0.2) / 2.0,
              1e-12);
  EXPECT_THROW((void)ctar(pred, ActionChunk(3, 3), CtarDims{}, CtarParams{}),
               core::InvalidArgument);
}

TEST(Ctar, SeveralGripperDimsMustAllAgree) {
  ActionChunk pred(1, 3), target(1, 3);
  pred << 0.0, 1.0, 1.0;
  target << 0.0, 1.0, -1.0;
  const std::vector<core::Index> pose = {0}, grippers = {1, 2};
  CtarDims dims{pose, grippers, false, false};
  // pose distance 0 -> 0.8; grippers agree on dim 1 but not dim 2 -> 0.
  EXPECT_NEAR(ctar(pred, target, dims, CtarParams{}), 0.8, 1e-12);
  pred(0, 2) = -0.5;
  EXPECT_NEAR(ctar(pred, target, dims, CtarParams{}), 1.0, 1e-12);
}

TEST(LmMap, PlacementsAndBounds) {
  TokenIds out;
  // NORA: <robot_action_k> = 151665 + k.
  const auto nora = LmMap::offset(151665);
  EXPECT_EQ(nora.to_action(151665 + 7, 2048), 7);
  EXPECT_EQ(nora.to_action(151664, 2048), -1);
  EXPECT_EQ(nora.to_action(151665 + 2048, 2048), -1);
  EXPECT_EQ(nora.to_lm(7), 151672);
  // pi0-FAST on PaliGemma (vocab 257152): k = 257152 - 1 - 128 - id.
  const auto pi0 = LmMap::from_end(257152, 128);
  EXPECT_EQ(pi0.to_action(257023, 2048), 0);
  EXPECT_EQ(pi0.to_action(257023 - 5, 2048), 5);
  EXPECT_EQ(pi0.to_action(257024, 2048), -1);  // one of the 128 skipped ids
  EXPECT_EQ(pi0.to_lm(5), 257018);
  const auto table = LmMap::table({40, 10, 30});
  EXPECT_EQ(table.to_action(10, 3), 1);
  EXPECT_EQ(table.to_action(30, 3), 2);
  EXPECT_EQ(table.to_action(20, 3), -1);
  EXPECT_EQ(table.to_action(40, 1), 0);
  EXPECT_EQ(table.to_action(30, 2), -1);  // action token 2 is outside a vocabulary of 2
  EXPECT_THROW((void)LmMap::table({1, 1}), core::InvalidArgument);
  EXPECT_THROW((void)LmMap::offset(-1), core::InvalidArgument);
  EXPECT_THROW((void)LmMap::from_end(100, 100), core::InvalidArgument);

  const TokenIds completion = {151665 + 3, 151665 + 4, 99, 151665};
  ASSERT_TRUE(to_action_ids(completion, nora, 99, 2048, out));
  EXPECT_EQ(out, (TokenIds{3, 4}));  // the eos 99 ends the completion
  const auto bad = to_action_ids(completion, nora, std::nullopt, 2048, out);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, Errc::id_out_of_range);
  EXPECT_NE(bad.error().message.find("completion[2] = 99"), std::string::npos)
      << bad.error().message;
  const TokenIds only_eos = {99, 151665};
  const auto empty = to_action_ids(only_eos, nora, 99, 2048, out);
  ASSERT_FALSE(empty);
  EXPECT_EQ(empty.error().code, Errc::empty_input);
}

class ProcessRewardTest : public ::testing::Test {
 protected:
  TinyDecoder decoder;
  // Target 2 x 3: ids 10, 10, 20 / 10, 10, 20 -> rows (0, 0, 1), (0, 0, 1).
  const TokenIds target_ids = {10, 10, 20, 10, 10, 20};
  const ChunkShape shape{2, 3};
};

TEST_F(ProcessRewardTest, HandComputedTotal) {
  const ProcessReward<TinyDecoder> reward(decoder);
  ProcessReward<TinyDecoder>::Workspace ws;
  const auto target = reward.decode_target(target_ids, shape, ws);
  ASSERT_TRUE(target);
  // Completion rows (0, 0, 1), (0.2, 0.4, -1): ids 10 10 20 12 14 0.
  const TokenIds completion = {10, 10, 20, 12, 14, 0};
  const auto b = reward.score(completion, *target, ws);
  ASSERT_TRUE(b.valid);
  EXPECT_FALSE(b.error.has_value());
  EXPECT_EQ(b.fcr, 1.0);
  EXPECT_DOUBLE_EQ(b.qacr, 3.0 / 6.0);  // the first three ids match
  const double ctar_expected = (1.0 + 0.8 * std::exp(-1.5)) / 2.0;
  EXPECT_NEAR(b.ctar, ctar_expected, 1e-12);
  EXPECT_NEAR(b.total, 0.7 * 0.5 + 0.3 * ctar_expected + 0.1 * 1.0, 1e-12);
  // The identical completion scores the maximum, 1 + lambda.
  const auto same = reward.score(target_ids, *target, ws);
  EXPECT_DOUBLE_EQ(same.total, 1.1);
}

TEST_F(ProcessRewardTest, InvalidCompletionsScoreZero) {
  ProcessRewardOptions o;
  o.eos_id = 21;
  const ProcessReward<TinyDecoder> reward(decoder, o);
  ProcessReward<TinyDecoder>::Workspace ws;
  const auto target = reward.decode_target(target_ids, shape, ws);
  ASSERT_TRUE(target);
  struct Case {
    TokenIds ids;
    Errc code;
  };
  const std::vector<Case> cases = {{{10, 10, 20, 10, 10}, Errc::wrong_count},
                                   {{10, 10, 20, 10, 10, 20, 10}, Errc::wrong_count},
                                   {{10, 10, 20, 10, 10, 25}, Errc::id_out_of_range},
                                   {{10, -3, 20, 10, 10, 20}, Errc::id_out_of_range},
                                   {{}, Errc::empty_input},
                                   {{21, 10, 10, 20, 10, 10, 20}, Errc::empty_input}};
  for (const auto& c : cases) {
    const auto b = reward.score(c.ids, *target, ws);
    EXPECT_FALSE(b.valid);
    ASSERT_TRUE(b.error.has_value());
    EXPECT_EQ(*b.error, c.code);
    EXPECT_EQ(b.total, 0.0);
    EXPECT_EQ(b.qacr, 0.0);
    EXPECT_EQ(b.ctar, 0.0);
    EXPECT_EQ(b.fcr, 0.0);
  }
  // Ids after the eos are ignored: a valid chunk followed by eos and garbage.
  const TokenIds with_tail = {10, 10, 20, 10, 10, 20, 21, 99, 99};
  EXPECT_DOUBLE_EQ(reward.score(with_tail, *target, ws).total, 1.1);
}

TEST_F(ProcessRewardTest, LanguageModelIds) {
  ProcessRewardOptions o;
  o.lm_map = LmMap::offset(151665);
  const ProcessReward<TinyDecoder> reward(decoder, o);
  ProcessReward<TinyDecoder>::Workspace ws;
  const auto target = reward.decode_target(target_ids, shape, ws);  // targets are action ids
  ASSERT_TRUE(target);
  TokenIds lm;
  for (const auto k : target_ids) lm.push_back(151665 + k);
  EXPECT_DOUBLE_EQ(reward.score(lm, *target, ws).total, 1.1);
  EXPECT_EQ(*reward.score(target_ids, *target, ws).error,
            Errc::id_out_of_range);  // raw ids are not LM ids
}

TEST_F(ProcessRewardTest, FloatScalar) {
  const ProcessReward<TinyDecoder, float> reward(decoder);
  ProcessReward<TinyDecoder, float>::Workspace ws;
  const auto target = reward.decode_target(target_ids, shape, ws);
  ASSERT_TRUE(target);
  const TokenIds completion = {10, 10, 20, 12, 14, 0};
  const float expected =
      0.7F * 0.5F + 0.3F * static_cast<float>((1.0 + 0.8 * std::exp(-1.5)) / 2.0) + 0.1F;
  EXPECT_NEAR(reward.score(completion, *target, ws).total, expected, 1e-6F);
}

TEST_F(ProcessRewardTest, BatchEqualsOneByOne) {
  const ProcessReward<TinyDecoder> reward(decoder);
  const std::vector<TokenIds> targets_ids = {
      target_ids, {0, 5, 10, 15, 20, 10}, {20, 20, 0, 0, 10, 3}};
  const auto targets = reward.decode_targets(targets_ids, shape, 2);
  ASSERT_EQ(targets.size(), 3U);
  std::vector<TokenIds> completions;
  for (int b = 0; b < 3; ++b) {
    for (int g = 0; g < 4; ++g) {
      TokenIds c = targets_ids[static_cast<std::size_t>(b)];
      c[static_cast<std::size_t>(g)] = (c[static_cast<std::size_t>(g)] + 3 * g) % 21;
      if (g == 3) c.pop_back();  // invalid
      completions.push_back(c);
    }
  }
  std::vector<RewardBreakdown<double>> out(completions.size());
  reward.score_batch(targets, completions, out, 2);
  ProcessReward<TinyDecoder>::Workspace ws;
  for (std::size_t i = 0; i < completions.size(); ++i) {
    const auto one = reward.score(completions[i], targets[i / 4], ws);
    EXPECT_EQ(out[i].total, one.total) << i;
    EXPECT_EQ(out[i].valid, one.valid) << i;
  }
  EXPECT_FALSE(out[3].valid);
  EXPECT_DOUBLE_EQ(out[0].total, 1.1);  // g = 0 leaves the target unchanged
  std::vector<RewardBreakdown<double>> group(4);
  reward.score_group(targets[1], std::span(completions).subspan(4, 4), group);
  for (std::size_t g = 0; g < 4; ++g) EXPECT_EQ(group[g].total, out[4 + g].total);

  // Bad input: groups of mismatched sizes, wrong output sizes, empty batches, bad targets.
  std::vector<RewardBreakdown<double>> eleven(11);
  EXPECT_THROW(reward.score_batch(targets, std::span(completions).first(11), eleven),
               core::InvalidArgument);
  EXPECT_THROW(reward.score_batch(targets, completions, eleven), core::InvalidArgument);
  EXPECT_THROW(reward.score_batch({}, completions, out), core::InvalidArgument);
  EXPECT_THROW(reward.score_group(targets[0], completions, eleven), core::InvalidArgument);
  const std::vector<TokenIds> bad_targets = {target_ids, {1, 2}};
  try {
    (void)reward.decode_targets(bad_targets, shape);
    ADD_FAILURE();
  } catch (const core::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("prompt 1"), std::string::npos) << e.what();
  }
}

TEST(ProcessRewardOptions, ValidationAndJson) {
  TinyDecoder decoder;
  auto expect_invalid = [&](auto edit) {
    ProcessRewardOptions o;
    edit(o);
    EXPECT_THROW(ProcessReward<TinyDecoder>(decoder, o), core::InvalidArgument);
  };
  expect_invalid([](ProcessRewardOptions& o) { o.omega = 1.5; });
  expect_invalid([](ProcessRewardOptions& o) { o.omega = -0.1; });
  expect_invalid([](ProcessRewardOptions& o) { o.beta = -0.1; });
  expect_invalid([](ProcessRewardOptions& o) { o.beta = 1.01; });
  expect_invalid([](ProcessRewardOptions& o) { o.alpha = -1.0; });
  expect_invalid([](ProcessRewardOptions& o) { o.alpha = std::nan(""); });
  expect_invalid([](ProcessRewardOptions& o) { o.pose_dims = std::vector<core::Index>{0, 0}; });
  expect_invalid([](ProcessRewardOptions& o) {
    o.pose_dims = std::vector<core::Index>{0, 1};
    o.gripper_dims = std::vector<core::Index>{1};
  });
  ProcessRewardOptions wide;
  wide.pose_dims = std::vector<core::Index>{0, 5};
  const ProcessReward<TinyDecoder> reward(decoder, wide);
  ProcessReward<TinyDecoder>::Workspace ws;
  const TokenIds ids = {10, 10, 10};
  EXPECT_THROW((void)reward.decode_target(ids, ChunkShape{1, 3}, ws), core::InvalidArgument);

  const auto defaults = process_reward_options_from_json(nlohmann::json::object(), "reward.json");
  EXPECT_EQ(to_json(defaults), to_json(ProcessRewardOptions{}));
  EXPECT_EQ(defaults.alpha, 5.0);
  EXPECT_EQ(defaults.beta, 0.8);
  EXPECT_EQ(defaults.omega, 0.7);
  EXPECT_EQ(defaults.lambda, 0.1);
  for (
      const char* text :
      {R"({"alpha": 2, "beta": 0.5, "omega": 0.6, "lambda": 0.2, "pose_dims": [0, 1, 2], "gripper_dims": [6],
            "gripper_threshold": 0.5, "lm_map": {"offset": 151665}, "eos_id": 151643, "strict_utf8": false})",
       R"({"lm_map": {"from_end": 257152, "skip": 128}})", R"({"lm_map": {"table": [5, 9, 7]}})"}) {
    const auto j = nlohmann::json::parse(text);
    const auto o = process_reward_options_from_json(j, "reward.json");
    const auto again = process_reward_options_from_json(to_json(o), "reward.json");
    EXPECT_EQ(to_json(again), to_json(o)) << text;
    for (const auto& [key, value] : j.items()) EXPECT_EQ(to_json(o)[key], value) << key;
  }
  for (const auto& [text, field] : std::vector<std::pair<const char*, const char*>>{
           {R"({"gamma": 1})", "gamma"},
           {R"({"omega": 2})", "omega"},
           {R"({"alpha": "five"})", "alpha"},
           {R"({"lm_map": {"offset": 1, "extra": 2}})", "lm_map.extra"},
           {R"({"lm_map": {"shift": 3}})", "lm_map"},
           {R"({"lm_map": {"table": [1, 1]}})", "lm_map"},
           {R"({"pose_dims": [0, -1]})", "pose_dims"}}) {
    try {
      (void)process_reward_options_from_json(nlohmann::json::parse(text), "reward.json");
      ADD_FAILURE() << text;
    } catch (const core::FileError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("reward.json"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace lrft::reward
