#pragma once
// `lrft sim`: forward kinematics, the task list, expert demonstrations and pictures of the
// built-in kinematic simulator.
#include "cli/args.hpp"
#include "cli/command.hpp"

#include <lrft/core/json_io.hpp>
#include <lrft/core/npy.hpp>
#include <lrft/sim.hpp>

#include <nlohmann/json.hpp>

#include <array>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

inline constexpr std::string_view kSimUsage =
    "usage: lrft sim fk --robot R --joints q1,q2,...\n"
    "       lrft sim tasks\n"
    "       lrft sim demos --task NAME --episodes N --seed S --out FILE.jsonl [--npy] [--horizon "
    "H]\n"
    "                      [--noise X]\n"
    "       lrft sim render --task NAME --seed S --out FILE.svg|FILE.png\n"
    "\n"
    "Robots: widowx250, google_robot, franka_panda. fk takes the arm joints in chain order (base\n"
    "to tool) and prints the tool pose in the base frame as JSON\n"
    "{\"position\": [x, y, z], \"rotation\": [[...], [...], [...]]}. demos runs the scripted "
    "expert\n"
    "on seeds S, S+1, ... and writes one JSON line per episode (task, seed, instruction,\n"
    "observations, actions raw and normalized, success); with --npy also FILE.npy, the normalized\n"
    "action chunks (every window of H steps, default 5) as an N x H x 7 array for `lrft fit`.\n"
    "render runs the expert on one seed and draws top and side views of the episode (PNG through\n"
    "rsvg-convert when it is installed).\n";

/// Parses --robot and --joints and prints the tool pose.
inline int sim_fk(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"robot", "joints"});
  const auto robot = sim::find_robot(args.required("robot"));
  if (!robot) throw UsageError(robot.error().message);
  const auto q = Args::parse_double_list("joints", args.required("joints"));
  if (q.size() != static_cast<std::size_t>((*robot)->dof())) {
    throw UsageError("--joints: " + (*robot)->name() + " has " + std::to_string((*robot)->dof()) +
                     " arm joints, got " + std::to_string(q.size()));
  }
  const auto pose = sim::tool_pose<double>(**robot, q);
  nlohmann::json out;
  out["position"] = {pose.translation.x(), pose.translation.y(), pose.translation.z()};
  out["rotation"] = nlohmann::json::array();
  for (int r = 0; r < 3; ++r)
    out["rotation"].push_back({pose.rotation(r, 0), pose.rotation(r, 1), pose.rotation(r, 2)});
  io.out << out.dump() << "\n";
  return 0;
}

/// Lists suites, tasks and instructions, one task per line.
inline int sim_tasks(std::span<const std::string> argv, Io io) {
  const Args args(argv, {});
  std::string suite;
  for (const auto& task : sim::all_tasks()) {
    if (task.suite != suite) {
      suite = task.suite;
      io.out << suite << ":\n";
    }
    io.out << "  " << task.name << "  [" << task.robot << ", " << task.max_steps << " steps]  \""
           << task.variants.front().instruction << "\"";
    if (task.variants.size() > 1) io.out << " (+" << task.variants.size() - 1 << " variants)";
    io.out << "\n";
  }
  return 0;
}

namespace detail {
inline const sim::TaskSpec& task_arg(const Args& args) {
  const auto task = sim::find_task(args.required("task"));
  if (!task) throw UsageError(task.error().message);
  return **task;
}
inline std::uint64_t seed_arg(const Args& args) {
  const long long seed = args.get_int("seed", 0);
  if (seed < 0) throw UsageError("--seed must be >= 0");
  return static_cast<std::uint64_t>(seed);
}
// Runs the expert on one episode; fills the JSON record when `record` is not null.
inline void run_expert_episode(sim::Env& env, std::uint64_t seed, double noise,
                               nlohmann::json* record,
                               std::vector<std::array<double, 7>>* normalized) {
  env.reset(seed);
  const sim::Expert expert({noise});
  core::Rng rng(seed ^ 0x5eedULL);
  nlohmann::json observations = nlohmann::json::array(), raw = nlohmann::json::array(),
                 norm = nlohmann::json::array();
  while (!env.done()) {
    const auto obs = env.observation();
    const auto action = expert.act(env, rng);
    const auto scaled = sim::normalize_action(env.control(), action);
    if (record != nullptr) {
      observations.push_back(obs);
      raw.push_back(action);
      norm.push_back(scaled);
    }
    if (normalized != nullptr) normalized->push_back(scaled);
    const auto step = env.step(action);
    if (!step)
      throw std::runtime_error("simulator rejected an expert action: " + step.error().message);
  }
  if (record != nullptr) {
    *record = {
        {"task", env.task().name},          {"seed", seed},         {"robot", env.robot().name()},
        {"instruction", env.instruction()}, {"steps", env.steps()}, {"success", env.success()},
        {"observations", observations},     {"actions", raw},       {"actions_normalized", norm}};
  }
}
}  // namespace detail

/// Writes expert demonstrations as JSON Lines (and, with --npy, normalized action chunks).
inline int sim_demos(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"task", "episodes", "seed", "out", "horizon", "noise"}, {"npy"});
  const auto& task = detail::task_arg(args);
  const long long episodes = args.get_int("episodes", 10);
  if (episodes <= 0) throw UsageError("--episodes must be positive");
  const long long horizon = args.get_int("horizon", 5);
  if (horizon <= 0) throw UsageError("--horizon must be positive");
  const double noise = args.get_double("noise", 0.1);
  if (noise < 0) throw UsageError("--noise must be >= 0");
  const std::uint64_t seed = detail::seed_arg(args);
  const std::filesystem::path out = args.required("out");
  std::ofstream file(out);
  if (!file) throw core::FileError(out.string(), "", "cannot open for writing");
  sim::Env env(task);
  std::vector<double> chunks;
  std::size_t chunk_count = 0;
  int solved = 0;
  for (long long e = 0; e < episodes; ++e) {
    nlohmann::json record;
    std::vector<std::array<double, 7>> normalized;
    detail::run_expert_episode(env, seed + static_cast<std::uint64_t>(e), noise, &record,
                               &normalized);
    solved += record["success"].get<bool>() ? 1 : 0;
    file << record.dump() << "\n";
    const auto h = static_cast<std::size_t>(horizon);
    for (std::size_t t = 0; t + h <= normalized.size(); ++t) {
      for (std::size_t k = 0; k < h; ++k)
        chunks.insert(chunks.end(), normalized[t + k].begin(), normalized[t + k].end());
      ++chunk_count;
    }
  }
  file.close();
  if (!file) throw core::FileError(out.string(), "", "write failed");
  nlohmann::json summary = {
      {"task", task.name}, {"episodes", episodes}, {"success", solved}, {"out", out.string()}};
  if (args.flag("npy")) {
    std::filesystem::path npy = out;
    npy.replace_extension(".npy");
    if (chunk_count == 0)
      throw std::runtime_error("no episode is as long as --horizon; no chunks to write");
    const std::array<std::size_t, 3> shape = {chunk_count, static_cast<std::size_t>(horizon), 7};
    core::write_npy(npy, shape, chunks);
    summary["npy"] = npy.string();
    summary["chunks"] = chunk_count;
  }
  io.out << summary.dump() << "\n";
  return 0;
}

/// Runs the expert on one seed and writes the picture.
inline int sim_render(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"task", "seed", "out", "noise"});
  const auto& task = detail::task_arg(args);
  const std::filesystem::path out = args.required("out");
  sim::Env env(task);
  detail::run_expert_episode(env, detail::seed_arg(args), args.get_double("noise", 0.1), nullptr,
                             nullptr);
  const std::string svg = sim::render_svg(env);
  if (out.extension() == ".png") {
    if (std::system("command -v rsvg-convert > /dev/null 2>&1") != 0) {
      throw std::runtime_error("writing PNG needs rsvg-convert; write an .svg instead");
    }
    std::filesystem::path svg_path = out;
    svg_path.replace_extension(".svg");
    core::write_file_atomic(svg_path, svg);
    const std::string command =
        "rsvg-convert -o '" + out.string() + "' '" + svg_path.string() + "'";
    if (out.string().find('\'') != std::string::npos || std::system(command.c_str()) != 0) {
      throw std::runtime_error("rsvg-convert failed on " + svg_path.string());
    }
  } else {
    core::write_file_atomic(out, svg);
  }
  io.out << nlohmann::json{{"task", task.name},
                           {"success", env.success()},
                           {"steps", env.steps()},
                           {"out", out.string()}}
                .dump()
         << "\n";
  return 0;
}

/// `lrft sim <fk|tasks|demos|render> ...`: without a sim command prints the usage on io.err and
/// returns 2, with --help on io.out. Throws UsageError for a bad command line.
inline int sim_main(std::span<const std::string> argv, Io io) {
  if (argv.empty() || argv[0] == "--help" || argv[0] == "help") {
    (argv.empty() ? io.err : io.out) << kSimUsage;
    return argv.empty() ? 2 : 0;
  }
  const auto rest = argv.subspan(1);
  if (argv[0] == "fk") return sim_fk(rest, io);
  if (argv[0] == "tasks") return sim_tasks(rest, io);
  if (argv[0] == "demos") return sim_demos(rest, io);
  if (argv[0] == "render") return sim_render(rest, io);
  throw UsageError("unknown sim command '" + argv[0] + "'");
}

/// The `lrft sim` subcommand.
[[nodiscard]] inline Command sim_command() {
  return {"sim", "kinematic simulator: fk, tasks, expert demos, render", sim_main, kSimUsage};
}

/// `lrft sim` as main runs it: a usage error prints the message and the usage (exit status 2),
/// any other error the message (1).
inline int run_sim(std::span<const std::string> argv, Io io) {
  return run_command(sim_command(), argv, io);
}

}  // namespace lrft::cli
