#pragma once
/// \file
/// How a batch of scored completions fares against the format check: the count of each format
/// error and the distribution of |coefficient count - H x D|. With the GRPO step's own figures
/// (rl::GrpoStepStats: zero-variance groups, the share of reward variance validity explains)
/// they tell whether a step learns actions or only coefficient counting.

#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/reward/process_reward.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

namespace lrft::reward {

/// The error codes a completion's format check can give, in the order FormatStatistics counts them.
inline constexpr std::array<core::Errc, 7> kFormatErrors = {
    core::Errc::empty_input,      core::Errc::id_out_of_range, core::Errc::invalid_utf8,
    core::Errc::not_scalar_value, core::Errc::out_of_alphabet, core::Errc::wrong_count,
    core::Errc::non_finite};

/// Format figures of a batch of completions.
struct FormatStatistics {
  std::size_t completions = 0;  ///< Completions counted.
  std::size_t valid = 0;        ///< Those that passed the format check.
  /// errors[k]: completions that failed with kFormatErrors[k].
  std::array<std::size_t, kFormatErrors.size()> errors{};
  std::size_t other_errors =
      0;  ///< Failures with a code outside kFormatErrors (a custom decoder's).
  /// count_distance[k]: completions whose coefficient count is H x D +- k (index 0: exact).
  std::vector<std::size_t> count_distance;
  std::size_t count_unknown = 0;  ///< Completions whose count is unknown (coefficients < 0).

  /// The count of failures with `code` (0 for a code outside kFormatErrors).
  [[nodiscard]] std::size_t error_count(core::Errc code) const noexcept {
    for (std::size_t k = 0; k < kFormatErrors.size(); ++k) {
      if (kFormatErrors[k] == code) return errors[k];
    }
    return 0;
  }
  /// Completions whose |count - H x D| is at least `k` (among those with a known count).
  [[nodiscard]] std::size_t distance_at_least(std::size_t k) const noexcept {
    std::size_t n = 0;
    for (std::size_t i = k; i < count_distance.size(); ++i) n += count_distance[i];
    return n;
  }
  /// Mean |count - H x D| over the completions with a known count (0 when there are none).
  [[nodiscard]] double mean_distance() const noexcept {
    std::size_t n = 0;
    double sum = 0;
    for (std::size_t i = 0; i < count_distance.size(); ++i) {
      n += count_distance[i];
      sum += static_cast<double>(i) * static_cast<double>(count_distance[i]);
    }
    return n == 0 ? 0.0 : sum / static_cast<double>(n);
  }
};

/// The format figures of `scores`, completions of chunks of `shape` (their coefficient count
/// is compared with shape.size()). Throws core::InvalidArgument when `shape` is not positive.
template <typename Scalar>
[[nodiscard]] FormatStatistics format_statistics(std::span<const RewardBreakdown<Scalar>> scores,
                                                 core::ChunkShape shape) {
  if (!shape.valid()) throw core::InvalidArgument("format_statistics: the shape must be positive");
  FormatStatistics s;
  s.completions = scores.size();
  const auto want = static_cast<std::int64_t>(shape.size());
  for (const auto& b : scores) {
    if (b.valid) ++s.valid;
    if (b.error) {
      bool known = false;
      for (std::size_t k = 0; k < kFormatErrors.size(); ++k) {
        if (kFormatErrors[k] == *b.error) {
          ++s.errors[k];
          known = true;
        }
      }
      if (!known) ++s.other_errors;
    }
    if (b.coefficients < 0) {
      ++s.count_unknown;
      continue;
    }
    const auto distance = static_cast<std::size_t>(b.coefficients > want ? b.coefficients - want
                                                                         : want - b.coefficients);
    if (s.count_distance.size() <= distance) s.count_distance.resize(distance + 1, 0);
    ++s.count_distance[distance];
  }
  return s;
}

}  // namespace lrft::reward
