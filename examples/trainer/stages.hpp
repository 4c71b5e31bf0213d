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
#include "policy/adamw.hpp"
#include "policy/checkpoint.hpp"
#include "policy/data_parallel.hpp"
#include "policy/grpo_adapter.hpp"
#include "policy/transformer.hpp"
#include "trainer/dataset.hpp"
#include "trainer/progress.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/rng.hpp>
#include <lrft/reward/process_reward.hpp>
#include <lrft/rl/grpo_step.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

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

/// Thrown when the step budget of this invocation is spent (after a checkpoint was written).
class StopRequested : public std::runtime_error {
 public:
  /// With a message saying where the run stopped.
  explicit StopRequested(const std::string& message) : std::runtime_error(message) {}
};

/// How a stage checkpoints and reports.
struct StageControl {
  std::filesystem::path partial;  ///< Mid-stage checkpoint file (empty: none).
  int checkpoint_every = 0;       ///< Optimizer steps between mid-stage checkpoints (0: none).
  long* step_budget = nullptr;    ///< Optimizer steps left to this invocation (negative: no limit).
  std::string fingerprint;        ///< The tokenizer fingerprint stored in checkpoints.
  const policy::WordVocabulary* words = nullptr;  ///< The word vocabulary stored in checkpoints.
  bool progress = false;          ///< Draw a progress bar.
  std::string label;              ///< The bar's label.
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
  reward::ProcessRewardOptions reward = {};  ///< Reward weights (paper defaults).
};

/// One RFT step as logged (the reward curves).
struct RftLogRow {
  double total = 0;          ///< Mean total reward.
  double qacr = 0;           ///< Mean QACR.
  double ctar = 0;           ///< Mean CTAR.
  double fcr = 0;            ///< Mean FCR.
  double validity = 0;       ///< Share of valid completions.
  double kl = 0;             ///< Mean token KL to the reference.
  double clip_fraction = 0;  ///< Mean clip fraction.
};

/// Row as JSON (field names as in the CSV header).
inline nlohmann::json to_json(const RftLogRow& r) {
  return {{"total", r.total}, {"qacr", r.qacr}, {"ctar", r.ctar}, {"fcr", r.fcr},
          {"validity", r.validity}, {"kl", r.kl}, {"clip_fraction", r.clip_fraction}};
}

/// Row from JSON as to_json writes it.
inline RftLogRow rft_row_from_json(const nlohmann::json& j, const std::string& source) {
  core::JsonObjectReader r(j, source, "log");
  RftLogRow row;
  row.total = r.required<double>("total");
  row.qacr = r.required<double>("qacr");
  row.ctar = r.required<double>("ctar");
  row.fcr = r.required<double>("fcr");
  row.validity = r.required<double>("validity");
  row.kl = r.required<double>("kl");
  row.clip_fraction = r.required<double>("clip_fraction");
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
                         const policy::AdamW<float>& optimizer, int step, const nlohmann::json& log) {
  if (control.partial.empty()) return;
  policy::save_checkpoint(control.partial, model, &optimizer, control.fingerprint, *control.words,
                          {{"step", step}, {"log", log}});
}

// Loads a mid-stage checkpoint when there is one: the parameters, the optimizer, the step and
// the log so far. Throws FileError naming the file when it is corrupt or from another tokenizer.
inline std::optional<nlohmann::json> load_partial(const StageControl& control, policy::TransformerPolicy<float>& model,
                                                  policy::AdamW<float>& optimizer) {
  if (control.partial.empty() || !std::filesystem::exists(control.partial)) return std::nullopt;
  const auto ckpt = policy::load_checkpoint<float>(control.partial, control.fingerprint);
  if (ckpt.config != model.config()) {
    throw core::FileError(control.partial.string(), "config", "the checkpoint's policy shape differs from this run's");
  }
  model.parameters() = ckpt.parameters;
  optimizer.restore(ckpt.optimizer_step, ckpt.first_moment, ckpt.second_moment);
  return ckpt.metadata;
}

}  // namespace detail

/// SFT on `data` for options.steps steps from `model`'s parameters, with a fresh AdamW (or the
/// state of a mid-stage checkpoint). Appends the mean loss of each step to `loss_log`. Throws
/// StopRequested when the step budget runs out (after writing the mid-stage checkpoint).
inline void run_sft(policy::TransformerPolicy<float>& model, std::span<const Example> data, const SftOptions& options,
                    std::uint64_t stage_seed, const StageControl& control, std::vector<double>& loss_log) {
  if (data.empty()) throw core::InvalidArgument("run_sft: no training examples");
  policy::AdamW<float> optimizer(model.parameter_count(), {.learning_rate = options.lr, .weight_decay = options.weight_decay},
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
    const bool periodic = control.checkpoint_every > 0 && (step + 1) % control.checkpoint_every == 0;
    if ((stop || periodic) && step + 1 < options.steps) detail::save_partial(control, model, optimizer, step + 1, loss_log);
    if (stop && step + 1 < options.steps) {
      bar.finish();
      throw StopRequested(control.label + ": stopped after step " + std::to_string(step + 1) + " of " +
                          std::to_string(options.steps));
    }
  }
  bar.finish();
}

/// RFT on `data` for options.steps GRPO steps from `model`, with KL to `reference`. Each step
/// draws options.batch examples, samples options.group completions per prompt and scores each
/// with the process reward against the example's tokens and chunk (no simulator). Appends one
/// row per step to `log`; throws StopRequested as run_sft does.
inline void run_rft(policy::TransformerPolicy<float>& model, const policy::TransformerPolicy<float>& reference,
                    std::span<const Example> data, const tokenizer::FastTokenizer& tokenizer, const RftOptions& options,
                    std::uint64_t stage_seed, const StageControl& control, std::vector<RftLogRow>& log) {
  if (data.empty()) throw core::InvalidArgument("run_rft: no training examples");
  using Grpo = policy::GrpoPolicy<float>;
  Grpo::Options po;
  po.adamw = {.learning_rate = options.lr, .weight_decay = 0.0};
  po.max_grad_norm = options.max_grad_norm;
  po.min_tokens = 1;
  po.shards = options.shards;
  Grpo policy(model, po);
  const Grpo frozen(reference, po);
  reward::ProcessRewardOptions ro = options.reward;
  ro.eos_id = static_cast<core::TokenId>(model.config().eos_id());
  const reward::ProcessReward<tokenizer::FastTokenizer> reward(tokenizer, ro);
  std::vector<reward::ProcessReward<tokenizer::FastTokenizer>::Target> targets_all;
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
    for (const auto& row : (*meta).at("log")) log.push_back(rft_row_from_json(row, control.partial.string()));
  }
  const core::Rng base(stage_seed);
  std::vector<Grpo::Prompt> prompts;
  std::vector<reward::ProcessReward<tokenizer::FastTokenizer>::Target> targets;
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
                               std::span<const reward::ProcessReward<tokenizer::FastTokenizer>::Target>(targets), rng, so);
    if (!stats) throw core::InvalidArgument(control.label + ": GRPO step " + std::to_string(step) + ": " + stats.error().message);
    RftLogRow row;
    row.total = stats->mean_reward;
    for (const auto& [name, value] : stats->terms) {
      if (name == "qacr") row.qacr = value;
      if (name == "ctar") row.ctar = value;
      if (name == "fcr") row.fcr = value;
    }
    row.validity = stats->valid_rate;
    row.kl = stats->kl;
    row.clip_fraction = stats->clip_fraction;
    log.push_back(row);
    char note[48];
    std::snprintf(note, sizeof note, "reward %.3f valid %.2f", row.total, row.validity);
    bar.update(step + 1, note);
    const bool stop = detail::spend(control);
    const bool periodic = control.checkpoint_every > 0 && (step + 1) % control.checkpoint_every == 0;
    if ((stop || periodic) && step + 1 < options.steps) {
      nlohmann::json rows = nlohmann::json::array();
      for (const auto& r : log) rows.push_back(to_json(r));
      detail::save_partial(control, policy.model(), policy.optimizer(), step + 1, rows);
    }
    if (stop && step + 1 < options.steps) {
      bar.finish();
      throw StopRequested(control.label + ": stopped after step " + std::to_string(step + 1) + " of " +
                          std::to_string(options.steps));
    }
  }
  bar.finish();
  model = policy.model();
}

}  // namespace lrft::examples::trainer
