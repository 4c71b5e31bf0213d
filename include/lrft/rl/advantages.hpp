#pragma once
/// \file
/// Group-relative advantages of GRPO: A_i = (r_i - mean_group) / (std + eps), with the
/// standard deviation of the group or of the batch, or no division at all (Dr. GRPO).
///
/// Reproduces TRL's GRPOTrainer._generate_and_score_completions (mean per group,
/// torch.std(unbiased), scale_rewards "group" / "batch" / "none", eps 1e-4) and verl's
/// compute_grpo_outcome_advantage (eps 1e-6, norm_adv_by_std_in_grpo) with two deliberate
/// differences, both where the references give NaN or an arbitrary value:
///  - a group of one completion gets advantage 0 (torch.std of one value is NaN in TRL; verl
///    uses mean 0 and std 1, so its advantage is r / (1 + eps));
///  - a group whose rewards are all equal gets exactly 0 (the references give r - mean, which
///    rounding can leave at 1e-17 / eps instead of 0).

#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/rl/grpo_options.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <span>
#include <string>
#include <vector>

namespace lrft::rl {

namespace detail {

/// Mean and standard deviation of n values (std 0 when n < 2 with the sample estimator).
template <typename Scalar>
void mean_std(const Scalar* values, std::size_t n, StdKind kind, Scalar& mean, Scalar& stddev) {
  Scalar sum = 0;
  for (std::size_t i = 0; i < n; ++i) sum += values[i];
  mean = sum / static_cast<Scalar>(n);
  Scalar squares = 0;
  for (std::size_t i = 0; i < n; ++i) squares += (values[i] - mean) * (values[i] - mean);
  const std::size_t dof = kind == StdKind::sample ? n - 1 : n;
  stddev = dof == 0 ? Scalar(0) : std::sqrt(squares / static_cast<Scalar>(dof));
}

/// Advantages of one group of n rewards; `batch_std` is used when options.scale is batch.
template <typename Scalar>
void group_advantage(const Scalar* rewards, std::size_t n, Scalar* out, Scalar batch_std,
                     const GrpoOptions& options) {
  const auto [lo, hi] = std::minmax_element(rewards, rewards + n);
  if (*lo == *hi) {  // one completion, or all equal: no signal, exactly zero
    std::fill(out, out + n, Scalar(0));
    return;
  }
  Scalar mean = 0;
  Scalar stddev = 0;
  mean_std(rewards, n, options.std, mean, stddev);
  Scalar denominator = 1;
  if (options.scale == AdvantageScale::group)
    denominator = stddev + static_cast<Scalar>(options.adv_eps);
  if (options.scale == AdvantageScale::batch)
    denominator = batch_std + static_cast<Scalar>(options.adv_eps);
  for (std::size_t i = 0; i < n; ++i) out[i] = (rewards[i] - mean) / denominator;
}

template <typename Scalar>
core::Result<void> check_rewards(std::span<const Scalar> rewards, std::size_t out_size) {
  if (rewards.empty()) throw core::InvalidArgument("group_advantages: empty batch (no rewards)");
  if (out_size != rewards.size()) {
    throw core::InvalidArgument("group_advantages: " + std::to_string(out_size) +
                                " advantage slots for " + std::to_string(rewards.size()) +
                                " rewards");
  }
  for (std::size_t i = 0; i < rewards.size(); ++i) {
    if (!std::isfinite(rewards[i])) {
      return core::fail(core::Errc::non_finite, "rewards[" + std::to_string(i) + "] = " +
                                                    std::to_string(rewards[i]) + " is not finite");
    }
  }
  return core::ok();
}

template <typename Scalar>
Scalar batch_std_of(std::span<const Scalar> rewards, const GrpoOptions& options) {
  if (options.scale != AdvantageScale::batch) return Scalar(0);
  Scalar mean = 0;
  Scalar stddev = 0;
  mean_std(rewards.data(), rewards.size(), options.std, mean, stddev);
  return stddev;
}

}  // namespace detail

/// Advantages of B groups of `group_size` consecutive completions (prompt-major order, as TRL
/// lays out B x G completions): advantages[i] = (r_i - mean of i's group) / (std + adv_eps),
/// with std and scaling per `options` (std, adv_eps, scale).
///
/// Throws core::InvalidArgument on an empty batch, group_size < 1, a reward count that is not
/// a multiple of group_size, or `advantages` of another size; fails with Errc::non_finite
/// (naming the index) when a reward is NaN or infinite. Allocates nothing.
template <typename Scalar>
core::Result<void> group_advantages(std::span<const Scalar> rewards, core::Index group_size,
                                    std::span<Scalar> advantages, const GrpoOptions& options = {}) {
  if (group_size < 1) {
    throw core::InvalidArgument("group_advantages: group size " + std::to_string(group_size) +
                                " must be at least 1");
  }
  if (auto checked = detail::check_rewards(rewards, advantages.size()); !checked) return checked;
  const auto g = static_cast<std::size_t>(group_size);
  if (rewards.size() % g != 0) {
    throw core::InvalidArgument("group_advantages: " + std::to_string(rewards.size()) +
                                " rewards do not form groups of " + std::to_string(g) +
                                " (mismatched group sizes)");
  }
  const Scalar batch_std = detail::batch_std_of(rewards, options);
  for (std::size_t start = 0; start < rewards.size(); start += g) {
    detail::group_advantage(rewards.data() + start, g, advantages.data() + start, batch_std,
                            options);
  }
  return core::ok();
}

/// Advantages of completions whose groups are given by an id per completion (verl's `index`):
/// completions with equal ids form one group, of any size >= 1, in any order.
///
/// Throws core::InvalidArgument on an empty batch or when `group_ids` or `advantages` do not
/// have one entry per reward; fails with Errc::non_finite when a reward is not finite.
template <typename Scalar>
core::Result<void> group_advantages(std::span<const Scalar> rewards,
                                    std::span<const std::int64_t> group_ids,
                                    std::span<Scalar> advantages, const GrpoOptions& options = {}) {
  if (group_ids.size() != rewards.size()) {
    throw core::InvalidArgument("group_advantages: " + std::to_string(group_ids.size()) +
                                " group ids for " + std::to_string(rewards.size()) + " rewards");
  }
  if (auto checked = detail::check_rewards(rewards, advantages.size()); !checked) return checked;
  std::vector<std::size_t> order(rewards.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return group_ids[a] < group_ids[b]; });
  const Scalar batch_std = detail::batch_std_of(rewards, options);
  std::vector<Scalar> values;
  std::vector<Scalar> out;
  for (std::size_t begin = 0; begin < order.size();) {
    std::size_t end = begin;
    while (end < order.size() && group_ids[order[end]] == group_ids[order[begin]]) ++end;
    values.clear();
    for (std::size_t k = begin; k < end; ++k) values.push_back(rewards[order[k]]);
    out.resize(values.size());
    detail::group_advantage(values.data(), values.size(), out.data(), batch_std, options);
    for (std::size_t k = begin; k < end; ++k) advantages[order[k]] = out[k - begin];
    begin = end;
  }
  return core::ok();
}

}  // namespace lrft::rl
