// A decoder that returns a chunk with a NaN or an infinity makes the completion invalid
// (Errc::non_finite, reward 0); huge but finite values do not.
#include "lrft/reward/process_reward.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <vector>

namespace lrft::reward {
namespace {

using core::ActionChunk;
using core::ChunkShape;
using core::TokenIds;

// Token k decodes to the value table[k] at every position of the chunk.
struct ConstantDecoder {
  struct Scratch {};
  std::vector<double> table;
  core::Result<void> decode_into(core::TokenSpan ids, ChunkShape s, ActionChunk& out,
                                 Scratch&) const {
    out.setConstant(s.horizon, s.dim, table[static_cast<std::size_t>(ids[0])]);
    out(s.horizon - 1, s.dim - 1) = table[static_cast<std::size_t>(ids.back())];
    return core::ok();
  }
  [[nodiscard]] std::size_t vocab_size() const { return table.size(); }
};
static_assert(ChunkDecoder<ConstantDecoder>);

TEST(ProcessRewardNonFinite, NanOrInfinityInTheDecodedChunkIsInvalid) {
  const double inf = std::numeric_limits<double>::infinity();
  const ConstantDecoder decoder{
      {0.25, std::numeric_limits<double>::quiet_NaN(), inf, -inf, 1e308, -1e308}};
  const ProcessReward<ConstantDecoder> reward(decoder);
  const auto target = reward.make_target(TokenIds{0, 0}, ActionChunk::Constant(3, 4, 0.25));
  ProcessReward<ConstantDecoder>::Workspace ws;
  const auto good = reward.score(TokenIds{0, 0}, target, ws);
  EXPECT_TRUE(good.valid);
  EXPECT_DOUBLE_EQ(good.fcr, 1.0);
  for (const core::TokenId bad : {1, 2, 3}) {
    for (const TokenIds& ids :
         {TokenIds{bad, bad}, TokenIds{0, bad}}) {  // everywhere, or the last value only
      const auto r = reward.score(ids, target, ws);
      EXPECT_FALSE(r.valid);
      ASSERT_TRUE(r.error.has_value());
      EXPECT_EQ(*r.error, core::Errc::non_finite);
      EXPECT_EQ(r.total, 0.0);
    }
  }
  for (const core::TokenId huge : {4, 5}) {
    const auto r = reward.score(TokenIds{huge, huge}, target, ws);
    EXPECT_TRUE(r.valid);
    EXPECT_FALSE(r.error.has_value());
  }
}

}  // namespace
}  // namespace lrft::reward
