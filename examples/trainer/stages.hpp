#pragma once
/// \file
/// The two post-training stages and pretraining, resumable mid-stage:
///
/// - SFT: cross-entropy on the demonstrations' (prompt, FAST tokens + eos) pairs, minibatches
///   drawn with replacement, AdamW with linear warm-up and cosine decay to 10 %, global-norm
///   clipping, the data-parallel pass over a fixed number of shards.
/// - RFT: lrft::rl::grpo_step through GrpoPolicy: B prompts per step, G completions each at the
///   sampling temperature, the process reward of each completion against the demonstration
///   chunk's tokens (QACR) and decoded chunk (CTAR), FCR; KL to a frozen reference policy.
///
/// Randomness: step s of a stage draws everything from Rng(stage_seed).split(s), so a stage
/// resumed at step s (parameters, AdamW moments and step count restored from a checkpoint)
/// continues exactly as an uninterrupted run: the RNG state is a function of the step number.
/// Shard counts are fixed options, never the core count, so results do not depend on it.
#include "cli/guard.hpp"
#include "policy/adamw.hpp"
#include "policy/checkpoint.hpp"
#include "policy/data_parallel.hpp"
#include "policy/format_mask.hpp"
#include "policy/grpo_adapter.hpp"
#include "policy/transformer.hpp"
#include "trainer/dataset.hpp"
#include "trainer/progress.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/rng.hpp>
#include <lrft/reward/fast_decoder.hpp>
#include <lrft/reward/format_statistics.hpp>
#include <lrft/rl/grpo_step.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace lrft::examples::trainer {

/// Thrown when the step budget of this invocation is spent (after a checkpoint was written);
/// lrft_trainer then exits with status 3 and asks to rerun the same command.
class StopRequested : public cli::ExitStatusError {
 public:
  /// With a message saying where the run stopped.
  explicit StopRequested(const std::string& message)
      : cli::ExitStatusError(message, 3, "; rerun the same command to continue") {}
};

/// How a stage checkpoints and reports.
struct StageControl {
  std::filesystem::path partial;  ///< Mid-stage checkpoint file (empty: none).
  int checkpoint_every = 0;       ///< Optimizer steps between mid-stage checkpoints (0: none).
  long* step_budget = nullptr;    ///< Optimizer steps left to this invocation (negative: no limit).
  std::string fingerprint;        ///< The tokenizer fingerprint stored in checkpoints.
  const policy::WordVocabulary* words = nullptr;  ///< The word vocabulary stored in checkpoints.
  bool progress = false;                          ///< Draw a progress bar.
  std::string label;                              ///< The bar's label.
};

/// Settings of an SFT stage.
struct SftOptions {
  int steps = 200;             ///< Optimizer steps.
  int batch = 64;              ///< Sequences per step.
  double lr = 1e-3;            ///< Peak learning rate.
  int warmup = 20;             ///< Linear warm-up steps.
  double weight_decay = 0.01;  ///< AdamW weight decay (weight matrices only).
  double max_grad_norm = 1.0;  ///< Global-norm clipping.
  int shards = 2;              ///< Data-parallel shards (fixed: results do not depend on cores).
};

/// Settings of an RFT stage.
struct RftOptions {
  int steps = 60;              ///< GRPO steps.
  int batch = 16;              ///< Prompts per step (B).
  int group = 8;               ///< Completions per prompt (G).
  double temperature = 0.8;    ///< Sampling temperature.
  int iterations = 1;          ///< Optimizer steps per sampled batch (TRL num_iterations).
  double lr = 1e-4;            ///< AdamW learning rate (constant).
  double kl = 0.001;           ///< KL coefficient to the reference (the paper's gamma).
  double max_grad_norm = 1.0;  ///< Global-norm clipping.
  int shards = 2;              ///< Data-parallel shards of the backward pass.
  reward::ProcessRewardOptions reward = {};          ///< Reward weights (paper defaults).
  policy::FormatConstraintPtr constraint = nullptr;  ///< Sample under the FAST format constraint.
};

/// One RFT step as logged (the reward curves and the statistics that say whether it learns).
/// Error and count figures are shares of the step's B x G completions.
struct RftLogRow {
  double total = 0;                 ///< Mean total reward.
  double qacr = 0;                  ///< Mean QACR.
  double ctar = 0;                  ///< Mean CTAR.
  double fcr = 0;                   ///< Mean FCR.
  double validity = 0;              ///< Share of valid completions.
  double kl = 0;                    ///< Mean token KL to the reference.
  double clip_fraction = 0;         ///< Mean clip fraction.
  double reward_std = 0;            ///< Mean over groups of the reward's sample std.
  double zero_variance_groups = 0;  ///< Share of groups whose rewards are all equal.
  double validity_explained = 0;    ///< Share of within-group reward variance validity explains.
  double wrong_count = 0;           ///< Share failing with a coefficient count other than H x D.
  double out_of_alphabet = 0;       ///< Share failing with a code point outside the alphabet.
  double invalid_utf8 = 0;          ///< Share failing with invalid UTF-8.
  double other_errors = 0;      ///< Share failing otherwise (empty, id out of range, non-finite).
  double count_exact = 0;       ///< Share whose coefficient count is exactly H x D.
  double count_off_1 = 0;       ///< Share whose count is H x D +- 1.
  double count_off_2 = 0;       ///< Share whose count is H x D +- 2.
  double count_off_3_plus = 0;  ///< Share whose count is off by 3 or more, or unknown.
  double count_distance = 0;    ///< Mean |count - H x D| over the completions with a known count.
};

/// The names of RftLogRow's fields, in the order of the CSV columns and of to_json.
inline constexpr std::array<const char*, 19> kRftLogFields = {"total",
                                                              "qacr",
                                                              "ctar",
                                                              "fcr",
                                                              "validity",
                                                              "kl",
                                                              "clip_fraction",
                                                              "reward_std",
                                                              "zero_variance_groups",
                                                              "validity_explained",
                                                              "wrong_count",
                                                              "out_of_alphabet",
                                                              "invalid_utf8",
                                                              "other_errors",
                                                              "count_exact",
                                                              "count_off_1",
                                                              "count_off_2",
                                                              "count_off_3_plus",
                                                              "count_distance"};

/// The fields of `r` in the order of kRftLogFields.
inline std::array<double, kRftLogFields.size()> rft_row_values(const RftLogRow& r) {
  return {r.total,
          r.qacr,
          r.ctar,
          r.fcr,
          r.validity,
          r.kl,
          r.clip_fraction,
          r.reward_std,
          r.zero_variance_groups,
          r.validity_explained,
          r.wrong_count,
          r.out_of_alphabet,
          r.invalid_utf8,
          r.other_errors,
          r.count_exact,
          r.count_off_1,
          r.count_off_2,
          r.count_off_3_plus,
          r.count_distance};
}

/// Row as JSON (field names as in the CSV header).
inline nlohmann::json to_json(const RftLogRow& r) {
  nlohmann::json j = nlohmann::json::object();
  const auto values = rft_row_values(r);
  for (std::size_t k = 0; k < kRftLogFields.size(); ++k) j[kRftLogFields[k]] = values[k];
  return j;
}

/// Row from JSON as to_json writes it; throws FileError naming `source` and a missing field.
inline RftLogRow rft_row_from_json(const nlohmann::json& j, const std::string& source) {
  core::JsonObjectReader r(j, source, "log");
  RftLogRow row;
  double* fields[] = {&row.total,
                      &row.qacr,
                      &row.ctar,
                      &row.fcr,
                      &row.validity,
                      &row.kl,
                      &row.clip_fraction,
                      &row.reward_std,
                      &row.zero_variance_groups,
                      &row.validity_explained,
                      &row.wrong_count,
                      &row.out_of_alphabet,
                      &row.invalid_utf8,
                      &row.other_errors,
                      &row.count_exact,
                      &row.count_off_1,
                      &row.count_off_2,
                      &row.count_off_3_plus,
                      &row.count_distance};
  static_assert(std::size(fields) == kRftLogFields.size());
  for (std::size_t k = 0; k < kRftLogFields.size(); ++k)
    *fields[k] = r.required<double>(kRftLogFields[k]);
  return row;
}

/// The log row of one GRPO step: the step's statistics and the format figures of its scores.
template <typename Breakdown>
RftLogRow rft_log_row(const rl::GrpoStepStats& stats, std::span<const Breakdown> scores,
                      core::ChunkShape shape) {
  RftLogRow row;
  row.total = stats.mean_reward;
  for (const auto& [name, value] : stats.terms) {
    if (name == "qacr") row.qacr = value;
    if (name == "ctar") row.ctar = value;
    if (name == "fcr") row.fcr = value;
  }
  row.validity = stats.valid_rate;
  row.kl = stats.kl;
  row.clip_fraction = stats.clip_fraction;
  row.reward_std = stats.reward_std;
  row.zero_variance_groups = stats.zero_variance_groups;
  row.validity_explained = stats.validity_explained;
  const auto f = reward::format_statistics(scores, shape);
  const double n = std::max<double>(1.0, static_cast<double>(f.completions));
  row.wrong_count = static_cast<double>(f.error_count(core::Errc::wrong_count)) / n;
  row.out_of_alphabet = static_cast<double>(f.error_count(core::Errc::out_of_alphabet)) / n;
  row.invalid_utf8 = static_cast<double>(f.error_count(core::Errc::invalid_utf8)) / n;
  const std::size_t failed = f.completions - f.valid;
  row.other_errors = static_cast<double>(failed - f.error_count(core::Errc::wrong_count) -
                                         f.error_count(core::Errc::out_of_alphabet) -
                                         f.error_count(core::Errc::invalid_utf8)) /
                     n;
  auto at = [&](std::size_t k) {
    return k < f.count_distance.size() ? f.count_distance[k] : std::size_t{0};
  };
  row.count_exact = static_cast<double>(at(0)) / n;
  row.count_off_1 = static_cast<double>(at(1)) / n;
  row.count_off_2 = static_cast<double>(at(2)) / n;
  row.count_off_3_plus = static_cast<double>(f.distance_at_least(3) + f.count_unknown) / n;
  row.count_distance = f.mean_distance();
  return row;
}

namespace detail {

/// Warm-up then cosine decay to 10 % of the peak, as a function of the step alone.
inline double sft_learning_rate(const SftOptions& o, int step) {
  if (o.warmup > 0 && step < o.warmup) return o.lr * (step + 1) / o.warmup;
  const double span = std::max(1, o.steps - o.warmup);
  const double progress = std::min(1.0, (step - o.warmup) / span);
  return o.lr * (0.1 + 0.9 * 0.5 * (1.0 + std::cos(std::numbers::pi * progress)));
}

// Counts one optimizer step against the budget; true when the budget is now spent.
inline bool spend(const StageControl& control) {
  if (control.step_budget == nullptr || *control.step_budget < 0) return false;
  if (*control.step_budget > 0) --*control.step_budget;
  return *control.step_budget == 0;
}

inline void save_partial(const StageControl& control, const policy::TransformerPolicy<float>& model,
                         const policy::AdamW<float>& optimizer, int step,
                         const nlohmann::json& log) {
  if (control.partial.empty()) return;
  policy::save_checkpoint(control.partial, model, &optimizer, control.fingerprint, *control.words,
                          {{"step", step}, {"log", log}});
}

// Loads a mid-stage checkpoint when there is one: the parameters, the optimizer, the step and
// the log so far. Throws FileError naming the file when it is corrupt or from another tokenizer.
inline std::optional<nlohmann::json> load_partial(const StageControl& control,
                                                  policy::TransformerPolicy<float>& model,
                                                  policy::AdamW<float>& optimizer) {
  if (control.partial.empty() || !std::filesystem::exists(control.partial)) return std::nullopt;
  const auto ckpt = policy::load_checkpoint<float>(control.partial, control.fingerprint);
  if (ckpt.config != model.config()) {
    throw core::FileError(control.partial.string(), "config",
                          "the checkpoint's policy shape differs from this run's");
  }
  model.parameters() = ckpt.parameters;
  optimizer.restore(ckpt.optimizer_step, ckpt.first_moment, ckpt.second_moment);
  return ckpt.metadata;
}

}  // namespace detail

/// SFT on `data` for options.steps steps from `model`'s parameters, with a fresh AdamW (or the
/// state of a mid-stage checkpoint). Appends the mean loss of each step to `loss_log`. Throws
/// StopRequested when the step budget runs out (after writing the mid-stage checkpoint).
inline void run_sft(policy::TransformerPolicy<float>& model, std::span<const Example> data,
                    const SftOptions& options, std::uint64_t stage_seed,
                    const StageControl& control, std::vector<double>& loss_log) {
  if (data.empty()) throw core::InvalidArgument("run_sft: no training examples");
  policy::AdamW<float> optimizer(
      model.parameter_count(), {.learning_rate = options.lr, .weight_decay = options.weight_decay},
      policy::decay_mask<float>(model.layout()));
  int start = 0;
  loss_log.clear();
  if (auto meta = detail::load_partial(control, model, optimizer)) {
    start = (*meta).at("step").get<int>();
    for (const auto& v : (*meta).at("log")) loss_log.push_back(v.get<double>());
  }
  const core::Rng base(stage_seed);
  policy::ShardedTape<float> tapes;
  Eigen::VectorXf gradient;
  std::vector<policy::Sequence<float>> batch;
  Progress bar(control.label, options.steps, control.progress);
  for (int step = start; step < options.steps; ++step) {
    core::Rng rng = base.split(static_cast<std::uint64_t>(step));
    batch.clear();
    for (int b = 0; b < options.batch; ++b) {
      const Example& e = data[rng.below(data.size())];
      batch.push_back({{e.state, e.words}, e.target, {}});
    }
    const float loss = policy::data_parallel_cross_entropy<float>(
        model, std::span<const policy::Sequence<float>>(batch), &gradient, tapes, options.shards);
    policy::clip_grad_norm<float>(gradient, options.max_grad_norm);
    optimizer.set_learning_rate(detail::sft_learning_rate(options, step));
    optimizer.step(model.parameters(), gradient);
    loss_log.push_back(static_cast<double>(loss));
    bar.update(step + 1, "loss " + std::to_string(loss).substr(0, 6));
    const bool stop = detail::spend(control);
    const bool periodic =
        control.checkpoint_every > 0 && (step + 1) % control.checkpoint_every == 0;
    if ((stop || periodic) && step + 1 < options.steps)
      detail::save_partial(control, model, optimizer, step + 1, loss_log);
    if (stop && step + 1 < options.steps) {
      bar.finish();
      throw StopRequested(control.label + ": stopped after step " + std::to_string(step + 1) +
                          " of " + std::to_string(options.steps));
    }
  }
  bar.finish();
}

/// RFT on `data` for options.steps GRPO steps from `model`, with KL to `reference`. Each step
/// draws options.batch examples, samples options.group completions per prompt and scores each
/// with the process reward against the example's tokens and chunk (no simulator). Appends one
/// row per step to `log`; throws StopRequested as run_sft does.
inline void run_rft(policy::TransformerPolicy<float>& model,
                    const policy::TransformerPolicy<float>& reference,
                    std::span<const Example> data, const tokenizer::FastTokenizer& tokenizer,
                    const RftOptions& options, std::uint64_t stage_seed,
                    const StageControl& control, std::vector<RftLogRow>& log) {
  if (data.empty()) throw core::InvalidArgument("run_rft: no training examples");
  using Grpo = policy::GrpoPolicy<float>;
  Grpo::Options po;
  po.adamw = {.learning_rate = options.lr, .weight_decay = 0.0};
  po.max_grad_norm = options.max_grad_norm;
  po.min_tokens = 1;
  po.shards = options.shards;
  po.constraint = options.constraint;
  Grpo policy(model, po);
  const Grpo frozen(reference, po);
  reward::ProcessRewardOptions ro = options.reward;
  ro.eos_id = static_cast<core::TokenId>(model.config().eos_id());
  using Reward = reward::FastProcessReward<>;
  const Reward reward(tokenizer, ro);
  std::vector<Reward::Target> targets_all;
  targets_all.reserve(data.size());
  for (const Example& e : data) {
    core::TokenIds ids(e.target.begin(), e.target.end() - 1);
    targets_all.push_back(reward.make_target(std::move(ids), e.chunk));
  }
  rl::GrpoStepOptions so;
  so.group_size = options.group;
  so.temperature = options.temperature;
  so.num_iterations = options.iterations;
  so.grpo.kl_coef = options.kl;
  int start = 0;
  log.clear();
  if (auto meta = detail::load_partial(control, policy.model(), policy.optimizer())) {
    start = (*meta).at("step").get<int>();
    for (const auto& row : (*meta).at("log"))
      log.push_back(rft_row_from_json(row, control.partial.string()));
  }
  const core::Rng base(stage_seed);
  std::vector<Grpo::Prompt> prompts;
  std::vector<Reward::Target> targets;
  std::vector<Reward::Breakdown> scores;
  Progress bar(control.label, options.steps, control.progress);
  for (int step = start; step < options.steps; ++step) {
    core::Rng rng = base.split(static_cast<std::uint64_t>(step));
    prompts.clear();
    targets.clear();
    for (int b = 0; b < options.batch; ++b) {
      const std::size_t i = rng.below(data.size());
      prompts.push_back({data[i].state, data[i].words});
      targets.push_back(targets_all[i]);
    }
    auto stats = rl::grpo_step(policy, frozen, reward, std::span<const Grpo::Prompt>(prompts),
                               std::span<const Reward::Target>(targets), rng, so, &scores);
    if (!stats)
      throw core::InvalidArgument(control.label + ": GRPO step " + std::to_string(step) + ": " +
                                  stats.error().message);
    const RftLogRow row =
        rft_log_row(*stats, std::span<const Reward::Breakdown>(scores), targets.front().shape());
    log.push_back(row);
    char note[48];
    std::snprintf(note, sizeof note, "reward %.3f valid %.2f", row.total, row.validity);
    bar.update(step + 1, note);
    const bool stop = detail::spend(control);
    const bool periodic =
        control.checkpoint_every > 0 && (step + 1) % control.checkpoint_every == 0;
    if ((stop || periodic) && step + 1 < options.steps) {
      nlohmann::json rows = nlohmann::json::array();
      for (const auto& r : log) rows.push_back(to_json(r));
      detail::save_partial(control, policy.model(), policy.optimizer(), step + 1, rows);
    }
    if (stop && step + 1 < options.steps) {
      bar.finish();
      throw StopRequested(control.label + ": stopped after step " + std::to_string(step + 1) +
                          " of " + std::to_string(options.steps));
    }
  }
  bar.finish();
  model = policy.model();
}

}  // namespace lrft::examples::trainer
