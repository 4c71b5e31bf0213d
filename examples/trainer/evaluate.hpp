#pragma once
/// \file
/// Closed-loop evaluation in the simulator. Every episode of every task runs in lockstep: at
/// each replanning step the chunk source (the policy, greedy; or an oracle) proposes token ids
/// for every unfinished episode; the ids up to eos are decoded in FastTokenizer's strict mode
/// (by default in pad_or_truncate mode, LeRobot's relaxed decoding; strict validity, the
/// reward's FCR, is counted separately), unnormalized
/// with the robot's action normalizer, and the first K actions are executed. An invalid
/// completion holds the arm still for K steps (zero translation and rotation, the last gripper
/// command). An episode ends at success or at the task's time limit.
#include "policy/format_mask.hpp"
#include "policy/sampler.hpp"
#include "policy/transformer.hpp"
#include "trainer/dataset.hpp"
#include "trainer/progress.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/sim.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <functional>
#include <span>
#include <string>
#include <vector>

namespace lrft::examples::trainer {

using core::Index;

/// Evaluation settings.
struct EvalOptions {
  int episodes = 10;       ///< Episodes per task.
  Index horizon = 10;      ///< H, the chunk length.
  Index execute = 5;       ///< K, actions executed per chunk (1 <= K <= H).
  std::uint64_t seed = 0;  ///< Run seed (episode seeds are derived, disjoint from the demos').
  int shards = 2;          ///< Sampling shards (the result does not depend on it).
  /// How proposals are decoded for execution: pad_or_truncate (default; LeRobot's relaxed
  /// decoding: a wrong coefficient count is padded with zeros or cut) or strict.
  tokenizer::DecodeMode decode = tokenizer::DecodeMode::pad_or_truncate;
};

/// One task's evaluation.
struct TaskEval {
  std::string task;         ///< Task name.
  int episodes = 0;         ///< Episodes run.
  int successes = 0;        ///< Episodes solved.
  long chunks = 0;          ///< Chunks proposed.
  long invalid_chunks = 0;  ///< Of which could not be executed (did not decode in the chosen mode).
  long strict_invalid = 0;  ///< Of which fail the strict format check (the reward's FCR = 0).
  double mean_steps = 0;    ///< Mean episode length in steps.
  /// successes / episodes.
  [[nodiscard]] double rate() const noexcept {
    return episodes > 0 ? static_cast<double>(successes) / episodes : 0.0;
  }
};

/// What a chunk source sees of one unfinished episode.
struct EpisodeView {
  const sim::Env* env = nullptr;  ///< The environment (an oracle may read it).
  policy::Prompt<float> prompt;   ///< The normalized state and the instruction's word ids.
  std::size_t episode = 0;        ///< Index of the episode in the evaluation.
};

/// Proposes token ids (eos optional) for each episode of `views`, into `out` (same size).
using ChunkSource =
    std::function<void(std::span<const EpisodeView> views, std::vector<core::TokenIds>& out)>;

/// A chunk source that samples `model` greedily (temperature 0) with the KV cache; with
/// `constraint` (format_mask.hpp: built on the tokenizer, the evaluation's H x D and eos_id =
/// the policy's eos) the greedy choice is among the ids that keep a valid chunk reachable, so
/// every proposal decodes strictly.
[[nodiscard]] inline ChunkSource greedy_source(const policy::TransformerPolicy<float>& model,
                                               Index max_tokens, int shards,
                                               policy::FormatConstraintPtr constraint = nullptr) {
  if (constraint) {
    policy::check_constraint(*constraint, model.config(),
                             max_tokens == 0 ? model.config().max_completion() : max_tokens);
  }
  return [&model, max_tokens, shards, constraint](std::span<const EpisodeView> views,
                                                  std::vector<core::TokenIds>& out) {
    std::vector<policy::Prompt<float>> prompts;
    prompts.reserve(views.size());
    for (const auto& v : views) prompts.push_back(v.prompt);
    policy::SamplingOptions<float> options;
    options.temperature = 0.0;
    options.max_tokens = max_tokens;
    options.min_tokens = 1;
    options.constraint = constraint;
    core::Rng rng(0);
    std::vector<policy::KvCache<float>> caches;
    auto drawn = policy::sample_parallel(model, std::span<const policy::Prompt<float>>(prompts),
                                         options, rng, caches, shards);
    out.resize(views.size());
    for (std::size_t i = 0; i < views.size(); ++i) out[i] = std::move(drawn[i].ids);
  };
}

/// A chunk source that runs the scripted expert (noise-free) for H steps on a copy of each
/// environment and tokenizes the resulting chunk: an upper bound for any policy.
[[nodiscard]] inline ChunkSource oracle_source(const Normalizers& normalizers,
                                               const tokenizer::FastTokenizer& tokenizer,
                                               Index horizon) {
  return [&normalizers, &tokenizer, horizon](std::span<const EpisodeView> views,
                                             std::vector<core::TokenIds>& out) {
    out.resize(views.size());
    const sim::Expert expert({0.0});
    core::Rng rng(0);
    tokenizer::FastTokenizer::Scratch scratch;
    for (std::size_t i = 0; i < views.size(); ++i) {
      sim::Env env = *views[i].env;
      Demo d;
      d.task = env.task().name;
      d.robot = env.robot().name();
      for (Index k = 0; k < horizon && !env.done(); ++k) {
        const auto a = expert.act(env, rng);
        d.actions.push_back(a);
        (void)env.step(a);
      }
      if (d.actions.empty()) d.actions.push_back(Action{});
      const auto chunk = demo_chunk(d, 0, horizon, normalizers.action(d.robot));
      if (auto enc = tokenizer.encode_into(chunk, out[i], scratch); !enc) out[i].clear();
    }
  };
}

/// Evaluates `tasks` with `source`, `options.episodes` episodes each (seeds from
/// episode_seed(seed, task, i, true)). `eos` ends a completion.
[[nodiscard]] inline std::vector<TaskEval> evaluate(
    std::span<const sim::TaskSpec* const> tasks, const ChunkSource& source,
    const Normalizers& normalizers, const tokenizer::FastTokenizer& tokenizer,
    const policy::WordVocabulary& words, core::TokenId eos, const EvalOptions& options,
    bool progress = false, const std::string& label = "evaluate") {
  if (options.execute < 1 || options.execute > options.horizon) {
    throw core::InvalidArgument("evaluate: executed actions per chunk (" +
                                std::to_string(options.execute) + ") must be in [1, horizon " +
                                std::to_string(options.horizon) + "]");
  }
  struct Episode {
    std::size_t task = 0;
    sim::Env env;
    std::vector<std::int32_t> words;
    double gripper = 0;
  };
  std::vector<Episode> episodes;
  std::vector<TaskEval> results(tasks.size());
  long total_steps = 0;
  for (std::size_t t = 0; t < tasks.size(); ++t) {
    results[t].task = tasks[t]->name;
    results[t].episodes = options.episodes;
    for (int e = 0; e < options.episodes; ++e) {
      Episode ep{t, sim::Env(*tasks[t]), {}, 0.0};
      ep.env.reset(episode_seed(options.seed, tasks[t]->name, static_cast<std::uint64_t>(e), true));
      ep.words = words.encode(ep.env.instruction());
      ep.gripper =
          ep.env.control().gripper == sim::ControlSpec::Gripper::absolute_open_is_one ? 1.0 : -1.0;
      (void)normalizers.action(ep.env.robot().name());
      total_steps += ep.env.max_steps();
      episodes.push_back(std::move(ep));
    }
  }
  Progress bar(label, total_steps, progress);
  long done_steps = 0;
  const core::ChunkShape shape{options.horizon, static_cast<Index>(kActionDim)};
  tokenizer::FastTokenizer::Scratch scratch;
  core::ActionChunk decoded, raw;
  std::vector<std::vector<float>> states(episodes.size());
  std::vector<EpisodeView> views;
  std::vector<std::size_t> active;
  std::vector<core::TokenIds> proposals;
  for (;;) {
    views.clear();
    active.clear();
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      if (episodes[i].env.done()) continue;
      states[i] = normalizers.state_features(episodes[i].env.observation());
      active.push_back(i);
    }
    if (active.empty()) break;
    for (const std::size_t i : active) {
      views.push_back({&episodes[i].env, {states[i], episodes[i].words}, i});
    }
    source(views, proposals);
    if (proposals.size() != views.size())
      throw core::InvalidArgument("evaluate: the chunk source answered the wrong count");
    for (std::size_t a = 0; a < active.size(); ++a) {
      Episode& ep = episodes[active[a]];
      TaskEval& r = results[ep.task];
      core::TokenIds& ids = proposals[a];
      const auto end = std::find(ids.begin(), ids.end(), eos);
      ids.erase(end, ids.end());
      ++r.chunks;
      const bool strict_ok =
          !ids.empty() && static_cast<bool>(tokenizer.check(ids, shape, scratch));
      if (!strict_ok) ++r.strict_invalid;
      const bool valid =
          !ids.empty() && static_cast<bool>(tokenizer.decode_into(ids, shape, decoded, scratch,
                                                                  {.mode = options.decode}));
      const auto& q = normalizers.action(ep.env.robot().name());
      if (valid) {
        raw.resize(decoded.rows(), decoded.cols());
        if (!q.unnormalize<double>(decoded, raw) || !raw.allFinite()) {
          raw.setZero(options.horizon, static_cast<Index>(kActionDim));
          ++r.invalid_chunks;
          raw.col(static_cast<Index>(kActionDim) - 1).setConstant(ep.gripper);
        }
      } else {
        ++r.invalid_chunks;
        raw.setZero(options.horizon, static_cast<Index>(kActionDim));
        raw.col(static_cast<Index>(kActionDim) - 1).setConstant(ep.gripper);
      }
      for (Index k = 0; k < options.execute && !ep.env.done(); ++k) {
        Action action{};
        for (std::size_t d = 0; d < kActionDim; ++d) action[d] = raw(k, static_cast<Index>(d));
        if (auto step = ep.env.step(action); !step) {
          throw core::InvalidArgument(
              "evaluate: task " + r.task +
              ": the simulator rejected an action: " + step.error().message);
        }
        ep.gripper = action[kActionDim - 1];
        ++done_steps;
      }
      if (ep.env.done()) done_steps += ep.env.max_steps() - ep.env.steps();
    }
    bar.update(done_steps);
  }
  bar.finish();
  for (const Episode& ep : episodes) {
    TaskEval& r = results[ep.task];
    r.successes += ep.env.success() ? 1 : 0;
    r.mean_steps += static_cast<double>(ep.env.steps()) / options.episodes;
  }
  return results;
}

}  // namespace lrft::examples::trainer
