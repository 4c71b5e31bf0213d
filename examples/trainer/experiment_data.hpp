#pragma once
/// \file
/// The data of an experiment, prepared once per run: expert demonstrations of the pretraining
/// tasks and of the suite's tasks, the normalizers, the FAST tokenizer and the word vocabulary
/// fitted on all of them, the policy's shape, and the tokenized examples every unit trains on.
/// Each file is written to the run directory the first time and read back on a restart.
#include "policy/checkpoint.hpp"
#include "policy/config.hpp"
#include "policy/format_mask.hpp"
#include "policy/word_vocabulary.hpp"
#include "trainer/dataset.hpp"
#include "trainer/options.hpp"
#include "trainer/progress.hpp"
#include "trainer/run_directory.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/sim.hpp>
#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/format_constraint.hpp>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace lrft::examples::trainer {

/// Everything the units of one run share, built from the run's options and tasks.
class ExperimentData {
 public:
  /// Records the demonstrations (or loads them, throwing FileError when the run directory's do
  /// not match `options`), fits or loads the normalizers and the tokenizer, builds the word
  /// vocabulary, the policy config and the examples. `suite` and `pretrain` are the tasks of
  /// suite_tasks and pretraining_tasks; `options` must outlive this object.
  ExperimentData(const TrainerOptions& options, std::vector<const sim::TaskSpec*> suite,
                 const std::vector<const sim::TaskSpec*>& pretrain, const RunDirectory& dir,
                 const Reporter& reporter)
      : options_(&options), suite_(std::move(suite)) {
    prepare(pretrain, dir, reporter);
  }

  /// The suite's tasks, in order.
  [[nodiscard]] const std::vector<const sim::TaskSpec*>& suite() const noexcept { return suite_; }
  /// The state and action normalizers of every robot.
  [[nodiscard]] const Normalizers& normalizers() const noexcept { return normalizers_; }
  /// The FAST tokenizer.
  [[nodiscard]] const tokenizer::FastTokenizer& tokenizer() const { return *tokenizer_; }
  /// The FAST format constraint every method samples under (--constrained), or null.
  [[nodiscard]] const policy::FormatConstraintPtr& constraint() const noexcept {
    return constraint_;
  }
  /// The tokenizer's fingerprint, stored in every checkpoint.
  [[nodiscard]] const std::string& fingerprint() const noexcept { return fingerprint_; }
  /// The instructions' word vocabulary.
  [[nodiscard]] const policy::WordVocabulary& words() const noexcept { return words_; }
  /// The policy's shape.
  [[nodiscard]] const policy::PolicyConfig& config() const noexcept { return config_; }
  /// The pretraining mix.
  [[nodiscard]] const std::vector<Example>& pretrain_examples() const noexcept {
    return pretrain_examples_;
  }

  /// Examples of suite tasks `tasks`, demos [0, demos) each, plus [0, replay) of `replay_tasks`.
  [[nodiscard]] std::vector<Example> suite_examples(const std::vector<std::size_t>& tasks,
                                                    int demos,
                                                    const std::vector<std::size_t>& replay_tasks,
                                                    int replay) const {
    std::vector<Example> out;
    auto add = [&](std::size_t k, int n) {
      const auto& list = suite_demo_examples_.at(suite_[k]->name);
      for (int i = 0; i < n && i < static_cast<int>(list.size()); ++i) {
        for (const auto& e : list[static_cast<std::size_t>(i)]) out.push_back(e);
      }
    };
    for (const std::size_t k : tasks) add(k, demos);
    for (const std::size_t k : replay_tasks) add(k, replay);
    return out;
  }

  /// The multitask data: `demos` demonstrations of every task of the suite.
  [[nodiscard]] std::vector<Example> multitask_examples() const {
    std::vector<std::size_t> all(suite_.size());
    for (std::size_t k = 0; k < all.size(); ++k) all[k] = k;
    return suite_examples(all, options_->demos, {}, 0);
  }

  /// The data of continual-learning stage `stage`: stage 0 the base tasks (cl_base_demos each),
  /// stage j >= 1 its new task (cl_demos) plus cl_replay of every earlier task.
  [[nodiscard]] std::vector<Example> stage_examples(std::size_t stage) const {
    const auto base = static_cast<std::size_t>(options_->cl_base_tasks);
    if (stage == 0) {
      std::vector<std::size_t> tasks(base);
      for (std::size_t k = 0; k < base; ++k) tasks[k] = k;
      return suite_examples(tasks, options_->cl_base_demos, {}, 0);
    }
    const std::size_t task = base + stage - 1;
    std::vector<std::size_t> earlier(task);
    for (std::size_t k = 0; k < task; ++k) earlier[k] = k;
    return suite_examples({task}, options_->cl_demos, earlier, options_->cl_replay);
  }

 private:
  // Pretraining demonstrations use episode indices from kPretrainIndex on, so that where the
  // pretraining mix includes the suite's tasks they never repeat a post-training demonstration.
  static constexpr std::uint64_t kPretrainIndex = 1000;

  void prepare(const std::vector<const sim::TaskSpec*>& pretrain, const RunDirectory& dir,
               const Reporter& reporter) {
    const TrainerOptions& options = *options_;
    std::vector<std::pair<const sim::TaskSpec*, std::uint64_t>> wanted;
    for (const auto* t : pretrain) {
      for (int i = 0; i < options.pretrain_demos; ++i)
        wanted.emplace_back(t, kPretrainIndex + static_cast<std::uint64_t>(i));
    }
    // The multi-task data (multitask, diagnosis) and the staged data (continual, forgetting).
    const bool all_tasks = options.runs("multitask") || options.runs("diagnosis");
    const bool staged = options.runs("continual") || options.runs("forgetting");
    const int suite_demos =
        std::max({all_tasks ? options.demos : 0,
                  staged ? std::max(options.cl_base_demos, options.cl_demos) : 0,
                  staged ? options.cl_replay : 0});
    for (const auto* t : suite_) {
      for (int i = 0; i < suite_demos; ++i) wanted.emplace_back(t, static_cast<std::uint64_t>(i));
    }
    std::vector<Demo> demos;
    if (std::filesystem::exists(dir.demos())) {
      demos = load_demos(dir.demos());
      bool match = demos.size() == wanted.size();
      for (std::size_t i = 0; match && i < wanted.size(); ++i) {
        match = demos[i].task == wanted[i].first->name &&
                demos[i].seed ==
                    episode_seed(options.seed, wanted[i].first->name, wanted[i].second, false);
      }
      if (!match) {
        throw core::FileError(dir.demos().string(), "episodes",
                              "does not hold the demonstrations of this run's options");
      }
      reporter.say("demonstrations: loaded " + std::to_string(demos.size()) + " episodes from " +
                   dir.demos().string());
    } else {
      for (const auto& [t, index] : wanted) {
        demos.push_back(
            record_demo(*t, episode_seed(options.seed, t->name, index, false), options.noise));
      }
      save_demos(dir.demos(), demos);
      reporter.say("demonstrations: recorded " + std::to_string(demos.size()) + " expert episodes");
    }
    std::vector<const sim::TaskSpec*> order = pretrain;
    for (const auto* t : suite_) {
      if (std::find(order.begin(), order.end(), t) == order.end()) order.push_back(t);
    }
    std::vector<const Demo*> pre;
    std::map<std::string, std::vector<const Demo*>> by_task;
    for (std::size_t i = 0; i < demos.size(); ++i) {
      if (wanted[i].second >= kPretrainIndex) {
        pre.push_back(&demos[i]);
      } else {
        by_task[demos[i].task].push_back(&demos[i]);
      }
    }

    if (std::filesystem::exists(dir.normalizers())) {
      normalizers_ = Normalizers::from_json(core::read_json_file(dir.normalizers()),
                                            dir.normalizers().string());
    } else {
      normalizers_ = Normalizers::fit(demos);
      core::write_json_file(dir.normalizers(), normalizers_.to_json());
    }
    std::vector<const Demo*> all;
    for (const Demo& d : demos) all.push_back(&d);
    if (std::filesystem::exists(dir.tokenizer() / "tokenizer.json")) {
      tokenizer_ = tokenizer::FastTokenizer::load(dir.tokenizer());
    } else {
      const auto chunks =
          demo_chunks(all, options.horizon, static_cast<std::size_t>(options.stride), normalizers_);
      tokenizer::FastFitOptions fit;
      fit.vocab_size = static_cast<std::size_t>(options.vocab);
      fit.scale = {options.scale};
      fit.threads = 1;
      tokenizer_ = tokenizer::FastTokenizer::fit(chunks, fit);
      // Four files: written as one folder, so that a run killed between them refits.
      dir.write_directory(dir.tokenizer(),
                          [&](const std::filesystem::path& folder) { tokenizer_->save(folder); });
    }
    fingerprint_ = policy::fingerprint(core::read_file(dir.tokenizer() / "tokenizer.json"));

    std::vector<std::string> instructions;
    for (const auto* t : order) {
      for (const auto& v : t->variants) instructions.push_back(v.instruction);
    }
    words_ = policy::WordVocabulary::build(instructions);
    Index max_words = 1;
    for (const auto& text : instructions) {
      max_words = std::max<Index>(max_words,
                                  static_cast<Index>(policy::WordVocabulary::split(text).size()));
    }
    config_.action_vocab = static_cast<Index>(tokenizer_->vocab_size());
    config_.word_vocab = words_.size();
    config_.state_dim = static_cast<Index>(kStateDim);
    config_.state_tokens = 1;
    config_.max_words = max_words;
    config_.d_model = options.d_model;
    config_.layers = options.layers;
    config_.heads = options.heads;
    config_.d_ff = options.d_ff;
    config_.context = 1 + max_words + 256;  // provisional, for building the examples
    const core::TokenId eos = static_cast<core::TokenId>(config_.eos_id());
    auto examples_of = [&](const std::vector<const Demo*>& list) {
      return make_examples(list, options.horizon, static_cast<std::size_t>(options.stride),
                           normalizers_, *tokenizer_, words_, eos, 256);
    };
    pretrain_examples_ = examples_of(pre);
    for (const auto* t : suite_) {
      for (const Demo* d : by_task[t->name]) {
        auto ex = examples_of({d});
        suite_demo_examples_[t->name].push_back(std::move(ex));
      }
    }
    std::size_t longest = 1;
    for (const auto& e : pretrain_examples_) longest = std::max(longest, e.target.size());
    for (const auto& [name, list] : suite_demo_examples_) {
      for (const auto& demo : list) {
        for (const auto& e : demo) longest = std::max(longest, e.target.size());
      }
    }
    config_.context = config_.prefix_length() + static_cast<Index>(longest) + 8;
    config_.validate();
    if (options.constrained) {
      // Every method samples under the FAST format constraint alike (RFT and evaluation).
      constraint_ = std::make_shared<const tokenizer::FormatConstraint>(
          *tokenizer_, core::ChunkShape{options.horizon, static_cast<Index>(kActionDim)},
          tokenizer::FormatConstraintOptions{.eos_id = eos});
    }
    reporter.say("data: " + std::to_string(pretrain_examples_.size()) +
                 " pretraining chunks over " + std::to_string(pretrain.size()) +
                 " tasks; FAST vocabulary " + std::to_string(tokenizer_->vocab_size()) +
                 ", longest chunk " + std::to_string(longest) +
                 " tokens (eos included); policy context " + std::to_string(config_.context));
  }

  const TrainerOptions* options_;
  std::vector<const sim::TaskSpec*> suite_;
  Normalizers normalizers_;
  std::optional<tokenizer::FastTokenizer> tokenizer_;
  policy::FormatConstraintPtr constraint_;
  std::string fingerprint_;
  policy::WordVocabulary words_;
  policy::PolicyConfig config_;
  std::vector<Example> pretrain_examples_;
  std::map<std::string, std::vector<std::vector<Example>>> suite_demo_examples_;
};

}  // namespace lrft::examples::trainer
