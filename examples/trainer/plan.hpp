#pragma once
/// \file
/// What an experiment consists of, as functions of its options: the suite's tasks and the
/// pretraining mix, the methods trained with RFT, the continual-learning stages, and the
/// diagnosis and forgetting units. The protocols run these units; the results read them back.
#include "trainer/dataset.hpp"
#include "trainer/options.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/sim.hpp>

#include <cstddef>
#include <cstdint>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::examples::trainer {

/// The tasks of `suite` (the first `limit`, 0: all); throws InvalidArgument naming an unknown
/// suite.
[[nodiscard]] inline std::vector<const sim::TaskSpec*> suite_tasks(const std::string& suite,
                                                                   int limit) {
  std::vector<const sim::TaskSpec*> out;
  std::set<std::string> known;
  for (const auto& t : sim::all_tasks()) {
    known.insert(t.suite);
    if (t.suite == suite) out.push_back(&t);
  }
  if (out.empty()) {
    std::string list;
    for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
    throw core::InvalidArgument("unknown suite '" + suite + "' (known: " + list + ")");
  }
  if (limit > 0 && static_cast<std::size_t>(limit) < out.size())
    out.resize(static_cast<std::size_t>(limit));
  return out;
}

/// The pretraining tasks: "all" (every built-in task), "others" (every task outside `suite`)
/// or a comma list of task names;
/// throws InvalidArgument naming an unknown task.
[[nodiscard]] inline std::vector<const sim::TaskSpec*> pretraining_tasks(const std::string& spec,
                                                                         const std::string& suite) {
  std::vector<const sim::TaskSpec*> out;
  if (spec == "others" || spec == "all") {
    for (const auto& t : sim::all_tasks()) {
      if (spec == "all" || t.suite != suite) out.push_back(&t);
    }
    return out;
  }
  for (const auto& name : TrainerOptions::split(spec, "--pretrain-tasks")) {
    auto task = sim::find_task(name);
    if (!task)
      throw core::InvalidArgument("--pretrain-tasks: unknown task '" + name +
                                  "' (lrft sim tasks lists them)");
    out.push_back(*task);
  }
  return out;
}

/// Stable 64-bit hash of a name (for stage seeds).
[[nodiscard]] inline std::uint64_t name_hash(std::string_view name) noexcept {
  std::uint64_t h = 0x243f6a8885a308d3ULL;
  for (const char c : name) h = mix64(h ^ static_cast<unsigned char>(c));
  return h;
}

/// The method that runs SFT and then RFT from its result (--sft-then-rft).
inline constexpr const char* kSftThenRft = "sft_rft";

/// The prompts of one diagnosis batch (each with G completions).
inline constexpr int kDiagnosisPrompts = 64;

/// One setting of the forgetting experiment: its unit, method ("sft" or "rft"), the label of
/// its setting, and the SFT step count or the RFT learning rate it trains with.
struct ForgettingUnit {
  std::string unit;
  std::string method;
  std::string setting;
  int sft_steps = 0;
  double rft_lr = 0;
};

/// The units of an experiment of `options` on the tasks `suite` (suite_tasks); holds a
/// reference to `options`, which must outlive it.
class Plan {
 public:
  Plan(const TrainerOptions& options, std::vector<const sim::TaskSpec*> suite)
      : options_(&options), suite_(std::move(suite)) {}

  /// The suite's tasks, in order.
  [[nodiscard]] const std::vector<const sim::TaskSpec*>& suite() const noexcept { return suite_; }

  /// The methods trained with RFT: "rft", each ablation ("rft_no_qacr", ...), and "sft_rft"
  /// with --sft-then-rft.
  [[nodiscard]] std::vector<std::string> rft_variants() const {
    std::vector<std::string> v = {"rft"};
    for (const auto& a : options_->ablation_list()) v.push_back("rft_" + a);
    if (options_->sft_then_rft) v.emplace_back(kSftThenRft);
    return v;
  }

  /// The continual-learning stages: the base stage and one per later task.
  [[nodiscard]] std::size_t stage_count() const {
    return 1 + suite_.size() - static_cast<std::size_t>(options_->cl_base_tasks);
  }
  /// The tasks learned after `stage` (the first ones of the suite).
  [[nodiscard]] std::size_t learned_tasks(std::size_t stage) const {
    return static_cast<std::size_t>(options_->cl_base_tasks) + stage;
  }

  /// The diagnosis units as (model, decode): for the pretrained model (and the multitask SFT
  /// model when it is trained), one GRPO batch of kDiagnosisPrompts prompts x G completions
  /// from the multitask data, scored with each reward decode; the statistics of the step
  /// (rft_log_row), the model left unchanged.
  [[nodiscard]] std::vector<std::pair<std::string, std::string>> diagnosis_units() const {
    std::vector<std::pair<std::string, std::string>> units;  // (model, decode)
    for (const char* model : {"pretrained", "sft"}) {
      if (std::string(model) == "sft" && !options_->runs("multitask")) continue;
      for (const char* decode : {"strict", "pad_or_truncate"}) units.emplace_back(model, decode);
    }
    return units;
  }

  /// The forgetting units: one per SFT step count, then one per RFT learning rate.
  [[nodiscard]] std::vector<ForgettingUnit> forgetting_units() const {
    std::vector<ForgettingUnit> units;
    for (const int steps : options_->forget_sft_step_list()) {
      units.push_back(
          {"fg_sft_" + std::to_string(steps), "sft", std::to_string(steps) + " steps", steps, 0});
    }
    for (const auto& [text, lr] : options_->forget_rft_lr_list()) {
      units.push_back({"fg_rft_" + text, "rft", "lr " + text, 0, lr});
    }
    return units;
  }

 private:
  const TrainerOptions* options_;
  std::vector<const sim::TaskSpec*> suite_;
};

}  // namespace lrft::examples::trainer
