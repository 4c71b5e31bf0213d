#pragma once
/// \file
/// The reference trainer's experiments (docs/experiments.md), end to end and resumable:
///
/// 1. Data: expert demonstrations of the pretraining tasks (by default all 58 tasks of the three
///    robots, a few episodes each, seeds disjoint from the post-training ones) and of the suite's
///    tasks; the normalizers, the FAST tokenizer and the word vocabulary fitted on all of them.
/// 2. "pretrain": SFT on the pretraining mix. "eval_pretrained": the pretrained model on every
///    task of the suite.
/// 3. Multi-task: "mt_sft" (SFT) and "mt_rft" (GRPO with the process reward; one unit per
///    ablation, "mt_rft_no_qacr", ...), both from the pretrained checkpoint, trained on all the
///    suite's tasks and evaluated on each; with --sft-then-rft also "mt_sft_rft", RFT from mt_sft.
/// 4. Continual learning: stage 0 learns the first cl_base_tasks tasks (cl_base_demos each),
///    stage j >= 1 the next task (cl_demos) plus cl_replay demonstrations of every earlier task;
///    after each stage the model is evaluated on every task learned so far: the success matrix.
///    "cl_sft_j", "cl_rft_j" (and "cl_rft_no_qacr_j", ...) chain from the pretrained checkpoint;
///    "cl_sft_rft_j" trains SFT ("cl_sft_rft_j_sft", with cl_sft_j's randomness; in stage 0
///    cl_sft_0 itself) and then RFT in each stage.
///
/// Each unit writes a checkpoint and then its record (units/<name>.json); a restarted run loads
/// finished units and resumes the unfinished one from its mid-stage checkpoint.
#include "policy/checkpoint.hpp"
#include "policy/config.hpp"
#include "policy/transformer.hpp"
#include "policy/word_vocabulary.hpp"
#include "trainer/dataset.hpp"
#include "trainer/evaluate.hpp"
#include "trainer/options.hpp"
#include "trainer/plot.hpp"
#include "trainer/run_directory.hpp"
#include "trainer/stages.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/metrics/continual.hpp>
#include <lrft/sim.hpp>
#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/format_constraint.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <optional>
#include <ostream>
#include <set>
#include <sstream>
#include <string>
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

/// Runs the experiments of `options` in `flags.out`; returns results.json's content.
class Experiment {
 public:
  /// Prepares a run; nothing is written until run().
  Experiment(TrainerOptions options, RunFlags flags, std::ostream& log)
      : options_(std::move(options)),
        flags_(std::move(flags)),
        log_(&log),
        dir_(flags_.out),
        budget_(flags_.stop_after_steps) {}

  /// Runs every unit not finished yet and writes results.json, the CSV files and the plots.
  /// Throws StopRequested when --stop-after-steps ran out (rerun to continue), FileError for a
  /// bad file in the run directory, InvalidArgument for unknown suites or tasks.
  nlohmann::json run() {
    suite_ = suite_tasks(options_.suite, options_.tasks);
    pretrain_ = pretraining_tasks(options_.pretrain_tasks, options_.suite);
    if (options_.runs("continual") &&
        static_cast<std::size_t>(options_.cl_base_tasks) >= suite_.size()) {
      throw core::InvalidArgument("--cl-base-tasks " + std::to_string(options_.cl_base_tasks) +
                                  " leaves no task to learn after the base stage (the suite has " +
                                  std::to_string(suite_.size()) + ")");
    }
    dir_.check_options(options_.to_json());
    prepare_data();

    const policy::TransformerPolicy<float> initial(config_, mix64(options_.seed ^ 0x1417ULL));
    SftOptions pre = sft_options(options_.pretrain_steps);
    pretrained_ = train_sft("pretrain", initial, pretrain_examples_, pre).model;
    evaluate_unit("eval_pretrained", pretrained_, suite_);

    std::optional<policy::TransformerPolicy<float>> mt_sft_model;
    if (options_.runs("multitask")) {
      std::vector<std::size_t> all(suite_.size());
      for (std::size_t k = 0; k < all.size(); ++k) all[k] = k;
      const auto data = suite_examples(all, options_.demos, {}, 0);
      auto sft = train_sft("mt_sft", pretrained_, data, sft_options(options_.sft_steps));
      evaluate_unit("mt_sft", sft.model, suite_, sft.log);
      mt_sft_model = sft.model;
      for (const auto& variant : rft_variants()) {
        const auto& start = variant == kSftThenRft ? sft.model : pretrained_;
        auto rft =
            train_rft("mt_" + variant, start, data, rft_options(options_.rft_steps, variant));
        evaluate_unit("mt_" + variant, rft.model, suite_, rft.log);
      }
    }
    if (options_.runs("diagnosis")) diagnose(mt_sft_model);
    if (options_.runs("forgetting")) forgetting();
    if (options_.runs("continual")) {
      std::vector<std::string> methods = {"sft"};
      for (const auto& v : rft_variants()) methods.push_back(v);
      for (const auto& method : methods) {
        policy::TransformerPolicy<float> model = pretrained_;
        for (std::size_t stage = 0; stage < stage_count(); ++stage) {
          const auto learned = learned_tasks(stage);
          const auto data = stage_examples(stage);
          const std::string unit = "cl_" + method + "_" + std::to_string(stage);
          std::vector<const sim::TaskSpec*> tasks(
              suite_.begin(), suite_.begin() + static_cast<std::ptrdiff_t>(learned));
          const int sft_steps = stage == 0 ? options_.cl_base_sft_steps : options_.cl_sft_steps;
          const int rft_steps = stage == 0 ? options_.cl_base_rft_steps : options_.cl_rft_steps;
          if (method == kSftThenRft) {
            // The SFT half draws what the "sft" method's stage draws, so the two differ only by
            // the RFT; in stage 0 both start from the pretrained model and it is that stage.
            const std::string sft_unit = "cl_sft_" + std::to_string(stage);
            model =
                stage == 0
                    ? train_sft(sft_unit, model, data, sft_options(sft_steps)).model
                    : train_sft(unit + "_sft", model, data, sft_options(sft_steps), sft_unit).model;
          }
          auto trained = method == "sft"
                             ? train_sft(unit, model, data, sft_options(sft_steps))
                             : train_rft(unit, model, data, rft_options(rft_steps, method));
          evaluate_unit(unit, trained.model, tasks, trained.log);
          model = std::move(trained.model);
        }
      }
    }
    nlohmann::json results = assemble();
    write_outputs(results);
    return results;
  }

  /// The run directory.
  [[nodiscard]] const RunDirectory& directory() const noexcept { return dir_; }

 private:
  struct Trained {
    policy::TransformerPolicy<float> model;
    nlohmann::json log;
  };

  void say(const std::string& line) const {
    if (!flags_.quiet) *log_ << line << std::endl;
  }
  [[nodiscard]] bool bars() const {
    return flags_.progress && !flags_.quiet && Progress::terminal();
  }

  // The method that runs SFT and then RFT from its result (--sft-then-rft).
  static constexpr const char* kSftThenRft = "sft_rft";

  // The methods trained with RFT: "rft", each ablation, and "sft_rft" when asked for.
  [[nodiscard]] std::vector<std::string> rft_variants() const {
    std::vector<std::string> v = {"rft"};
    for (const auto& a : options_.ablation_list()) v.push_back("rft_" + a);
    if (options_.sft_then_rft) v.emplace_back(kSftThenRft);
    return v;
  }

  [[nodiscard]] std::size_t stage_count() const {
    return 1 + suite_.size() - static_cast<std::size_t>(options_.cl_base_tasks);
  }
  [[nodiscard]] std::size_t learned_tasks(std::size_t stage) const {
    return static_cast<std::size_t>(options_.cl_base_tasks) + stage;
  }

  [[nodiscard]] SftOptions sft_options(int steps) const {
    SftOptions o;
    o.steps = steps;
    o.batch = options_.batch;
    o.lr = options_.lr;
    o.warmup = std::min(20, steps / 5);
    o.shards = options_.shards;
    return o;
  }

  [[nodiscard]] RftOptions rft_options(int steps, const std::string& variant) const {
    RftOptions o;
    o.steps = steps;
    o.batch = options_.rft_batch;
    o.group = options_.group;
    o.temperature = options_.temperature;
    o.iterations = options_.iterations;
    o.lr = options_.rft_lr;
    o.kl = options_.kl;
    o.shards = options_.shards;
    o.reward.alpha = options_.alpha;
    o.reward.beta = options_.beta;
    o.reward.omega = options_.omega;
    o.reward.lambda = options_.lambda;
    o.reward.decode = reward::reward_decode_from_string(options_.reward_decode);
    o.constraint = constraint_;
    // Ablations set one weight to 0: without QACR omega = 0 (r = CTAR + lambda FCR), without
    // CTAR omega = 1 (r = QACR + lambda FCR), without FCR lambda = 0; the others keep theirs.
    if (variant == "rft_no_qacr") o.reward.omega = 0.0;
    if (variant == "rft_no_ctar") o.reward.omega = 1.0;
    if (variant == "rft_no_fcr") o.reward.lambda = 0.0;
    return o;
  }

  // --- diagnosis ----------------------------------------------------------------------------

  // The prompts and completions of one diagnosis batch (the 64 x 8).
  static constexpr int kDiagnosisPrompts = 64;

  // The diagnosis units: for the pretrained model (and the multitask SFT model when it was
  // trained), one GRPO batch of 64 prompts x G completions from the multitask data, scored with
  // each reward decode; the statistics of the step (rft_log_row), the model left unchanged.
  [[nodiscard]] std::vector<std::pair<std::string, std::string>> diagnosis_units() const {
    std::vector<std::pair<std::string, std::string>> units;  // (model, decode)
    for (const char* model : {"pretrained", "sft"}) {
      if (std::string(model) == "sft" && !options_.runs("multitask")) continue;
      for (const char* decode : {"strict", "pad_or_truncate"}) units.emplace_back(model, decode);
    }
    return units;
  }

  void diagnose(const std::optional<policy::TransformerPolicy<float>>& sft_model) {
    std::vector<std::size_t> all(suite_.size());
    for (std::size_t k = 0; k < all.size(); ++k) all[k] = k;
    const auto data = suite_examples(all, options_.demos, {}, 0);
    for (const auto& [model_name, decode] : diagnosis_units()) {
      const std::string unit = "diag_" + model_name + "_" + decode;
      if (auto record = dir_.load_unit(unit)) {
        records_[unit] = *record;
        continue;
      }
      const auto& model = model_name == "sft" ? *sft_model : pretrained_;
      RftOptions o = rft_options(1, "rft");
      o.batch = kDiagnosisPrompts;
      o.reward.decode = reward::reward_decode_from_string(decode);
      policy::TransformerPolicy<float> copy = model;
      std::vector<RftLogRow> rows;
      // Seeded by the model alone, so both decodes score the same completions.
      run_rft(copy, model, data, *tokenizer_, o,
              mix64(options_.seed ^ name_hash("diag_" + model_name)), StageControl{}, rows);
      const nlohmann::json row = to_json(rows.at(0));
      say(unit + ": validity " + std::to_string(rows[0].validity).substr(0, 5) +
          ", validity explains " + std::to_string(rows[0].validity_explained).substr(0, 5) +
          " of the within-group reward variance");
      nlohmann::json record = {
          {"unit", unit}, {"model", model_name}, {"decode", decode}, {"stats", row}};
      dir_.save_unit(unit, record);
      records_[unit] = record;
    }
  }

  // --- forgetting ---------------------------------------------------------------------------

  // One setting of the forgetting experiment: its unit, method ("sft" or "rft"), the label of
  // its setting, and the SFT step count or the RFT learning rate it trains with.
  struct ForgettingUnit {
    std::string unit;
    std::string method;
    std::string setting;
    int sft_steps = 0;
    double rft_lr = 0;
  };

  // The forgetting units: one per SFT step count, then one per RFT learning rate.
  [[nodiscard]] std::vector<ForgettingUnit> forgetting_units() const {
    std::vector<ForgettingUnit> units;
    for (const int steps : options_.forget_sft_step_list()) {
      units.push_back(
          {"fg_sft_" + std::to_string(steps), "sft", std::to_string(steps) + " steps", steps, 0});
    }
    for (const auto& [text, lr] : options_.forget_rft_lr_list()) {
      units.push_back({"fg_rft_" + text, "rft", "lr " + text, 0, lr});
    }
    return units;
  }

  // From one competent base (cl_sft_0: SFT on the base stage's tasks, shared with the continual
  // experiment), each method learns every remaining task at once (cl_demos each plus cl_replay
  // of every base task); every unit is evaluated on all the suite's tasks.
  void forgetting() {
    const auto base_data = stage_examples(0);
    const auto base =
        train_sft("cl_sft_0", pretrained_, base_data, sft_options(options_.cl_base_sft_steps));
    evaluate_unit("fg_base", base.model, suite_, base.log);
    std::vector<std::size_t> fresh;
    std::vector<std::size_t> replay;
    for (std::size_t k = 0; k < suite_.size(); ++k) {
      (k < static_cast<std::size_t>(options_.cl_base_tasks) ? replay : fresh).push_back(k);
    }
    const auto data = suite_examples(fresh, options_.cl_demos, replay, options_.cl_replay);
    for (const auto& u : forgetting_units()) {
      if (u.method == "sft") {
        auto trained = train_sft(u.unit, base.model, data, sft_options(u.sft_steps));
        evaluate_unit(u.unit, trained.model, suite_, trained.log);
      } else {
        RftOptions o = rft_options(options_.forget_rft_steps, "rft");
        o.lr = u.rft_lr;
        auto trained = train_rft(u.unit, base.model, data, o);
        evaluate_unit(u.unit, trained.model, suite_, trained.log);
      }
    }
  }

  // Mean success over the base tasks and over the new ones of a forgetting unit.
  [[nodiscard]] std::pair<double, double> base_and_new_success(const std::string& unit) const {
    const auto r = rates(unit);
    double base = 0;
    double fresh = 0;
    const auto n_base = static_cast<std::size_t>(options_.cl_base_tasks);
    for (std::size_t k = 0; k < suite_.size(); ++k)
      (k < n_base ? base : fresh) += r.at(suite_[k]->name);
    return {base / static_cast<double>(n_base),
            fresh / static_cast<double>(suite_.size() - n_base)};
  }

  // --- data ---------------------------------------------------------------------------------

  // Pretraining demonstrations use episode indices from kPretrainIndex on, so that where the
  // pretraining mix includes the suite's tasks they never repeat a post-training demonstration.
  static constexpr std::uint64_t kPretrainIndex = 1000;

  void prepare_data() {
    std::vector<std::pair<const sim::TaskSpec*, std::uint64_t>> wanted;
    for (const auto* t : pretrain_) {
      for (int i = 0; i < options_.pretrain_demos; ++i)
        wanted.emplace_back(t, kPretrainIndex + static_cast<std::uint64_t>(i));
    }
    // The multi-task data (multitask, diagnosis) and the staged data (continual, forgetting).
    const bool all_tasks = options_.runs("multitask") || options_.runs("diagnosis");
    const bool staged = options_.runs("continual") || options_.runs("forgetting");
    const int suite_demos =
        std::max({all_tasks ? options_.demos : 0,
                  staged ? std::max(options_.cl_base_demos, options_.cl_demos) : 0,
                  staged ? options_.cl_replay : 0});
    for (const auto* t : suite_) {
      for (int i = 0; i < suite_demos; ++i) wanted.emplace_back(t, static_cast<std::uint64_t>(i));
    }
    if (std::filesystem::exists(dir_.demos())) {
      demos_ = load_demos(dir_.demos());
      bool match = demos_.size() == wanted.size();
      for (std::size_t i = 0; match && i < wanted.size(); ++i) {
        match = demos_[i].task == wanted[i].first->name &&
                demos_[i].seed ==
                    episode_seed(options_.seed, wanted[i].first->name, wanted[i].second, false);
      }
      if (!match) {
        throw core::FileError(dir_.demos().string(), "episodes",
                              "does not hold the demonstrations of this run's options");
      }
      say("demonstrations: loaded " + std::to_string(demos_.size()) + " episodes from " +
          dir_.demos().string());
    } else {
      for (const auto& [t, index] : wanted) {
        demos_.push_back(
            record_demo(*t, episode_seed(options_.seed, t->name, index, false), options_.noise));
      }
      save_demos(dir_.demos(), demos_);
      say("demonstrations: recorded " + std::to_string(demos_.size()) + " expert episodes");
    }
    std::vector<const sim::TaskSpec*> order = pretrain_;
    for (const auto* t : suite_) {
      if (std::find(order.begin(), order.end(), t) == order.end()) order.push_back(t);
    }
    std::vector<const Demo*> pre;
    for (std::size_t i = 0; i < demos_.size(); ++i) {
      if (wanted[i].second >= kPretrainIndex) {
        pre.push_back(&demos_[i]);
      } else {
        by_task_[demos_[i].task].push_back(&demos_[i]);
      }
    }

    if (std::filesystem::exists(dir_.normalizers())) {
      normalizers_ = Normalizers::from_json(core::read_json_file(dir_.normalizers()),
                                            dir_.normalizers().string());
    } else {
      normalizers_ = Normalizers::fit(demos_);
      core::write_json_file(dir_.normalizers(), normalizers_.to_json());
    }
    std::vector<const Demo*> all;
    for (const Demo& d : demos_) all.push_back(&d);
    if (std::filesystem::exists(dir_.tokenizer() / "tokenizer.json")) {
      tokenizer_ = tokenizer::FastTokenizer::load(dir_.tokenizer());
    } else {
      const auto chunks = demo_chunks(all, options_.horizon,
                                      static_cast<std::size_t>(options_.stride), normalizers_);
      tokenizer::FastFitOptions fit;
      fit.vocab_size = static_cast<std::size_t>(options_.vocab);
      fit.scale = {options_.scale};
      fit.threads = 1;
      tokenizer_ = tokenizer::FastTokenizer::fit(chunks, fit);
      tokenizer_->save(dir_.tokenizer());
    }
    fingerprint_ = policy::fingerprint(core::read_text_file(dir_.tokenizer() / "tokenizer.json"));

    std::vector<std::string> instructions;
    std::vector<const sim::TaskSpec*> involved = order;
    for (const auto* t : involved) {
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
    config_.d_model = options_.d_model;
    config_.layers = options_.layers;
    config_.heads = options_.heads;
    config_.d_ff = options_.d_ff;
    config_.context = 1 + max_words + 256;  // provisional, for building the examples
    const core::TokenId eos = static_cast<core::TokenId>(config_.eos_id());
    auto examples_of = [&](const std::vector<const Demo*>& demos) {
      return make_examples(demos, options_.horizon, static_cast<std::size_t>(options_.stride),
                           normalizers_, *tokenizer_, words_, eos, 256);
    };
    pretrain_examples_ = examples_of(pre);
    for (const auto* t : suite_) {
      for (const Demo* d : by_task_[t->name]) {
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
    if (options_.constrained) {
      // Every method samples under the FAST format constraint alike (RFT and evaluation).
      constraint_ = std::make_shared<const tokenizer::FormatConstraint>(
          *tokenizer_, core::ChunkShape{options_.horizon, static_cast<Index>(kActionDim)},
          tokenizer::FormatConstraintOptions{.eos_id = eos});
    }
    say("data: " + std::to_string(pretrain_examples_.size()) + " pretraining chunks over " +
        std::to_string(pretrain_.size()) + " tasks; FAST vocabulary " +
        std::to_string(tokenizer_->vocab_size()) + ", longest chunk " + std::to_string(longest) +
        " tokens (eos included); policy context " + std::to_string(config_.context));
  }

  // Examples of suite tasks `tasks`, demos [0, demos) each, plus [0, replay) of `replay_tasks`.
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

  [[nodiscard]] std::vector<Example> stage_examples(std::size_t stage) const {
    const auto base = static_cast<std::size_t>(options_.cl_base_tasks);
    if (stage == 0) {
      std::vector<std::size_t> tasks(base);
      for (std::size_t k = 0; k < base; ++k) tasks[k] = k;
      return suite_examples(tasks, options_.cl_base_demos, {}, 0);
    }
    const std::size_t task = base + stage - 1;
    std::vector<std::size_t> earlier(task);
    for (std::size_t k = 0; k < task; ++k) earlier[k] = k;
    return suite_examples({task}, options_.cl_demos, earlier, options_.cl_replay);
  }

  // --- units --------------------------------------------------------------------------------

  [[nodiscard]] StageControl control(const std::string& unit) {
    StageControl c;
    c.partial = dir_.partial(unit);
    c.checkpoint_every = options_.checkpoint_every;
    c.step_budget = &budget_;
    c.fingerprint = fingerprint_;
    c.words = &words_;
    c.progress = bars();
    c.label = unit;
    return c;
  }

  // A finished unit's checkpoint, if any: the model and the training log.
  [[nodiscard]] std::optional<Trained> load_trained(const std::string& unit) const {
    const auto path = dir_.checkpoint(unit);
    if (!std::filesystem::exists(path)) return std::nullopt;
    auto ckpt = policy::load_checkpoint<float>(path, fingerprint_);
    if (ckpt.config != config_)
      throw core::FileError(path.string(), "config",
                            "the checkpoint's policy shape differs from this run's");
    if (!ckpt.metadata.contains("log"))
      throw core::FileError(path.string(), "metadata.log", "missing");
    return Trained{ckpt.policy(), ckpt.metadata.at("log")};
  }

  void save_trained(const std::string& unit, const Trained& t) {
    policy::save_checkpoint(dir_.checkpoint(unit), t.model,
                            static_cast<const policy::AdamW<float>*>(nullptr), fingerprint_, words_,
                            {{"unit", unit}, {"log", t.log}});
    std::error_code ec;
    std::filesystem::remove(dir_.partial(unit), ec);
  }

  // SFT as `unit`, its randomness drawn from the name `seed_unit` (default: the unit itself).
  Trained train_sft(const std::string& unit, const policy::TransformerPolicy<float>& start,
                    const std::vector<Example>& data, const SftOptions& o,
                    const std::string& seed_unit = {}) {
    if (auto done = load_trained(unit)) return std::move(*done);
    say(unit + ": SFT, " + std::to_string(o.steps) + " steps on " + std::to_string(data.size()) +
        " chunks");
    Trained t{start, nlohmann::json::array()};
    std::vector<double> losses;
    run_sft(t.model, data, o,
            mix64(options_.seed ^ name_hash(seed_unit.empty() ? unit : seed_unit)), control(unit),
            losses);
    t.log = losses;
    save_trained(unit, t);
    return t;
  }

  Trained train_rft(const std::string& unit, const policy::TransformerPolicy<float>& start,
                    const std::vector<Example>& data, const RftOptions& o) {
    if (auto done = load_trained(unit)) return std::move(*done);
    say(unit + ": RFT, " + std::to_string(o.steps) + " GRPO steps (B " + std::to_string(o.batch) +
        ", G " + std::to_string(o.group) + ") on " + std::to_string(data.size()) + " chunks");
    Trained t{start, nlohmann::json::array()};
    std::vector<RftLogRow> rows;
    const policy::TransformerPolicy<float>& reference =
        options_.kl_reference == "start" ? start : pretrained_;
    run_rft(t.model, reference, data, *tokenizer_, o, mix64(options_.seed ^ name_hash(unit)),
            control(unit), rows);
    for (const auto& r : rows) t.log.push_back(to_json(r));
    save_trained(unit, t);
    return t;
  }

  void evaluate_unit(const std::string& unit, const policy::TransformerPolicy<float>& model,
                     const std::vector<const sim::TaskSpec*>& tasks,
                     const nlohmann::json& log = nullptr) {
    if (auto record = dir_.load_unit(unit)) {
      records_[unit] = *record;
      return;
    }
    EvalOptions eo;
    eo.episodes = options_.episodes;
    eo.horizon = options_.horizon;
    eo.execute = options_.execute;
    eo.seed = options_.seed;
    eo.shards = options_.shards;
    eo.decode = options_.decode == "strict" ? tokenizer::DecodeMode::strict
                                            : tokenizer::DecodeMode::pad_or_truncate;
    const auto results = evaluate(
        tasks, greedy_source(model, model.config().max_completion(), options_.shards, constraint_),
        normalizers_, *tokenizer_, words_, static_cast<core::TokenId>(config_.eos_id()), eo, bars(),
        "eval " + unit);
    nlohmann::json rows = nlohmann::json::array();
    double mean = 0;
    for (const auto& r : results) {
      rows.push_back({{"task", r.task},
                      {"episodes", r.episodes},
                      {"successes", r.successes},
                      {"rate", r.rate()},
                      {"chunks", r.chunks},
                      {"invalid_chunks", r.invalid_chunks},
                      {"strict_invalid_chunks", r.strict_invalid},
                      {"mean_steps", r.mean_steps}});
      mean += r.rate() / static_cast<double>(results.size());
    }
    char line[160];
    std::snprintf(line, sizeof line, "%s: mean success %.3f over %zu tasks", unit.c_str(), mean,
                  results.size());
    say(line);
    nlohmann::json record = {{"unit", unit}, {"eval", rows}, {"log", log}};
    dir_.save_unit(unit, record);
    records_[unit] = record;
    if (budget_ == 0)
      throw StopRequested("stopped after " + unit + " as asked (--stop-after-steps)");
  }

  // --- results ------------------------------------------------------------------------------

  [[nodiscard]] std::map<std::string, double> rates(const std::string& unit) const {
    std::map<std::string, double> out;
    for (const auto& row : records_.at(unit).at("eval"))
      out[row.at("task").get<std::string>()] = row.at("rate").get<double>();
    return out;
  }

  [[nodiscard]] nlohmann::json assemble() const {
    nlohmann::json results;
    nlohmann::json names = nlohmann::json::array();
    for (const auto* t : suite_) names.push_back(t->name);
    results["suite"] = options_.suite;
    results["tasks"] = names;
    results["options"] = options_.to_json();
    nlohmann::json methods = nlohmann::json::object();
    const auto pre_rates = rates("eval_pretrained");
    if (options_.runs("multitask")) {
      nlohmann::json mt;
      mt["tasks"] = names;
      std::vector<std::pair<std::string, std::string>> rows = {{"pretrained", "eval_pretrained"},
                                                               {"sft", "mt_sft"}};
      for (const auto& v : rft_variants()) rows.emplace_back(v, "mt_" + v);
      for (const auto& [method, unit] : rows) {
        const auto r = rates(unit);
        nlohmann::json per = nlohmann::json::array();
        double mean = 0;
        for (const auto* t : suite_) {
          per.push_back(r.at(t->name));
          mean += r.at(t->name) / static_cast<double>(suite_.size());
        }
        mt["success"][method] = per;
        mt["mean"][method] = mean;
        // The mean's standard error over the evaluation episodes (binomial per task, tasks
        // independent): sqrt(sum_k p_k (1 - p_k) / n_k) / K. Seeds add their own spread.
        double variance = 0;
        for (const auto* t : suite_) {
          const double p = r.at(t->name);
          variance += p * (1.0 - p) / static_cast<double>(options_.episodes);
        }
        mt["standard_error"][method] = std::sqrt(variance) / static_cast<double>(suite_.size());
      }
      for (const auto& v : rft_variants()) mt["reward_curve"][v] = records_.at("mt_" + v).at("log");
      results["multitask"] = mt;
    }
    if (options_.runs("continual")) {
      nlohmann::json stages = nlohmann::json::array();
      for (std::size_t s = 0; s < stage_count(); ++s) {
        nlohmann::json learned = nlohmann::json::array();
        const std::size_t first = s == 0 ? 0 : learned_tasks(s) - 1;
        for (std::size_t k = first; k < learned_tasks(s); ++k) learned.push_back(suite_[k]->name);
        stages.push_back(learned);
      }
      results["continual"]["stages"] = stages;
      std::vector<std::string> list = {"pretrained", "sft"};
      for (const auto& v : rft_variants()) list.push_back(v);
      for (const auto& method : list) {
        metrics::SuccessMatrix s;
        nlohmann::json matrix = nlohmann::json::array();
        for (std::size_t st = 0; st < stage_count(); ++st) {
          const auto r =
              method == "pretrained" ? pre_rates : rates("cl_" + method + "_" + std::to_string(st));
          std::vector<std::optional<double>> row(suite_.size());
          nlohmann::json jrow = nlohmann::json::array();
          for (std::size_t k = 0; k < suite_.size(); ++k) {
            if (k < learned_tasks(st)) {
              row[k] = r.at(suite_[k]->name);
              jrow.push_back(*row[k]);
            } else {
              jrow.push_back(nullptr);
            }
          }
          s.push_back(row);
          matrix.push_back(jrow);
        }
        const auto m = metrics::continual_metrics(s);
        methods[method] = {{"success", matrix}, {"fwt", m.fwt}, {"nbt", m.nbt}, {"auc", m.auc}};
        if (method != "pretrained" && method != "sft") {
          nlohmann::json curve = nlohmann::json::array();
          for (std::size_t st = 0; st < stage_count(); ++st) {
            for (const auto& row : records_.at("cl_" + method + "_" + std::to_string(st)).at("log"))
              curve.push_back(row);
          }
          results["continual"]["reward_curve"][method] = curve;
        }
      }
    }
    if (options_.runs("forgetting")) {
      const auto [base_old, base_new] = base_and_new_success("fg_base");
      nlohmann::json fg;
      fg["base"] = {{"base_tasks", base_old}, {"new_tasks", base_new}};
      fg["runs"] = nlohmann::json::array();
      for (const auto& u : forgetting_units()) {
        const auto [old_tasks, new_tasks] = base_and_new_success(u.unit);
        fg["runs"].push_back({{"unit", u.unit},
                              {"method", u.method},
                              {"setting", u.setting},
                              {"base_tasks", old_tasks},
                              {"new_tasks", new_tasks},
                              {"base_drop", base_old - old_tasks},
                              {"success", rates(u.unit)}});
      }
      results["forgetting"] = fg;
    }
    if (options_.runs("diagnosis")) {
      for (const auto& [model_name, decode] : diagnosis_units()) {
        results["diagnosis"][model_name][decode] =
            records_.at("diag_" + model_name + "_" + decode).at("stats");
      }
    }
    results["methods"] = methods;
    return results;
  }

  void write_outputs(const nlohmann::json& results) const {
    const auto& root = dir_.root();
    core::write_json_file(root / "results.json", results);
    std::vector<std::string> task_names;
    for (const auto* t : suite_) task_names.push_back(t->name);
    auto curve_csv = [&](const nlohmann::json& curve, const std::filesystem::path& path) {
      std::ostringstream csv;
      csv << "step";
      for (const char* field : kRftLogFields) csv << ',' << field;
      csv << '\n';
      std::size_t step = 0;
      for (const auto& r : curve) {
        csv << ++step;
        for (const char* field : kRftLogFields) csv << ',' << r.at(field).get<double>();
        csv << '\n';
      }
      core::write_file_atomic(path, csv.str());
    };
    if (results.contains("multitask")) {
      const auto& mt = results.at("multitask");
      std::ostringstream csv;
      csv << "task";
      std::vector<std::string> methods;
      for (const auto& [m, v] : mt.at("success").items()) methods.push_back(m);
      std::sort(methods.begin(), methods.end(), [](const std::string& a, const std::string& b) {
        auto rank = [](const std::string& x) {
          return x == "pretrained" ? 0 : x == "sft" ? 1 : x == "rft" ? 2 : 3;
        };
        return rank(a) != rank(b) ? rank(a) < rank(b) : a < b;
      });
      for (const auto& m : methods) csv << ',' << m;
      csv << '\n';
      for (std::size_t k = 0; k < task_names.size(); ++k) {
        csv << task_names[k];
        for (const auto& m : methods) csv << ',' << mt.at("success").at(m).at(k).get<double>();
        csv << '\n';
      }
      core::write_file_atomic(root / "multitask_success.csv", csv.str());
      std::vector<BarSeries> bars;
      for (const auto& m : methods) {
        BarSeries b{m, {}};
        for (const auto& v : mt.at("success").at(m)) b.values.push_back(v.get<double>());
        bars.push_back(b);
      }
      core::write_file_atomic(
          root / "multitask_success.svg",
          bar_chart_svg("Multi-task success rate per task (" + options_.suite + ")", task_names,
                        bars));
      for (const auto& [name, curve] : mt.at("reward_curve").items()) {
        curve_csv(curve, root / ("rewards_mt_" + name + ".csv"));
        core::write_file_atomic(
            root / ("rewards_mt_" + name + ".svg"),
            reward_curve_svg("Multi-task " + name + ": reward per GRPO step", curve));
      }
    }
    if (results.contains("continual")) {
      for (const auto& [method, entry] : results.at("methods").items()) {
        std::ostringstream csv;
        csv << "stage";
        for (const auto& n : task_names) csv << ',' << n;
        csv << '\n';
        std::size_t st = 0;
        for (const auto& row : entry.at("success")) {
          csv << st++;
          for (const auto& v : row) {
            csv << ',';
            if (!v.is_null()) csv << v.get<double>();
          }
          csv << '\n';
        }
        core::write_file_atomic(root / ("success_" + method + ".csv"), csv.str());
        core::write_json_file(root / ("success_" + method + ".json"),
                              {{"success", entry.at("success")}});
        char title[200];
        std::snprintf(title, sizeof title,
                      "Continual learning, %s: success[stage][task]  FWT %.2f  NBT %.2f  AUC %.2f",
                      method.c_str(), entry.at("fwt").get<double>(), entry.at("nbt").get<double>(),
                      entry.at("auc").get<double>());
        core::write_file_atomic(root / ("success_" + method + ".svg"),
                                matrix_svg(title, task_names, entry.at("success")));
      }
      if (results.at("continual").contains("reward_curve")) {
        for (const auto& [name, curve] : results.at("continual").at("reward_curve").items()) {
          curve_csv(curve, root / ("rewards_cl_" + name + ".csv"));
          core::write_file_atomic(
              root / ("rewards_cl_" + name + ".svg"),
              reward_curve_svg("Continual " + name + ": reward per GRPO step (stages in turn)",
                               curve));
        }
      }
    }
    if (results.contains("forgetting")) {
      const auto& fg = results.at("forgetting");
      std::ostringstream csv;
      csv << "unit,method,setting,base_tasks,new_tasks,base_drop\n";
      std::vector<ScatterPoint> points;
      points.push_back({"base", "base", 0.0, fg.at("base").at("new_tasks").get<double>()});
      for (const auto& run : fg.at("runs")) {
        csv << run.at("unit").get<std::string>() << ',' << run.at("method").get<std::string>()
            << ',' << run.at("setting").get<std::string>() << ','
            << run.at("base_tasks").get<double>() << ',' << run.at("new_tasks").get<double>() << ','
            << run.at("base_drop").get<double>() << '\n';
        points.push_back({run.at("method").get<std::string>(), run.at("setting").get<std::string>(),
                          run.at("base_drop").get<double>(), run.at("new_tasks").get<double>()});
      }
      core::write_file_atomic(root / "forgetting.csv", csv.str());
      core::write_file_atomic(
          root / "forgetting.svg",
          scatter_svg("Forgetting: new-task success against the drop on the base tasks",
                      "drop of the base tasks' mean success (lower is better)",
                      "new tasks' mean success", points));
    }
  }

  TrainerOptions options_;
  RunFlags flags_;
  std::ostream* log_;
  RunDirectory dir_;
  long budget_;
  std::vector<const sim::TaskSpec*> suite_;
  std::vector<const sim::TaskSpec*> pretrain_;
  std::vector<Demo> demos_;
  std::map<std::string, std::vector<const Demo*>> by_task_;
  Normalizers normalizers_;
  std::optional<tokenizer::FastTokenizer> tokenizer_;
  policy::FormatConstraintPtr constraint_;  // with --constrained: sampling in RFT and evaluation
  std::string fingerprint_;
  policy::WordVocabulary words_;
  policy::PolicyConfig config_;
  std::vector<Example> pretrain_examples_;
  std::map<std::string, std::vector<std::vector<Example>>> suite_demo_examples_;
  policy::TransformerPolicy<float> pretrained_{policy::PolicyConfig{}};
  std::map<std::string, nlohmann::json> records_;
};

}  // namespace lrft::examples::trainer
