#pragma once
// Test support: rewards small enough to reason about, models of rl::Reward for the GRPO tests
// (and the benchmarks) of policies over bare token ids.

#include <lrft/core/types.hpp>
#include <lrft/rl/concepts/reward.hpp>

#include <cstddef>
#include <span>
#include <string_view>
#include <vector>

namespace lrft::testing_support {

/// Reward: the share of a completion's tokens that pass `Test` against the target token (0 for
/// an empty completion); one term, named Test::name; every completion is valid.
template <class Test>
struct TokenShareReward {
  using Target = core::TokenId;
  struct Breakdown {
    double total = 0;
    bool valid = true;
    [[nodiscard]] std::vector<double> terms() const { return {total}; }
  };
  static std::vector<std::string_view> term_names() { return {Test::name}; }
  void score_group(const Target& target, std::span<const core::TokenIds> completions,
                   std::span<Breakdown> out) const {
    for (std::size_t i = 0; i < completions.size(); ++i) {
      double hits = 0;
      for (const core::TokenId id : completions[i]) hits += Test{}(id, target) ? 1.0 : 0.0;
      out[i].total =
          completions[i].empty() ? 0.0 : hits / static_cast<double>(completions[i].size());
    }
  }
};

/// A token equal to the target.
struct EqualsTarget {
  static constexpr std::string_view name = "match";
  constexpr bool operator()(core::TokenId id, core::TokenId target) const { return id == target; }
};

/// A token below the target.
struct BelowTarget {
  static constexpr std::string_view name = "below";
  constexpr bool operator()(core::TokenId id, core::TokenId target) const { return id < target; }
};

/// The share of a completion's tokens equal to the target token.
using MatchReward = TokenShareReward<EqualsTarget>;
/// The share of a completion's tokens below the target token.
using BelowReward = TokenShareReward<BelowTarget>;

static_assert(rl::Reward<MatchReward> && rl::Reward<BelowReward>);

}  // namespace lrft::testing_support
