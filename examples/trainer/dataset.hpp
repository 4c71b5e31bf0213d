#pragma once
/// \file
/// The trainer's data: expert demonstrations from the simulator (seeded), a checksummed file
/// that holds them, normalizers fitted on them (the observation state and, per robot, the
/// actions, both core::QuantileNormalizer), H-step action chunks, the FAST tokenizer fitted on
/// the chunks, and the examples the policy learns from: prompt = (normalized state at the
/// chunk's first step, instruction words), target = the chunk's FAST tokens then eos.
#include "policy/checkpoint.hpp"
#include "policy/word_vocabulary.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/core/normalizer.hpp>
#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>
#include <lrft/sim.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

namespace lrft::examples::trainer {

using core::Index;

/// Size of an end-effector action (translation 3, rotation 3, gripper 1).
inline constexpr std::size_t kActionDim = sim::kEeActionDim;
/// Size of the observation state.
inline constexpr std::size_t kStateDim = sim::kObservationSize;
/// One action in the robot's own convention.
using Action = std::array<double, kActionDim>;

/// One expert episode.
struct Demo {
  std::string task;                            ///< Task name.
  std::string robot;                           ///< Robot name.
  std::string instruction;                     ///< The episode's instruction.
  std::uint64_t seed = 0;                      ///< The reset seed (layout and expert noise).
  bool success = false;                        ///< Whether the expert solved it.
  std::vector<sim::Observation> observations;  ///< The state before each action.
  std::vector<Action> actions;                 ///< The expert's actions (robot convention).
};

/// SplitMix64 of a value, for deriving seeds.
[[nodiscard]] inline std::uint64_t mix64(std::uint64_t x) noexcept {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

/// A seed derived from the run seed, a name and an index: a demonstration's seed has its lowest
/// bit 0 and an evaluation episode's seed has it 1, so the two sets are disjoint by construction.
[[nodiscard]] inline std::uint64_t episode_seed(std::uint64_t run_seed, std::string_view task,
                                                std::uint64_t index, bool evaluation) {
  std::uint64_t h = mix64(run_seed ^ 0x6c7266742d646d6fULL);
  for (const char c : task) h = mix64(h ^ static_cast<unsigned char>(c));
  h = mix64(h ^ index);
  return (h & ~std::uint64_t{1}) | (evaluation ? 1U : 0U);
}

/// Runs the scripted expert on `task` from `seed` (expert noise drawn from the same seed).
[[nodiscard]] inline Demo record_demo(const sim::TaskSpec& task, std::uint64_t seed, double noise) {
  sim::Env env(task);
  env.reset(seed);
  const sim::Expert expert({noise});
  core::Rng rng(mix64(seed ^ 0x5eedULL));
  Demo demo;
  demo.task = task.name;
  demo.robot = task.robot;
  demo.instruction = env.instruction();
  demo.seed = seed;
  while (!env.done()) {
    demo.observations.push_back(env.observation());
    const auto action = expert.act(env, rng);
    demo.actions.push_back(action);
    if (auto step = env.step(action); !step) {
      throw core::InvalidArgument(
          "task " + task.name +
          ": the simulator rejected an expert action: " + step.error().message);
    }
  }
  demo.success = env.success();
  return demo;
}

namespace detail {
inline constexpr std::string_view kDemoMagic = "lrft-demos 1\n";
}  // namespace detail

/// The bytes of a demonstration file: a magic line, an FNV-1a 64 checksum line, a JSON header
/// line (per episode: task, robot, instruction, seed, success, steps) and the observations and
/// actions as little-endian float64, episode after episode.
[[nodiscard]] inline std::string format_demos(std::span<const Demo> demos) {
  nlohmann::json header = nlohmann::json::array();
  std::string payload;
  for (const Demo& d : demos) {
    header.push_back({{"task", d.task},
                      {"robot", d.robot},
                      {"instruction", d.instruction},
                      {"seed", d.seed},
                      {"success", d.success},
                      {"steps", d.actions.size()}});
    for (const auto& o : d.observations) {
      payload.append(reinterpret_cast<const char*>(o.data()), o.size() * sizeof(double));
    }
    for (const auto& a : d.actions) {
      payload.append(reinterpret_cast<const char*>(a.data()), a.size() * sizeof(double));
    }
  }
  const std::string body = header.dump() + "\n" + payload;
  return std::string(detail::kDemoMagic) + "fnv1a64 " + policy::fingerprint(body) + "\n" + body;
}

/// Writes format_demos(demos) to `path` atomically; throws core::FileError naming the file when
/// it cannot be written.
inline void save_demos(const std::filesystem::path& path, std::span<const Demo> demos) {
  core::write_file_atomic(path, format_demos(demos));
}

/// Reads the bytes of a demonstration file (`text`, as format_demos makes them), naming `file`
/// in its errors; throws core::FileError naming the field when it is not a demonstration file,
/// truncated or corrupted.
[[nodiscard]] inline std::vector<Demo> parse_demos(std::string_view text, const std::string& file) {
  if (text.compare(0, detail::kDemoMagic.size(), detail::kDemoMagic) != 0) {
    throw core::FileError(file, "", "not an lrft demonstration file (bad magic line)");
  }
  const std::size_t sum_end = text.find('\n', detail::kDemoMagic.size());
  if (sum_end == std::string::npos) throw core::FileError(file, "", "truncated (no checksum line)");
  const std::string_view sum_line =
      text.substr(detail::kDemoMagic.size(), sum_end - detail::kDemoMagic.size());
  const std::string_view body = text.substr(sum_end + 1);
  if (sum_line.rfind("fnv1a64 ", 0) != 0 || sum_line.substr(8) != policy::fingerprint(body)) {
    throw core::FileError(file, "fnv1a64", "checksum mismatch: the file is corrupted or truncated");
  }
  const std::size_t header_end = body.find('\n');
  if (header_end == std::string::npos) throw core::FileError(file, "", "truncated (no header)");
  const nlohmann::json header = core::parse_json(body.substr(0, header_end), file);
  if (!header.is_array()) throw core::FileError(file, "", "the header is not an array of episodes");
  std::vector<Demo> demos;
  std::size_t at = header_end + 1;
  for (std::size_t i = 0; i < header.size(); ++i) {
    core::JsonObjectReader r(header[i], file, "episodes[" + std::to_string(i) + "]");
    Demo d;
    d.task = r.required<std::string>("task");
    d.robot = r.required<std::string>("robot");
    d.instruction = r.required<std::string>("instruction");
    const nlohmann::json& seed = r.at("seed");
    if (!seed.is_number_unsigned() &&
        !(seed.is_number_integer() && seed.get<std::int64_t>() >= 0)) {
      throw core::FileError(file, "episodes[" + std::to_string(i) + "].seed",
                            "expected a non-negative integer");
    }
    d.seed = seed.get<std::uint64_t>();
    d.success = r.required<bool>("success");
    const auto steps = r.required<std::size_t>("steps");
    // Bounded before multiplying: a huge count would wrap the byte count around.
    constexpr std::size_t step_bytes = (kStateDim + kActionDim) * sizeof(double);
    if (steps > (body.size() - at) / step_bytes)
      throw core::FileError(file, "", "truncated payload");
    const std::size_t bytes = steps * step_bytes;
    if (body.size() - at < bytes) throw core::FileError(file, "", "truncated payload");
    d.observations.resize(steps);
    d.actions.resize(steps);
    for (auto& o : d.observations) {
      std::memcpy(o.data(), body.data() + at, kStateDim * sizeof(double));
      at += kStateDim * sizeof(double);
    }
    for (auto& a : d.actions) {
      std::memcpy(a.data(), body.data() + at, kActionDim * sizeof(double));
      at += kActionDim * sizeof(double);
    }
    demos.push_back(std::move(d));
  }
  if (at != body.size()) throw core::FileError(file, "", "trailing bytes after the last episode");
  return demos;
}

/// Reads a file written by save_demos; throws core::FileError naming the file (and the field)
/// when it is missing, not a demonstration file, truncated or corrupted.
[[nodiscard]] inline std::vector<Demo> load_demos(const std::filesystem::path& path) {
  if (!std::filesystem::exists(path))
    throw core::FileError(path.string(), "", "demonstration file not found");
  return parse_demos(core::read_file(path), path.string());
}

/// The normalizers of a run: one for the observation state, one per robot for its actions.
///
/// State: quantile normalization (q01 -> -1, q99 -> +1) of every dimension that varies in the
/// demonstrations (the others pass through), then clamped to [-kStateClamp, kStateClamp].
/// Actions: quantile normalization per robot with clipping to [-1, 1]; the range of each
/// dimension is widened to at least `min_half_range` times the robot's nominal bound
/// (sim::ControlSpec translation_bound / rotation_bound in action units), so that the expert's
/// tiny orientation corrections are not stretched over the whole token range.
struct Normalizers {
  /// The state clamp after normalization.
  static constexpr double kStateClamp = 3.0;
  core::QuantileNormalizer state{{0.0}, {1.0}};             ///< State normalizer (46 dims).
  std::map<std::string, core::QuantileNormalizer> actions;  ///< Per robot (7 dims).

  /// Fits both on `demos`.
  [[nodiscard]] static Normalizers fit(std::span<const Demo> demos, double min_half_range = 0.25) {
    if (demos.empty()) throw core::InvalidArgument("Normalizers::fit: no demonstrations");
    std::size_t rows = 0;
    for (const Demo& d : demos) rows += d.observations.size();
    Eigen::MatrixXd states(static_cast<Index>(rows), static_cast<Index>(kStateDim));
    Index r = 0;
    for (const Demo& d : demos) {
      for (const auto& o : d.observations) {
        for (std::size_t k = 0; k < kStateDim; ++k) states(r, static_cast<Index>(k)) = o[k];
        ++r;
      }
    }
    const auto fitted = core::QuantileNormalizer::fit(states);
    std::vector<bool> varies(kStateDim);
    for (std::size_t k = 0; k < kStateDim; ++k)
      varies[k] = fitted.q99()[k] - fitted.q01()[k] > 1e-6;
    Normalizers n;
    n.state = core::QuantileNormalizer(fitted.q01(), fitted.q99(), varies, false);
    std::map<std::string, std::vector<const Demo*>> by_robot;
    for (const Demo& d : demos) by_robot[d.robot].push_back(&d);
    for (const auto& [robot_name, list] : by_robot) {
      std::size_t count = 0;
      for (const Demo* d : list) count += d->actions.size();
      Eigen::MatrixXd a(static_cast<Index>(count), static_cast<Index>(kActionDim));
      Index i = 0;
      for (const Demo* d : list) {
        for (const auto& act : d->actions) {
          for (std::size_t k = 0; k < kActionDim; ++k) a(i, static_cast<Index>(k)) = act[k];
          ++i;
        }
      }
      const auto q = core::QuantileNormalizer::fit(a);
      auto robot = sim::find_robot(robot_name);
      if (!robot) throw core::InvalidArgument("Normalizers::fit: " + robot.error().message);
      const sim::ControlSpec spec = sim::control_spec(**robot);
      std::vector<double> lo = q.q01(), hi = q.q99();
      for (std::size_t k = 0; k + 1 < kActionDim; ++k) {
        const double bound = k < 3 ? spec.translation_bound / spec.translation_scale
                                   : spec.rotation_bound / spec.rotation_scale;
        const double centre = 0.5 * (lo[k] + hi[k]);
        const double half = std::max(0.5 * (hi[k] - lo[k]), min_half_range * bound);
        lo[k] = centre - half;
        hi[k] = centre + half;
      }
      if (hi[kActionDim - 1] - lo[kActionDim - 1] < 1e-6)
        hi[kActionDim - 1] = lo[kActionDim - 1] + 1.0;
      n.actions.emplace(robot_name, core::QuantileNormalizer(lo, hi, {}, true));
    }
    return n;
  }

  /// The normalized state as the policy reads it (float).
  [[nodiscard]] std::vector<float> state_features(const sim::Observation& obs) const {
    Eigen::MatrixXd in(1, static_cast<Index>(kStateDim));
    for (std::size_t k = 0; k < kStateDim; ++k) in(0, static_cast<Index>(k)) = obs[k];
    Eigen::MatrixXd out(1, in.cols());
    if (auto done = state.normalize<double>(in, out); !done) {
      throw core::InvalidArgument("Normalizers: observation: " + done.error().message);
    }
    std::vector<float> f(kStateDim);
    for (std::size_t k = 0; k < kStateDim; ++k) {
      f[k] =
          static_cast<float>(std::clamp(out(0, static_cast<Index>(k)), -kStateClamp, kStateClamp));
    }
    return f;
  }

  /// The action normalizer of `robot`; throws InvalidArgument naming an unknown robot.
  [[nodiscard]] const core::QuantileNormalizer& action(const std::string& robot) const {
    const auto it = actions.find(robot);
    if (it == actions.end())
      throw core::InvalidArgument("Normalizers: no action statistics for robot '" + robot + "'");
    return it->second;
  }

  /// {"state": ..., "actions": {robot: ...}}.
  [[nodiscard]] nlohmann::json to_json() const {
    nlohmann::json a = nlohmann::json::object();
    for (const auto& [name, q] : actions) a[name] = q.to_json();
    return {{"state", state.to_json()}, {"actions", a}};
  }

  /// Reads what to_json writes; throws core::FileError naming `source` and the field.
  [[nodiscard]] static Normalizers from_json(const nlohmann::json& j, const std::string& source) {
    core::JsonObjectReader r(j, source, "");
    Normalizers n;
    n.state = core::QuantileNormalizer::from_json(r.at("state"), source);
    const auto& a = r.at("actions");
    if (!a.is_object()) throw core::FileError(source, "actions", "expected an object of robots");
    for (const auto& [name, q] : a.items())
      n.actions.emplace(name, core::QuantileNormalizer::from_json(q, source));
    return n;
  }
};

/// The normalized H x D chunk of `demo` starting at step `t`; steps past the episode's end are
/// padded with "hold": zero translation and rotation, the last gripper command.
[[nodiscard]] inline core::ActionChunk demo_chunk(const Demo& demo, std::size_t t, Index horizon,
                                                  const core::QuantileNormalizer& normalizer) {
  Eigen::MatrixXd raw(horizon, static_cast<Index>(kActionDim));
  for (Index k = 0; k < horizon; ++k) {
    const std::size_t s = t + static_cast<std::size_t>(k);
    Action a{};
    if (s < demo.actions.size()) {
      a = demo.actions[s];
    } else {
      a[kActionDim - 1] = demo.actions.back()[kActionDim - 1];
    }
    for (std::size_t d = 0; d < kActionDim; ++d) raw(k, static_cast<Index>(d)) = a[d];
  }
  core::ActionChunk out(horizon, static_cast<Index>(kActionDim));
  if (auto done = normalizer.normalize<double>(raw, out); !done) {
    throw core::InvalidArgument("demo_chunk: task " + demo.task + ": " + done.error().message);
  }
  return out;
}

/// One training example.
struct Example {
  std::string task;                 ///< Task name.
  std::vector<float> state;         ///< Normalized state at the chunk's first step.
  std::vector<std::int32_t> words;  ///< Instruction word ids.
  core::TokenIds target;            ///< The chunk's FAST tokens followed by eos.
  core::ActionChunk chunk;          ///< The normalized chunk (the reward's CTAR target).
};

/// Chunks every `stride` steps of each demo (from step 0), normalized with the robot's normalizer.
[[nodiscard]] inline std::vector<core::ActionChunk> demo_chunks(std::span<const Demo* const> demos,
                                                                Index horizon, std::size_t stride,
                                                                const Normalizers& normalizers) {
  std::vector<core::ActionChunk> out;
  for (const Demo* d : demos) {
    const auto& q = normalizers.action(d->robot);
    for (std::size_t t = 0; t < d->actions.size(); t += stride)
      out.push_back(demo_chunk(*d, t, horizon, q));
  }
  return out;
}

/// The examples of `demos`: a chunk every `stride` steps, tokenized with `tokenizer` and
/// followed by `eos`. Throws InvalidArgument when a chunk does not encode or its tokens do not
/// fit `max_tokens` (eos included).
[[nodiscard]] inline std::vector<Example> make_examples(std::span<const Demo* const> demos,
                                                        Index horizon, std::size_t stride,
                                                        const Normalizers& normalizers,
                                                        const tokenizer::FastTokenizer& tokenizer,
                                                        const policy::WordVocabulary& words,
                                                        core::TokenId eos, Index max_tokens) {
  std::vector<Example> out;
  tokenizer::FastTokenizer::Scratch scratch;
  for (const Demo* d : demos) {
    const auto& q = normalizers.action(d->robot);
    const auto word_ids = words.encode(d->instruction);
    for (std::size_t t = 0; t < d->actions.size(); t += stride) {
      Example e;
      e.task = d->task;
      e.state = normalizers.state_features(d->observations[t]);
      e.words = word_ids;
      e.chunk = demo_chunk(*d, t, horizon, q);
      if (auto enc = tokenizer.encode_into(e.chunk, e.target, scratch); !enc) {
        throw core::InvalidArgument("make_examples: task " + d->task + " step " +
                                    std::to_string(t) +
                                    ": the chunk does not encode: " + enc.error().message);
      }
      e.target.push_back(eos);
      if (static_cast<Index>(e.target.size()) > max_tokens) {
        throw core::InvalidArgument("make_examples: task " + d->task + " step " +
                                    std::to_string(t) + ": " + std::to_string(e.target.size()) +
                                    " tokens exceed the policy's " + std::to_string(max_tokens) +
                                    " (raise --context)");
      }
      out.push_back(std::move(e));
    }
  }
  return out;
}

}  // namespace lrft::examples::trainer
