#pragma once
/// \file
/// The reference trainer's experiments (docs/experiments.md), end to end and resumable:
///
/// 1. Data (experiment_data.hpp): expert demonstrations of the pretraining tasks (by default
///    all 58 tasks of the three robots, a few episodes each, seeds disjoint from the
///    post-training ones) and of the suite's tasks; the normalizers, the FAST tokenizer and the
///    word vocabulary fitted on all of them.
/// 2. "pretrain": SFT on the pretraining mix. "eval_pretrained": the pretrained model on every
///    task of the suite.
/// 3. The experiments asked for (protocols.hpp): multitask, diagnosis, forgetting, continual.
/// 4. The results (results.hpp): results.json, the CSV files and the plots.
///
/// Each unit (unit_runner.hpp) writes a checkpoint and then its record (units/<name>.json); a
/// restarted run loads finished units and resumes the unfinished one from its mid-stage
/// checkpoint. plan.hpp names the units an experiment has.
#include "policy/transformer.hpp"
#include "trainer/dataset.hpp"
#include "trainer/experiment_data.hpp"
#include "trainer/options.hpp"
#include "trainer/plan.hpp"
#include "trainer/progress.hpp"
#include "trainer/protocols.hpp"
#include "trainer/results.hpp"
#include "trainer/run_directory.hpp"
#include "trainer/stages.hpp"
#include "trainer/unit_runner.hpp"

#include <lrft/core/errors.hpp>

#include <nlohmann/json.hpp>

#include <optional>
#include <ostream>
#include <string>
#include <utility>

namespace lrft::examples::trainer {

/// Runs the experiments of `options` in `flags.out`; returns results.json's content.
class Experiment {
 public:
  /// Prepares a run; nothing is written until run().
  Experiment(TrainerOptions options, RunFlags flags, std::ostream& log)
      : options_(std::move(options)),
        flags_(std::move(flags)),
        reporter_(log, flags_.quiet, flags_.progress),
        dir_(flags_.out) {}

  /// Runs every unit not finished yet and writes results.json, the CSV files and the plots.
  /// Throws StopRequested when --stop-after-steps ran out (rerun to continue), FileError for a
  /// bad file in the run directory, InvalidArgument for unknown suites or tasks.
  nlohmann::json run() {
    const Plan plan(options_, suite_tasks(options_.suite, options_.tasks));
    const auto pretrain = pretraining_tasks(options_.pretrain_tasks, options_.suite);
    if (options_.runs("continual") &&
        static_cast<std::size_t>(options_.cl_base_tasks) >= plan.suite().size()) {
      throw core::InvalidArgument("--cl-base-tasks " + std::to_string(options_.cl_base_tasks) +
                                  " leaves no task to learn after the base stage (the suite has " +
                                  std::to_string(plan.suite().size()) + ")");
    }
    dir_.check_options(options_.to_json());
    const ExperimentData data(options_, plan.suite(), pretrain, dir_, reporter_);
    UnitRunner runner(options_, data, dir_, reporter_, flags_.stop_after_steps);

    const policy::TransformerPolicy<float> initial(data.config(), mix64(options_.seed ^ 0x1417ULL));
    const auto pretrained = runner
                                .train_sft("pretrain", initial, data.pretrain_examples(),
                                           runner.sft_options(options_.pretrain_steps))
                                .model;
    runner.set_pretrained(pretrained);
    runner.evaluate_unit("eval_pretrained", pretrained, plan.suite());

    Protocols protocols(options_, plan, data, runner, pretrained);
    std::optional<policy::TransformerPolicy<float>> mt_sft_model;
    if (options_.runs("multitask")) mt_sft_model = protocols.multitask();
    if (options_.runs("diagnosis")) protocols.diagnosis(mt_sft_model);
    if (options_.runs("forgetting")) protocols.forgetting();
    if (options_.runs("continual")) protocols.continual();

    nlohmann::json results = assemble_results(options_, plan, runner.records());
    write_results(dir_.root(), options_.suite, plan.suite(), results);
    return results;
  }

  /// The run directory.
  [[nodiscard]] const RunDirectory& directory() const noexcept { return dir_; }

 private:
  TrainerOptions options_;
  RunFlags flags_;
  Reporter reporter_;
  RunDirectory dir_;
};

}  // namespace lrft::examples::trainer
