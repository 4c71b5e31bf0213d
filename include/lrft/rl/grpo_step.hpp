#pragma once
/// \file
/// One generic GRPO step over any Policy and Reward: sample G completions per prompt from the
/// current policy, score them, compute group advantages, then optimise num_iterations times
/// against the sampling policy (the ratio's denominator) and the frozen reference (the KL).
/// A BatchPolicy samples and scores the whole batch in one call each time; any other Policy
/// one completion at a time. Both draw completion i from the same stream, so a policy that
/// models both gets the same step either way.

#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/rng.hpp"
#include "lrft/core/types.hpp"
#include "lrft/rl/advantages.hpp"
#include "lrft/rl/concepts/policy.hpp"
#include "lrft/rl/concepts/reward.hpp"
#include "lrft/rl/grpo_loss.hpp"
#include "lrft/rl/grpo_options.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace lrft::rl {

/// Settings of one GRPO step (LifeLong-RFT's defaults: G = 8, temperature 0.8).
struct GrpoStepOptions {
  core::Index group_size = 8;  ///< G, completions sampled per prompt; >= 1.
  double temperature = 0.8;    ///< Sampling (and log-prob) temperature; > 0.
  int num_iterations =
      1;                  ///< Optimizer steps on each sampled batch (TRL num_iterations, mu); >= 1.
  GrpoOptions grpo = {};  ///< Advantages and loss.
};

/// What one step did, as a trainer logs it.
struct GrpoStepStats {
  double mean_reward = 0;  ///< Mean total reward over the B x G completions.
  double reward_std = 0;   ///< Mean over groups of the group's sample std of the reward.
  /// Share of groups whose G rewards are all equal: their advantages are 0, they teach nothing.
  double zero_variance_groups = 0;
  /// Share of the within-group reward variance that validity explains: sum over groups of
  /// n_valid (mean_valid - mean)^2 + n_invalid (mean_invalid - mean)^2, divided by the sum over
  /// groups of sum_i (r_i - mean)^2 (0 when every group is constant). Near 1, the advantages
  /// say "valid or not" and hardly how good the valid completions are.
  double validity_explained = 0;
  std::vector<std::pair<std::string, double>> terms;  ///< Mean of each reward component, by name.
  double valid_rate = 0;     ///< Share of completions the reward judged valid.
  double kl = 0;             ///< Mean token KL to the reference (first iteration).
  double clip_fraction = 0;  ///< Mean clip fraction over the iterations.
  double loss = 0;           ///< Loss of the first iteration (before any update).
  double mean_length = 0;    ///< Mean completion length in tokens.
};

/// One GRPO step: `prompts[b]` is scored against `targets[b]` for b < B.
///
/// Randomness: one draw s from `rng` (which advances it by one draw); completion i (of prompt
/// i / G, i < B * G) is sampled with its own generator core::Rng(s).split(i), whether the
/// policy samples it alone (Policy::sample) or in a batch (BatchPolicy::sample_batch). So the
/// completions are a function of the seed and the inputs, not of how the policy batches them.
///
/// On entry `reference` is a frozen snapshot of the policy (policy.snapshot()), prompts and
/// targets have the same non-zero size and options are in range. On exit the policy has taken
/// options.num_iterations optimizer steps; `breakdowns`, when given, holds the B x G scores
/// (prompt-major), for statistics a trainer computes from the reward's own terms. Throws
/// core::InvalidArgument on broken preconditions or a policy or reward that breaks its contract
/// (sizes); fails with the error of the first non-finite reward or log-prob, in which case the
/// policy may have taken some of its steps.
template <Policy P, Reward R>
core::Result<GrpoStepStats> grpo_step(P& policy, const P& reference, const R& reward,
                                      std::span<const typename P::Prompt> prompts,
                                      std::span<const typename R::Target> targets, core::Rng& rng,
                                      const GrpoStepOptions& options = {},
                                      std::vector<typename R::Breakdown>* breakdowns = nullptr) {
  if (prompts.empty()) throw core::InvalidArgument("grpo_step: empty batch (no prompts)");
  if (prompts.size() != targets.size()) {
    throw core::InvalidArgument("grpo_step: " + std::to_string(prompts.size()) + " prompts but " +
                                std::to_string(targets.size()) + " targets");
  }
  if (options.group_size < 1)
    throw core::InvalidArgument("grpo_step: group_size must be at least 1");
  if (!(options.temperature > 0.0) || !std::isfinite(options.temperature)) {
    throw core::InvalidArgument("grpo_step: temperature must be positive and finite");
  }
  if (options.num_iterations < 1)
    throw core::InvalidArgument("grpo_step: num_iterations must be at least 1");
  options.grpo.validate();

  const auto g = static_cast<std::size_t>(options.group_size);
  const std::size_t n = prompts.size() * g;
  const double temperature = options.temperature;

  // 1. Sample G completions per prompt from the current policy, completion i from its own
  //    stream Rng(s).split(i).
  std::vector<Completion> completions(n);
  std::vector<core::TokenIds> ids(n);
  {
    const core::Rng base(rng());
    std::vector<core::Rng> streams;
    streams.reserve(n);
    for (std::size_t i = 0; i < n; ++i)
      streams.push_back(base.split(static_cast<std::uint64_t>(i)));
    if constexpr (BatchPolicy<P>) {
      policy.sample_batch(prompts, g, temperature, std::span<core::Rng>(streams),
                          std::span<Completion>(completions));
    } else {
      for (std::size_t i = 0; i < n; ++i)
        policy.sample(prompts[i / g], temperature, streams[i], completions[i]);
    }
  }
  std::size_t longest = 1;
  for (std::size_t i = 0; i < n; ++i) {
    if (completions[i].logp.size() != completions[i].ids.size()) {
      throw core::InvalidArgument("grpo_step: the policy sampled " +
                                  std::to_string(completions[i].ids.size()) + " ids with " +
                                  std::to_string(completions[i].logp.size()) + " log-probs");
    }
    ids[i] = completions[i].ids;
    longest = std::max(longest, ids[i].size());
  }

  // 2. Score each group against its target.
  std::vector<typename R::Breakdown> scores(n);
  for (std::size_t b = 0; b < prompts.size(); ++b) {
    reward.score_group(targets[b], std::span<const core::TokenIds>(ids).subspan(b * g, g),
                       std::span<typename R::Breakdown>(scores).subspan(b * g, g));
  }
  std::vector<double> rewards(n);
  GrpoStepStats stats;
  const auto names = R::term_names();
  std::vector<double> term_sums(names.size(), 0.0);
  double valid = 0;
  for (std::size_t i = 0; i < n; ++i) {
    rewards[i] = static_cast<double>(scores[i].total);
    valid += static_cast<bool>(scores[i].valid) ? 1.0 : 0.0;
    const auto terms = scores[i].terms();
    if (terms.size() != names.size()) {
      throw core::InvalidArgument("grpo_step: the reward returned " + std::to_string(terms.size()) +
                                  " terms for " + std::to_string(names.size()) + " names");
    }
    for (std::size_t k = 0; k < names.size(); ++k) term_sums[k] += static_cast<double>(terms[k]);
  }

  // 3. Group advantages.
  std::vector<double> advantages(n);
  if (auto done = group_advantages<double>(rewards, options.group_size, advantages, options.grpo);
      !done) {
    return core::fail(done.error().code, "grpo_step: " + done.error().message);
  }

  // 4. The batch as N x T matrices: sampling log-probs, reference log-probs, mask.
  const auto rows = static_cast<core::Index>(n);
  const auto cols = static_cast<core::Index>(longest);
  TokenMatrix<double> old_logp = TokenMatrix<double>::Zero(rows, cols);
  TokenMatrix<double> mask = TokenMatrix<double>::Zero(rows, cols);
  TokenMatrix<double> ref_logp = TokenMatrix<double>::Zero(rows, cols);
  TokenMatrix<double> logp = TokenMatrix<double>::Zero(rows, cols);
  TokenMatrix<double> J_loss_logp(rows, cols);
  const bool with_ref = options.grpo.kl_coef != 0.0;
  double length_sum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto len = static_cast<core::Index>(ids[i].size());
    length_sum += static_cast<double>(len);
    for (core::Index t = 0; t < len; ++t) {
      old_logp(static_cast<core::Index>(i), t) = completions[i].logp[static_cast<std::size_t>(t)];
      mask(static_cast<core::Index>(i), t) = 1.0;
    }
  }
  // Teacher-forced log-probs of every completion by `model` into the rows of `out`: one batched
  // call for a BatchPolicy, one call per non-empty completion otherwise.
  auto teacher_force = [&](const P& model, TokenMatrix<double>& out) {
    if constexpr (BatchPolicy<P>) {
      std::vector<std::span<double>> rows_out(n);
      for (std::size_t i = 0; i < n; ++i) {
        rows_out[i] = std::span<double>(out.row(static_cast<core::Index>(i)).data(), ids[i].size());
      }
      model.log_probs_batch(prompts, g, std::span<const core::TokenIds>(ids), temperature,
                            std::span<const std::span<double>>(rows_out));
    } else {
      for (std::size_t i = 0; i < n; ++i) {
        if (ids[i].empty()) continue;
        model.log_probs(
            prompts[i / g], ids[i], temperature,
            std::span<double>(out.row(static_cast<core::Index>(i)).data(), ids[i].size()));
      }
    }
  };
  if (with_ref) teacher_force(reference, ref_logp);
  const TokenMatrix<double> no_ref(0, 0);

  // 5. num_iterations optimizer steps.
  double clip_sum = 0;
  for (int it = 0; it < options.num_iterations; ++it) {
    teacher_force(policy, logp);
    const GrpoBatch<double> batch{
        logp, old_logp,
        with_ref ? TokenMatrixRef<double>(ref_logp) : TokenMatrixRef<double>(no_ref), mask,
        advantages};
    auto loss = grpo_loss(batch, options.grpo, J_loss_logp);
    if (!loss) return core::fail(loss.error().code, "grpo_step: " + loss.error().message);
    if (it == 0) {
      stats.loss = loss->loss;
      stats.kl = loss->kl;
    }
    clip_sum += loss->clip_fraction;
    for (std::size_t i = 0; i < n; ++i) {
      const auto len = ids[i].size();
      if (len == 0) continue;
      policy.backward(
          prompts[i / g], ids[i], temperature,
          std::span<const double>(J_loss_logp.row(static_cast<core::Index>(i)).data(), len));
    }
    policy.step();
  }

  // 6. Statistics.
  double sum = 0;
  for (const double r : rewards) sum += r;
  stats.mean_reward = sum / static_cast<double>(n);
  double std_sum = 0;
  double constant_groups = 0;
  double within = 0;       // sum over groups of sum_i (r_i - mean)^2
  double by_validity = 0;  // its part between the valid and the invalid completions
  for (std::size_t b = 0; b < prompts.size(); ++b) {
    const double* r = rewards.data() + b * g;
    double mean = 0;
    double sd = 0;
    detail::mean_std(r, g, StdKind::sample, mean, sd);
    std_sum += sd;
    const auto [lo, hi] = std::minmax_element(r, r + g);
    if (*lo == *hi) constant_groups += 1;
    double valid_sum = 0;
    double valid_count = 0;
    for (std::size_t k = 0; k < g; ++k) {
      within += (r[k] - mean) * (r[k] - mean);
      if (static_cast<bool>(scores[b * g + k].valid)) {
        valid_sum += r[k];
        valid_count += 1;
      }
    }
    const double invalid_count = static_cast<double>(g) - valid_count;
    if (valid_count > 0 && invalid_count > 0) {
      const double valid_mean = valid_sum / valid_count;
      const double invalid_mean = (mean * static_cast<double>(g) - valid_sum) / invalid_count;
      by_validity += valid_count * (valid_mean - mean) * (valid_mean - mean) +
                     invalid_count * (invalid_mean - mean) * (invalid_mean - mean);
    }
  }
  stats.reward_std = std_sum / static_cast<double>(prompts.size());
  stats.zero_variance_groups = constant_groups / static_cast<double>(prompts.size());
  stats.validity_explained = within > 0 ? std::min(1.0, by_validity / within) : 0.0;
  for (std::size_t k = 0; k < names.size(); ++k) {
    stats.terms.emplace_back(std::string(names[k]), term_sums[k] / static_cast<double>(n));
  }
  stats.valid_rate = valid / static_cast<double>(n);
  stats.clip_fraction = clip_sum / static_cast<double>(options.num_iterations);
  stats.mean_length = length_sum / static_cast<double>(n);
  if (breakdowns != nullptr) *breakdowns = std::move(scores);
  return stats;
}

}  // namespace lrft::rl
