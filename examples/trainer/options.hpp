#pragma once
/// \file
/// The trainer's options: every setting that changes results (stored in the run directory's
/// options.json, so that a restart with different options is refused), their defaults (the
/// reduced protocol) and --protocol full, and the command-line parser.
#include "cli/args.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace lrft::examples::trainer {

/// Every setting that changes the results of a run.
struct TrainerOptions {
  std::string protocol = "reduced";  ///< "reduced" (defaults below) or "full" (the paper's counts).
  std::string suite = "libero_spatial";  ///< The suite of the experiments.
  int tasks = 0;                         ///< Use the first N tasks of the suite (0: all).
  std::string pretrain_tasks =
      "all";               ///< "all", "others" (every task outside the suite) or a comma list.
  int pretrain_demos = 8;  ///< Demonstrations per pretraining task.
  int demos = 20;          ///< Multi-task demonstrations per task.
  int cl_base_tasks = 6;   ///< Tasks of the continual-learning base stage.
  int cl_base_demos = 20;  ///< Demonstrations per base-stage task.
  int cl_demos = 10;       ///< Demonstrations of each later stage's new task.
  int cl_replay = 5;       ///< Replayed demonstrations of every earlier task.
  int episodes = 20;       ///< Evaluation episodes per task.
  double noise = 0.1;      ///< Expert noise of the demonstrations.
  int horizon = 10;        ///< H, the chunk length.
  int execute = 5;         ///< K, actions executed per chunk.
  int stride = 1;          ///< A chunk starts every `stride` steps of a demo.
  std::string decode = "pad_or_truncate";  ///< Evaluation decode mode: pad_or_truncate or strict.
  int vocab = 512;                         ///< FAST vocabulary size.
  double scale = 5.0;                      ///< FAST DCT scale.
  int d_model = 64;                        ///< Policy width.
  int layers = 2;                          ///< Transformer blocks.
  int heads = 4;                           ///< Attention heads.
  int d_ff = 256;                          ///< MLP width.
  int pretrain_steps = 1500;               ///< Pretraining SFT steps.
  int sft_steps = 600;                     ///< Multi-task SFT steps.
  int rft_steps = 90;                      ///< Multi-task RFT (GRPO) steps.
  int cl_base_sft_steps = 400;             ///< SFT steps of the continual-learning base stage.
  int cl_base_rft_steps = 60;              ///< RFT steps of the continual-learning base stage.
  int cl_sft_steps = 150;                  ///< SFT steps of each later continual-learning stage.
  int cl_rft_steps = 30;                   ///< RFT steps of each later continual-learning stage.
  int batch = 64;                          ///< SFT minibatch.
  double lr = 3e-3;                        ///< SFT peak learning rate.
  int rft_batch = 8;                       ///< RFT prompts per step (B).
  int group = 8;                           ///< G.
  double temperature = 0.8;                ///< Sampling temperature of RFT.
  int iterations = 1;  ///< Optimizer steps per GRPO batch (1: the clipped ratio never acts).
  std::string reward_decode =
      "strict";  ///< How QACR and CTAR read completions: strict or pad_or_truncate.
  bool constrained =
      false;  ///< Format-constrained sampling in RFT and in evaluation, every method.
  std::string kl_reference =
      "pretrained";  ///< The KL's frozen policy: "pretrained" or "start" (the stage's start).
  std::string forget_sft_steps =
      "50,150,400";  ///< Forgetting experiment: SFT step counts from the base.
  std::string forget_rft_lrs =
      "1e-5,3e-5,1e-4";        ///< Forgetting experiment: RFT learning rates from the base.
  int forget_rft_steps = 300;  ///< Forgetting experiment: RFT steps.
  double rft_lr = 1e-5;        ///< RFT learning rate.
  double kl = 0.001;           ///< KL coefficient (gamma).
  double alpha = 5.0;          ///< CTAR decay.
  double beta = 0.8;           ///< CTAR pose weight.
  double omega = 0.7;          ///< QACR weight.
  double lambda = 0.1;         ///< FCR weight.
  std::string ablations;       ///< Comma list of no_qacr, no_ctar, no_fcr (extra RFT runs).
  bool sft_then_rft = false;   ///< Also "sft_rft": RFT started from each stage's SFT model.
  std::string experiments = "multitask,continual";  ///< Which experiments to run.
  std::uint64_t seed = 0;                           ///< The run seed.
  int shards = 2;             ///< Data-parallel shards (fixed, so results do not depend on cores).
  int checkpoint_every = 50;  ///< Optimizer steps between mid-stage checkpoints.

  /// All fields as JSON (the run directory's options.json).
  [[nodiscard]] nlohmann::json to_json() const {
    return {{"protocol", protocol},
            {"suite", suite},
            {"tasks", tasks},
            {"pretrain_tasks", pretrain_tasks},
            {"pretrain_demos", pretrain_demos},
            {"demos", demos},
            {"cl_base_tasks", cl_base_tasks},
            {"cl_base_demos", cl_base_demos},
            {"cl_demos", cl_demos},
            {"cl_replay", cl_replay},
            {"episodes", episodes},
            {"noise", noise},
            {"horizon", horizon},
            {"execute", execute},
            {"stride", stride},
            {"vocab", vocab},
            {"decode", decode},
            {"scale", scale},
            {"d_model", d_model},
            {"layers", layers},
            {"heads", heads},
            {"d_ff", d_ff},
            {"pretrain_steps", pretrain_steps},
            {"sft_steps", sft_steps},
            {"rft_steps", rft_steps},
            {"cl_base_sft_steps", cl_base_sft_steps},
            {"cl_base_rft_steps", cl_base_rft_steps},
            {"cl_sft_steps", cl_sft_steps},
            {"cl_rft_steps", cl_rft_steps},
            {"batch", batch},
            {"lr", lr},
            {"rft_batch", rft_batch},
            {"group", group},
            {"temperature", temperature},
            {"iterations", iterations},
            {"reward_decode", reward_decode},
            {"constrained", constrained},
            {"kl_reference", kl_reference},
            {"forget_sft_steps", forget_sft_steps},
            {"forget_rft_lrs", forget_rft_lrs},
            {"forget_rft_steps", forget_rft_steps},
            {"rft_lr", rft_lr},
            {"kl", kl},
            {"alpha", alpha},
            {"beta", beta},
            {"omega", omega},
            {"lambda", lambda},
            {"ablations", ablations},
            {"sft_then_rft", sft_then_rft},
            {"experiments", experiments},
            {"seed", seed},
            {"shards", shards},
            {"checkpoint_every", checkpoint_every}};
  }

  /// The ablation names, validated.
  [[nodiscard]] std::vector<std::string> ablation_list() const {
    return split(ablations, "--ablation");
  }

  /// Whether experiment `name` ("multitask", "continual" or "diagnosis") runs.
  [[nodiscard]] bool runs(const std::string& name) const {
    for (const auto& e : split(experiments, "--experiments")) {
      if (e == name) return true;
    }
    return false;
  }

  /// Throws cli::UsageError naming the first option out of range.
  void validate() const {
    auto positive = [](int v, const char* name) {
      if (v < 1)
        throw cli::UsageError(std::string("--") + name + " must be at least 1, got " +
                              std::to_string(v));
    };
    auto non_negative = [](int v, const char* name) {
      if (v < 0)
        throw cli::UsageError(std::string("--") + name + " must not be negative, got " +
                              std::to_string(v));
    };
    if (protocol != "reduced" && protocol != "full") {
      throw cli::UsageError("--protocol must be 'reduced' or 'full', got '" + protocol + "'");
    }
    non_negative(tasks, "tasks");
    non_negative(pretrain_demos, "pretrain-demos");
    positive(demos, "demos");
    positive(cl_base_tasks, "cl-base-tasks");
    positive(cl_base_demos, "cl-base-demos");
    positive(cl_demos, "cl-demos");
    non_negative(cl_replay, "cl-replay");
    positive(episodes, "episodes");
    positive(horizon, "horizon");
    positive(execute, "execute");
    if (execute > horizon) throw cli::UsageError("--execute must not exceed --horizon");
    positive(stride, "stride");
    if (decode != "pad_or_truncate" && decode != "strict") {
      throw cli::UsageError("--decode must be 'pad_or_truncate' or 'strict', got '" + decode + "'");
    }
    if (reward_decode != "strict" && reward_decode != "pad_or_truncate") {
      throw cli::UsageError("--reward-decode must be 'strict' or 'pad_or_truncate', got '" +
                            reward_decode + "'");
    }
    if (kl_reference != "pretrained" && kl_reference != "start") {
      throw cli::UsageError("--kl-reference must be 'pretrained' or 'start', got '" + kl_reference +
                            "'");
    }
    positive(vocab, "vocab");
    positive(d_model, "d-model");
    positive(layers, "layers");
    positive(heads, "heads");
    positive(d_ff, "d-ff");
    if (d_model % heads != 0) throw cli::UsageError("--heads must divide --d-model");
    non_negative(pretrain_steps, "pretrain-steps");
    non_negative(sft_steps, "sft-steps");
    non_negative(rft_steps, "rft-steps");
    non_negative(cl_base_sft_steps, "cl-base-sft-steps");
    non_negative(cl_base_rft_steps, "cl-base-rft-steps");
    non_negative(cl_sft_steps, "cl-sft-steps");
    non_negative(cl_rft_steps, "cl-rft-steps");
    positive(batch, "batch");
    positive(rft_batch, "rft-batch");
    positive(group, "group");
    positive(iterations, "iterations");
    positive(shards, "shards");
    non_negative(checkpoint_every, "checkpoint-every");
    if (!(scale > 0)) throw cli::UsageError("--scale must be positive");
    if (!(temperature > 0)) throw cli::UsageError("--temperature must be positive");
    if (!(lr > 0) || !(rft_lr > 0)) throw cli::UsageError("--lr and --rft-lr must be positive");
    if (!(kl >= 0)) throw cli::UsageError("--kl must not be negative");
    if (!(noise >= 0)) throw cli::UsageError("--noise must not be negative");
    for (const auto& a : ablation_list()) {
      if (a != "no_qacr" && a != "no_ctar" && a != "no_fcr") {
        throw cli::UsageError("--ablation: unknown ablation '" + a +
                              "' (known: no_qacr, no_ctar, no_fcr)");
      }
    }
    bool any = false;
    for (const auto& e : split(experiments, "--experiments")) {
      if (e != "multitask" && e != "continual" && e != "diagnosis" && e != "forgetting") {
        throw cli::UsageError("--experiments: unknown experiment '" + e +
                              "' (known: multitask, continual, diagnosis, forgetting)");
      }
      any = true;
    }
    if (!any)
      throw cli::UsageError(
          "--experiments: name at least one of multitask, continual, diagnosis, forgetting");
    if (forget_sft_step_list().empty() || forget_rft_lr_list().empty()) {
      throw cli::UsageError("--forget-sft-steps and --forget-rft-lrs need at least one value each");
    }
    non_negative(forget_rft_steps, "forget-rft-steps");
  }

  /// The forgetting experiment's SFT step counts; throws cli::UsageError on a bad entry.
  [[nodiscard]] std::vector<int> forget_sft_step_list() const {
    std::vector<int> out;
    for (const auto& item : split(forget_sft_steps, "--forget-sft-steps")) {
      std::size_t used = 0;
      int v = 0;
      try {
        v = std::stoi(item, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != item.size() || v < 1) {
        throw cli::UsageError("--forget-sft-steps: '" + item + "' is not a positive step count");
      }
      out.push_back(v);
    }
    return out;
  }

  /// The forgetting experiment's RFT learning rates (as written, for unit names, and as values).
  [[nodiscard]] std::vector<std::pair<std::string, double>> forget_rft_lr_list() const {
    std::vector<std::pair<std::string, double>> out;
    for (const auto& item : split(forget_rft_lrs, "--forget-rft-lrs")) {
      std::size_t used = 0;
      double v = 0;
      try {
        v = std::stod(item, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != item.size() || !(v > 0) || !std::isfinite(v)) {
        throw cli::UsageError("--forget-rft-lrs: '" + item + "' is not a positive learning rate");
      }
      out.emplace_back(item, v);
    }
    return out;
  }

  /// Splits a comma list (empty entries dropped).
  static std::vector<std::string> split(const std::string& text, const char* option) {
    std::vector<std::string> out;
    std::size_t start = 0;
    while (start <= text.size()) {
      const auto comma = text.find(',', start);
      const auto end = comma == std::string::npos ? text.size() : comma;
      if (end > start) out.push_back(text.substr(start, end - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    (void)option;
    return out;
  }
};

/// Flags that do not change results (not stored in options.json).
struct RunFlags {
  std::string out = "lrft_trainer_run";  ///< The run directory.
  bool quiet = false;                    ///< No progress bars, no log lines.
  long stop_after_steps = -1;            ///< Stop (resumably) after this many optimizer steps.
  bool progress = true;                  ///< Draw bars (when stderr is a terminal and not quiet).
  bool help = false;                     ///< --help: print the usage, run nothing.
};

/// The usage text.
inline constexpr std::string_view kTrainerUsage =
    "usage: lrft_trainer [--out DIR] [--protocol reduced|full] [--suite NAME] [--seed S] "
    "[--quiet]\n"
    "                    [--ablation no_qacr,no_ctar,no_fcr] [--sft-then-rft]\n"
    "                    [--experiments multitask,continual,diagnosis,forgetting]\n"
    "                    [--constrained] [--stop-after-steps N] [any setting below as --name "
    "value]\n"
    "\n"
    "Runs the reference experiments of LifeLong-RFT in the simulator: pretraining (SFT on a broad\n"
    "mix of tasks of all three robots), then, from the same pretrained checkpoint, SFT and RFT\n"
    "(GRPO with the process reward) on one suite: a multi-task experiment (all the suite's tasks)\n"
    "and a continual-learning experiment (a base stage on the first 6 tasks, then the others one\n"
    "after another with experience replay). Results go to DIR (results.json, CSV files, SVG\n"
    "plots); a killed run restarted with the same command continues from its last checkpoint.\n"
    "--ablation adds RFT runs without one reward term; --sft-then-rft adds \"sft_rft\", RFT "
    "started\n"
    "from the SFT model of the same experiment or stage (SFT, then RFT, in every stage).\n"
    "--experiments forgetting: from one competent base (SFT on the continual base stage's tasks),\n"
    "each method learns the remaining tasks at once (cl-demos each plus cl-replay of every base\n"
    "task) at several settings (forget-sft-steps, forget-rft-lrs with forget-rft-steps); every\n"
    "task is evaluated, so new-task success can be read against the drop on the base tasks.\n"
    "--experiments diagnosis adds the reward statistics of one batch of 64 prompts x G "
    "completions\n"
    "sampled from the pretrained (and multitask SFT) model, under both reward decodes, no "
    "training.\n"
    "--reward-decode pad_or_truncate scores QACR and CTAR on the chunk the policy would execute "
    "(a\n"
    "wrong coefficient count padded or cut; FCR stays strict); --constrained samples every "
    "method's\n"
    "completions under the FAST format constraint (RFT and evaluation); --kl-reference start "
    "takes\n"
    "the KL to the model each RFT stage starts from instead of the pretrained one.\n"
    "\n"
    "Settings (reduced defaults; --protocol full sets demos 50, cl-base-demos 50, episodes 50,\n"
    "pretrain-demos 20, rft-batch 16 and longer training): tasks, pretrain-tasks, pretrain-demos, "
    "demos,\n"
    "cl-base-tasks, cl-base-demos, cl-demos, cl-replay, episodes, noise, horizon, execute,\n"
    "stride, decode, vocab, scale, d-model, layers, heads, d-ff, pretrain-steps, sft-steps, "
    "rft-steps,\n"
    "cl-base-sft-steps, cl-base-rft-steps, cl-sft-steps, cl-rft-steps, batch, lr, rft-batch, "
    "group, temperature, iterations, rft-lr,\n"
    "kl, kl-reference, alpha, beta, omega, lambda, reward-decode, forget-sft-steps, "
    "forget-rft-lrs,\n"
    "forget-rft-steps, shards, checkpoint-every.\n";

/// Parses the command line (without the program name); with --help sets flags.help and returns
/// the defaults. Throws cli::UsageError.
inline TrainerOptions parse_options(std::span<const std::string> argv, RunFlags& flags) {
  const std::set<std::string, std::less<>> valued = {"out",
                                                     "protocol",
                                                     "suite",
                                                     "tasks",
                                                     "pretrain-tasks",
                                                     "pretrain-demos",
                                                     "demos",
                                                     "cl-base-tasks",
                                                     "cl-base-demos",
                                                     "cl-demos",
                                                     "cl-replay",
                                                     "episodes",
                                                     "noise",
                                                     "horizon",
                                                     "execute",
                                                     "stride",
                                                     "decode",
                                                     "vocab",
                                                     "scale",
                                                     "d-model",
                                                     "layers",
                                                     "heads",
                                                     "d-ff",
                                                     "pretrain-steps",
                                                     "sft-steps",
                                                     "rft-steps",
                                                     "cl-base-sft-steps",
                                                     "cl-base-rft-steps",
                                                     "cl-sft-steps",
                                                     "cl-rft-steps",
                                                     "batch",
                                                     "lr",
                                                     "rft-batch",
                                                     "group",
                                                     "temperature",
                                                     "iterations",
                                                     "rft-lr",
                                                     "kl",
                                                     "alpha",
                                                     "beta",
                                                     "omega",
                                                     "lambda",
                                                     "ablation",
                                                     "experiments",
                                                     "seed",
                                                     "shards",
                                                     "checkpoint-every",
                                                     "stop-after-steps",
                                                     "reward-decode",
                                                     "kl-reference",
                                                     "forget-sft-steps",
                                                     "forget-rft-lrs",
                                                     "forget-rft-steps"};
  const cli::Args args(argv, valued, {"quiet", "help", "sft-then-rft", "constrained"});
  if (args.flag("help")) {
    flags.help = true;
    return {};
  }
  TrainerOptions o;
  o.protocol = args.get("protocol", o.protocol);
  if (o.protocol == "full") {
    o.pretrain_demos = 20;
    o.demos = 50;
    o.cl_base_demos = 50;
    o.episodes = 50;
    o.pretrain_steps = 4000;
    o.sft_steps = 2000;
    o.rft_steps = 300;
    o.cl_base_sft_steps = 2000;
    o.cl_base_rft_steps = 300;
    o.cl_sft_steps = 600;
    o.cl_rft_steps = 100;
    o.rft_batch = 16;
  }
  auto i = [&](const char* name, int& field) {
    const long long v = args.get_int(name, field);
    if (v < -1000000000LL || v > 1000000000LL)
      throw cli::UsageError(std::string("--") + name + " is out of range");
    field = static_cast<int>(v);
  };
  auto d = [&](const char* name, double& field) { field = args.get_double(name, field); };
  o.suite = args.get("suite", o.suite);
  o.pretrain_tasks = args.get("pretrain-tasks", o.pretrain_tasks);
  o.ablations = args.get("ablation", o.ablations);
  o.sft_then_rft = args.flag("sft-then-rft");
  o.experiments = args.get("experiments", o.experiments);
  o.decode = args.get("decode", o.decode);
  o.reward_decode = args.get("reward-decode", o.reward_decode);
  o.kl_reference = args.get("kl-reference", o.kl_reference);
  o.constrained = args.flag("constrained");
  o.forget_sft_steps = args.get("forget-sft-steps", o.forget_sft_steps);
  o.forget_rft_lrs = args.get("forget-rft-lrs", o.forget_rft_lrs);
  i("forget-rft-steps", o.forget_rft_steps);
  i("tasks", o.tasks);
  i("pretrain-demos", o.pretrain_demos);
  i("demos", o.demos);
  i("cl-base-tasks", o.cl_base_tasks);
  i("cl-base-demos", o.cl_base_demos);
  i("cl-demos", o.cl_demos);
  i("cl-replay", o.cl_replay);
  i("episodes", o.episodes);
  d("noise", o.noise);
  i("horizon", o.horizon);
  i("execute", o.execute);
  i("stride", o.stride);
  i("vocab", o.vocab);
  d("scale", o.scale);
  i("d-model", o.d_model);
  i("layers", o.layers);
  i("heads", o.heads);
  i("d-ff", o.d_ff);
  i("pretrain-steps", o.pretrain_steps);
  i("sft-steps", o.sft_steps);
  i("rft-steps", o.rft_steps);
  i("cl-base-sft-steps", o.cl_base_sft_steps);
  i("cl-base-rft-steps", o.cl_base_rft_steps);
  i("cl-sft-steps", o.cl_sft_steps);
  i("cl-rft-steps", o.cl_rft_steps);
  i("batch", o.batch);
  d("lr", o.lr);
  i("rft-batch", o.rft_batch);
  i("group", o.group);
  d("temperature", o.temperature);
  i("iterations", o.iterations);
  d("rft-lr", o.rft_lr);
  d("kl", o.kl);
  d("alpha", o.alpha);
  d("beta", o.beta);
  d("omega", o.omega);
  d("lambda", o.lambda);
  i("shards", o.shards);
  i("checkpoint-every", o.checkpoint_every);
  const long long seed = args.get_int("seed", 0);
  if (seed < 0) throw cli::UsageError("--seed must not be negative");
  o.seed = static_cast<std::uint64_t>(seed);
  flags.out = args.get("out", flags.out);
  flags.quiet = args.flag("quiet");
  flags.stop_after_steps = args.get_int("stop-after-steps", -1);
  if (args.has("stop-after-steps") && flags.stop_after_steps < 1) {
    throw cli::UsageError("--stop-after-steps must be at least 1");
  }
  o.validate();
  return o;
}

}  // namespace lrft::examples::trainer
