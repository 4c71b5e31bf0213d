#pragma once
/// \file
/// The experiments after pretraining, each a sequence of units run by a UnitRunner
/// (docs/experiments.md):
///
/// - multitask: "mt_sft" (SFT) and "mt_rft" (one unit per ablation, "mt_rft_no_qacr", ...),
///   both from the pretrained model, trained on all the suite's tasks and evaluated on each;
///   with --sft-then-rft also "mt_sft_rft", RFT from mt_sft.
/// - diagnosis: Plan::diagnosis_units, on the multitask data.
/// - forgetting: from one competent base (cl_sft_0, shared with the continual experiment),
///   each setting of Plan::forgetting_units learns every remaining task at once.
/// - continual: stage 0 learns the first cl_base_tasks tasks, stage j >= 1 the next task plus
///   replay of every earlier one; after each stage the model is evaluated on every task learned
///   so far. "cl_sft_j", "cl_rft_j" (and "cl_rft_no_qacr_j", ...) chain from the pretrained
///   model; "cl_sft_rft_j" trains SFT ("cl_sft_rft_j_sft", with cl_sft_j's randomness; in stage
///   0 cl_sft_0 itself) and then RFT in each stage.
#include "policy/transformer.hpp"
#include "trainer/experiment_data.hpp"
#include "trainer/options.hpp"
#include "trainer/plan.hpp"
#include "trainer/stages.hpp"
#include "trainer/unit_runner.hpp"

#include <lrft/sim.hpp>

#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace lrft::examples::trainer {

/// The experiments of one run over its prepared data, from its pretrained model; every
/// argument must outlive this object.
class Protocols {
 public:
  Protocols(const TrainerOptions& options, const Plan& plan, const ExperimentData& data,
            UnitRunner& runner, const policy::TransformerPolicy<float>& pretrained)
      : options_(&options),
        plan_(&plan),
        data_(&data),
        runner_(&runner),
        pretrained_(&pretrained) {}

  /// The multitask experiment; returns the mt_sft model (the diagnosis samples from it).
  policy::TransformerPolicy<float> multitask() {
    const auto& suite = plan_->suite();
    const auto data = data_->multitask_examples();
    auto sft =
        runner_->train_sft("mt_sft", *pretrained_, data, runner_->sft_options(options_->sft_steps));
    runner_->evaluate_unit("mt_sft", sft.model, suite, sft.log);
    for (const auto& variant : plan_->rft_variants()) {
      const auto& start = variant == kSftThenRft ? sft.model : *pretrained_;
      auto rft = runner_->train_rft("mt_" + variant, start, data,
                                    runner_->rft_options(options_->rft_steps, variant));
      runner_->evaluate_unit("mt_" + variant, rft.model, suite, rft.log);
    }
    return std::move(sft.model);
  }

  /// The diagnosis units; `sft_model` is multitask()'s result when the multitask experiment ran.
  void diagnosis(const std::optional<policy::TransformerPolicy<float>>& sft_model) {
    const auto data = data_->multitask_examples();
    for (const auto& [model_name, decode] : plan_->diagnosis_units()) {
      const auto& model = model_name == "sft" ? *sft_model : *pretrained_;
      runner_->diagnose_unit("diag_" + model_name + "_" + decode, model_name, decode, model, data);
    }
  }

  /// The forgetting experiment: every unit learns cl_demos of each task after the base stage's
  /// plus cl_replay of every base task, and is evaluated on all the suite's tasks.
  void forgetting() {
    const auto& suite = plan_->suite();
    const auto base_data = data_->stage_examples(0);
    const auto base = runner_->train_sft("cl_sft_0", *pretrained_, base_data,
                                         runner_->sft_options(options_->cl_base_sft_steps));
    runner_->evaluate_unit("fg_base", base.model, suite, base.log);
    std::vector<std::size_t> fresh;
    std::vector<std::size_t> replay;
    for (std::size_t k = 0; k < suite.size(); ++k) {
      (k < static_cast<std::size_t>(options_->cl_base_tasks) ? replay : fresh).push_back(k);
    }
    const auto data = data_->suite_examples(fresh, options_->cl_demos, replay, options_->cl_replay);
    for (const auto& u : plan_->forgetting_units()) {
      if (u.method == "sft") {
        auto trained =
            runner_->train_sft(u.unit, base.model, data, runner_->sft_options(u.sft_steps));
        runner_->evaluate_unit(u.unit, trained.model, suite, trained.log);
      } else {
        RftOptions o = runner_->rft_options(options_->forget_rft_steps, "rft");
        o.lr = u.rft_lr;
        auto trained = runner_->train_rft(u.unit, base.model, data, o);
        runner_->evaluate_unit(u.unit, trained.model, suite, trained.log);
      }
    }
  }

  /// The continual-learning experiment: every method through every stage.
  void continual() {
    const auto& suite = plan_->suite();
    std::vector<std::string> methods = {"sft"};
    for (const auto& v : plan_->rft_variants()) methods.push_back(v);
    for (const auto& method : methods) {
      policy::TransformerPolicy<float> model = *pretrained_;
      for (std::size_t stage = 0; stage < plan_->stage_count(); ++stage) {
        const auto learned = plan_->learned_tasks(stage);
        const auto data = data_->stage_examples(stage);
        const std::string unit = "cl_" + method + "_" + std::to_string(stage);
        std::vector<const sim::TaskSpec*> tasks(
            suite.begin(), suite.begin() + static_cast<std::ptrdiff_t>(learned));
        const int sft_steps = stage == 0 ? options_->cl_base_sft_steps : options_->cl_sft_steps;
        const int rft_steps = stage == 0 ? options_->cl_base_rft_steps : options_->cl_rft_steps;
        if (method == kSftThenRft) {
          // The SFT half draws what the "sft" method's stage draws, so the two differ only by
          // the RFT; in stage 0 both start from the pretrained model and it is that stage.
          const std::string sft_unit = "cl_sft_" + std::to_string(stage);
          model =
              stage == 0
                  ? runner_->train_sft(sft_unit, model, data, runner_->sft_options(sft_steps)).model
                  : runner_
                        ->train_sft(unit + "_sft", model, data, runner_->sft_options(sft_steps),
                                    sft_unit)
                        .model;
        }
        auto trained =
            method == "sft"
                ? runner_->train_sft(unit, model, data, runner_->sft_options(sft_steps))
                : runner_->train_rft(unit, model, data, runner_->rft_options(rft_steps, method));
        runner_->evaluate_unit(unit, trained.model, tasks, trained.log);
        model = std::move(trained.model);
      }
    }
  }

 private:
  const TrainerOptions* options_;
  const Plan* plan_;
  const ExperimentData* data_;
  UnitRunner* runner_;
  const policy::TransformerPolicy<float>* pretrained_;
};

}  // namespace lrft::examples::trainer
