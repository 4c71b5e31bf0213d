// Types that must and must not model lrft::rl::Reward.
#include <lrft/reward/process_reward.hpp>
#include <lrft/rl/concepts/reward.hpp>

#include <array>
#include <span>
#include <string_view>

namespace {

using lrft::core::TokenIds;

struct Decoder {
  struct Scratch {};
  lrft::core::Result<void> decode_into(lrft::core::TokenSpan, lrft::core::ChunkShape,
                                       lrft::core::ActionChunk&, Scratch&) const {
    return lrft::core::ok();
  }
  [[nodiscard]] std::size_t vocab_size() const { return 1; }
};

struct Score {
  double total = 0;
  bool valid = true;
  [[nodiscard]] std::array<double, 0> terms() const { return {}; }
};

struct LengthReward {
  using Target = int;
  using Breakdown = Score;
  void score_group(const Target&, std::span<const TokenIds>, std::span<Breakdown>) const {}
  static constexpr std::array<std::string_view, 0> term_names() { return {}; }
};

struct NoTermNames {
  using Target = int;
  using Breakdown = Score;
  void score_group(const Target&, std::span<const TokenIds>, std::span<Breakdown>) const {}
};

struct ScoresWithoutTotal {
  struct Breakdown {
    bool valid = true;
    [[nodiscard]] std::array<double, 0> terms() const { return {}; }
  };
  using Target = int;
  void score_group(const Target&, std::span<const TokenIds>, std::span<Breakdown>) const {}
  static constexpr std::array<std::string_view, 0> term_names() { return {}; }
};

struct NonConstScoring {
  using Target = int;
  using Breakdown = Score;
  void score_group(const Target&, std::span<const TokenIds>, std::span<Breakdown>) {}
  static constexpr std::array<std::string_view, 0> term_names() { return {}; }
};

static_assert(lrft::rl::Reward<lrft::reward::ProcessReward<Decoder>>);
static_assert(lrft::rl::Reward<lrft::reward::ProcessReward<Decoder, float>>);
static_assert(lrft::rl::Reward<LengthReward>);
static_assert(!lrft::rl::Reward<NoTermNames>);
static_assert(!lrft::rl::Reward<ScoresWithoutTotal>);
static_assert(!lrft::rl::Reward<NonConstScoring>);
static_assert(!lrft::rl::Reward<int>);

}  // namespace
