// The process reward's decode modes over a real FastTokenizer, in a translation unit that
// includes process_reward.hpp and fast.hpp but not fast_decoder.hpp (as the reference trainer
// does): the options must reach the decoder whichever headers a program includes. Built
// outside the unity batches (tests/CMakeLists.txt), so no other test file's includes help it.
#include "lrft/reward/format_statistics.hpp"
#include "lrft/reward/process_reward.hpp"

#include "support/smooth_fast_suite.hpp"
#include "support/tiny_decoder.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

namespace lrft::reward {
namespace {

using core::ActionChunk;
using core::TokenIds;
using tokenizer::FastTokenizer;
using Reward = ProcessReward<FastTokenizer>;

constexpr core::ChunkShape kShape{10, 7};

class RewardDecodeTest : public testing_support::SmoothFastSuite<77, 120> {
 protected:
  static ProcessRewardOptions with_decode(RewardDecode decode) {
    ProcessRewardOptions o;
    o.decode = decode;
    return o;
  }
};

// The completion of `ids` spelled one token per coefficient (the single-character tokens of the
// byte-level alphabet), so that dropping one token drops exactly one coefficient.
TokenIds one_token_per_coefficient(const FastTokenizer& tokenizer, const TokenIds& ids) {
  const auto bytes = tokenizer.bpe().decode(ids);
  EXPECT_TRUE(bytes);
  TokenIds out;
  const std::string& text = *bytes;
  for (std::size_t i = 0; i < text.size();) {
    const auto lead = static_cast<unsigned char>(text[i]);
    const std::size_t length = lead < 0x80 ? 1 : lead < 0xE0 ? 2 : lead < 0xF0 ? 3 : 4;
    char32_t cp = length == 1 ? lead : lead & (0x3F >> (length - 1));
    for (std::size_t k = 1; k < length; ++k)
      cp = (cp << 6) | (static_cast<unsigned char>(text[i + k]) & 0x3F);
    const auto token = tokenizer.bpe().character_token(cp);
    EXPECT_TRUE(token.has_value());
    out.push_back(token.value_or(0));
    i += length;
  }
  return out;
}

TEST_F(RewardDecodeTest, OneCoefficientShortScoresZeroStrictlyAndCtarRelaxed) {
  const Reward strict(*tokenizer_, with_decode(RewardDecode::strict));
  const Reward relaxed(*tokenizer_, with_decode(RewardDecode::pad_or_truncate));
  Reward::Workspace ws;
  for (std::size_t k = 0; k < 30; ++k) {
    const auto& chunk = (*chunks_)[k];
    const TokenIds ids = *tokenizer_->encode(chunk);
    const auto target = strict.make_target(ids, chunk);
    TokenIds cut = one_token_per_coefficient(*tokenizer_, ids);
    ASSERT_EQ(static_cast<core::Index>(cut.size()), kShape.size());
    cut.pop_back();
    const auto s = strict.score(cut, target, ws);
    EXPECT_EQ(s.coefficients, kShape.size() - 1);
    EXPECT_FALSE(s.valid);
    EXPECT_EQ(s.error, core::Errc::wrong_count);
    EXPECT_EQ(s.fcr, 0.0);
    EXPECT_EQ(s.qacr, 0.0);
    EXPECT_EQ(s.ctar, 0.0);
    EXPECT_EQ(s.total, 0.0);

    const auto r = relaxed.score(cut, target, ws);
    EXPECT_FALSE(r.valid);
    EXPECT_EQ(r.error, core::Errc::wrong_count);
    EXPECT_EQ(r.coefficients, kShape.size() - 1);
    EXPECT_EQ(r.fcr, 0.0);
    EXPECT_GT(r.ctar, 0.5) << "chunk "
                           << k;  // 69 of 70 coefficients right: the decoded chunk is close
    // The repaired chunk is the padded decode, as the policy would execute it.
    const auto padded =
        tokenizer_->decode(cut, kShape, {.mode = tokenizer::DecodeMode::pad_or_truncate});
    ASSERT_TRUE(padded);
    const double expected_ctar =
        ctar<double>(*padded, chunk, CtarDims{}, CtarParams{5.0, 0.8, 0.0});
    EXPECT_DOUBLE_EQ(r.ctar, expected_ctar);
    EXPECT_DOUBLE_EQ(r.qacr, qacr<double>(cut, ids));
    EXPECT_DOUBLE_EQ(r.total, 0.7 * r.qacr + 0.3 * r.ctar);
  }
}

TEST_F(RewardDecodeTest, ExtraCoefficientsAreCutUnderPadOrTruncate) {
  const Reward relaxed(*tokenizer_, with_decode(RewardDecode::pad_or_truncate));
  Reward::Workspace ws;
  const auto& chunk = chunks_->front();
  const TokenIds ids = *tokenizer_->encode(chunk);
  const auto target = relaxed.make_target(ids, chunk);
  TokenIds longer = ids;
  longer.insert(longer.end(), ids.begin(), ids.begin() + 2);
  const auto r = relaxed.score(longer, target, ws);
  EXPECT_FALSE(r.valid);
  EXPECT_EQ(r.fcr, 0.0);
  EXPECT_GT(r.coefficients, kShape.size());
  // The first 70 coefficients are the valid completion's own: the same CTAR.
  EXPECT_DOUBLE_EQ(r.ctar, relaxed.score(ids, target, ws).ctar);
  EXPECT_LT(r.qacr, 1.0);  // QACR divides by the longer length
}

TEST_F(RewardDecodeTest, StrictlyValidCompletionsScoreTheSameInBothModes) {
  const Reward strict(*tokenizer_, with_decode(RewardDecode::strict));
  const Reward relaxed(*tokenizer_, with_decode(RewardDecode::pad_or_truncate));
  Reward::Workspace ws;
  core::Rng rng(5);
  int compared = 0;
  for (std::size_t k = 0; k < 40; ++k) {
    const auto& chunk = (*chunks_)[k];
    const auto target = strict.make_target(*tokenizer_->encode(chunk), chunk);
    for (const double sigma : {0.0, 0.05, 0.3}) {
      ActionChunk noisy = chunk;
      for (core::Index i = 0; i < noisy.size(); ++i)
        noisy(i) = std::clamp(noisy(i) + rng.normal(0.0, sigma), -1.0, 1.0);
      const auto ids = tokenizer_->encode(noisy);
      if (!ids) continue;
      const auto a = strict.score(*ids, target, ws);
      const auto b = relaxed.score(*ids, target, ws);
      ASSERT_TRUE(a.valid);
      EXPECT_EQ(a.valid, b.valid);
      EXPECT_EQ(a.fcr, b.fcr);
      EXPECT_EQ(a.qacr, b.qacr);
      EXPECT_EQ(a.ctar, b.ctar);
      EXPECT_EQ(a.total, b.total);
      EXPECT_EQ(a.coefficients, kShape.size());
      EXPECT_EQ(b.coefficients, kShape.size());
      ++compared;
    }
  }
  EXPECT_GT(compared, 100);
}

TEST_F(RewardDecodeTest, OtherFormatErrorsScoreZeroInBothModes) {
  const Reward relaxed(*tokenizer_, with_decode(RewardDecode::pad_or_truncate));
  Reward::Workspace ws;
  const auto& chunk = chunks_->front();
  const auto target = relaxed.make_target(*tokenizer_->encode(chunk), chunk);
  const TokenIds foreign = {0, 1, static_cast<core::TokenId>(tokenizer_->vocab_size()) + 3};
  const auto b = relaxed.score(foreign, target, ws);
  EXPECT_EQ(b.error, core::Errc::id_out_of_range);
  EXPECT_EQ(b.coefficients, -1);
  EXPECT_EQ(b.total, 0.0);
  const auto empty = relaxed.score(TokenIds{}, target, ws);
  EXPECT_EQ(empty.error, core::Errc::empty_input);
  EXPECT_EQ(empty.total, 0.0);
}

TEST_F(RewardDecodeTest, LenientUtf8ReachesTheDecoderWithoutTheFastDecoderHeader) {
  // A vocabulary whose characters are two UTF-8 bytes (the alphabet starts at chr(150) and
  // up), so that byte-level tokens holding half a character exist. Replacing a completion's
  // last token (one character) by such a token keeps 70 code points in the reference's
  // lenient reading (U+FFFD) and is invalid UTF-8 to the strict one.
  tokenizer::FastFitOptions fit;
  fit.vocab_size = 400;
  fit.alphabet_margin = 150;
  const FastTokenizer wide = FastTokenizer::fit(*chunks_, fit);
  ProcessRewardOptions lenient;
  lenient.strict_utf8 = false;
  const Reward strict(wide);
  const Reward reference(wide, lenient);
  Reward::Workspace ws;
  FastTokenizer::Scratch scratch;
  ActionChunk out;
  int found = 0;
  for (const auto& chunk : *chunks_) {
    const TokenIds ids = *wide.encode(chunk);
    const auto target = strict.make_target(ids, chunk);
    for (core::TokenId other = 0;
         other < static_cast<core::TokenId>(wide.vocab_size()) && found < 3; ++other) {
      TokenIds candidate = ids;
      candidate.back() = other;
      const auto as_strict = wide.decode_into(candidate, kShape, out, scratch,
                                              {.mode = tokenizer::DecodeMode::strict});
      const auto as_reference = wide.decode_into(candidate, kShape, out, scratch,
                                                 {.mode = tokenizer::DecodeMode::reference});
      if (as_strict || as_strict.error().code != core::Errc::invalid_utf8 || !as_reference)
        continue;
      ++found;
      EXPECT_FALSE(strict.score(candidate, target, ws).valid);
      EXPECT_TRUE(reference.score(candidate, target, ws).valid)
          << "strict_utf8 = false did not reach the decoder";
    }
    if (found >= 3) break;
  }
  EXPECT_EQ(found, 3) << "no completion that only the lenient reading accepts";
}

TEST_F(RewardDecodeTest, OptionsRoundTripThroughRewardJson) {
  ProcessRewardOptions o;
  o.decode = RewardDecode::pad_or_truncate;
  const auto back = process_reward_options_from_json(to_json(o), "reward.json");
  EXPECT_EQ(back.decode, RewardDecode::pad_or_truncate);
  EXPECT_EQ(to_json(ProcessRewardOptions{})["decode"], "strict");
  try {
    (void)process_reward_options_from_json(nlohmann::json{{"decode", "lenient"}}, "reward.json");
    FAIL() << "an unknown decode was accepted";
  } catch (const core::FileError& e) {
    EXPECT_NE(std::string(e.what()).find("decode"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("pad_or_truncate"), std::string::npos) << e.what();
  }
  ProcessRewardOptions both;
  both.strict_utf8 = false;
  both.decode = RewardDecode::pad_or_truncate;
  EXPECT_THROW(both.validate(), core::InvalidArgument);
  EXPECT_THROW((void)reward_decode_from_string("Strict"), core::InvalidArgument);
}

TEST(RewardDecode, ADecoderWithoutRequestsRefusesRelaxedModes) {
  const testing_support::TinyDecoder decoder;
  ProcessRewardOptions relaxed;
  relaxed.decode = RewardDecode::pad_or_truncate;
  EXPECT_THROW((ProcessReward<testing_support::TinyDecoder>(decoder, relaxed)),
               core::InvalidArgument);
  ProcessRewardOptions lenient;
  lenient.strict_utf8 = false;
  EXPECT_THROW((ProcessReward<testing_support::TinyDecoder>(decoder, lenient)),
               core::InvalidArgument);
  const ProcessReward<testing_support::TinyDecoder> strict(decoder);
  ProcessReward<testing_support::TinyDecoder>::Workspace ws;
  const auto target = strict.decode_target(TokenIds{10, 12, 14, 16}, {2, 2}, ws);
  ASSERT_TRUE(target);
  const auto b = strict.score(TokenIds{10, 12, 14, 16}, *target, ws);
  EXPECT_TRUE(b.valid);
  EXPECT_EQ(b.coefficients, -1);  // TinyDecoder does not report counts
}

TEST_F(RewardDecodeTest, FormatStatisticsCountErrorsAndDistances) {
  const Reward relaxed(*tokenizer_, with_decode(RewardDecode::pad_or_truncate));
  Reward::Workspace ws;
  const auto& chunk = chunks_->front();
  const TokenIds ids = *tokenizer_->encode(chunk);
  const auto target = relaxed.make_target(ids, chunk);
  std::vector<Reward::Breakdown> scores;
  scores.push_back(relaxed.score(ids, target, ws));                                   // valid
  scores.push_back(relaxed.score(TokenIds(ids.begin(), ids.end() - 1), target, ws));  // short
  scores.push_back(
      relaxed.score(TokenIds{static_cast<core::TokenId>(9999)}, target, ws));  // foreign
  const auto f = format_statistics(std::span<const Reward::Breakdown>(scores), kShape);
  EXPECT_EQ(f.completions, 3U);
  EXPECT_EQ(f.valid, 1U);
  EXPECT_EQ(f.error_count(core::Errc::wrong_count), 1U);
  EXPECT_EQ(f.error_count(core::Errc::id_out_of_range), 1U);
  EXPECT_EQ(f.count_unknown, 1U);
  const auto short_by = static_cast<std::size_t>(kShape.size() - scores[1].coefficients);
  ASSERT_EQ(f.count_distance.size(), short_by + 1);
  EXPECT_EQ(f.count_distance[0], 1U);
  EXPECT_EQ(f.count_distance[short_by], 1U);
  EXPECT_EQ(f.distance_at_least(1), 1U);
  EXPECT_DOUBLE_EQ(f.mean_distance(), static_cast<double>(short_by) / 2.0);
  EXPECT_THROW(
      (void)format_statistics(std::span<const Reward::Breakdown>(scores), core::ChunkShape{0, 7}),
      core::InvalidArgument);
}

}  // namespace
}  // namespace lrft::reward
