#pragma once
// `lrft score`: scores completions (JSON Lines of token ids) with the process reward (FCR,
// QACR, CTAR).

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/reward/fast_decoder.hpp>
#include <lrft/reward/process_reward.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace lrft::cli {

inline constexpr std::string_view kScoreUsage =
    "usage: lrft score --tokenizer DIR [--config reward.json] [--decode strict|pad_or_truncate]\n"
    "                  < completions.jsonl > rewards.jsonl\n"
    "\n"
    "Scores completions with the process reward r = omega * QACR + (1 - omega) * CTAR + lambda * "
    "FCR.\n"
    "Each input line is {\"pred\": [ids], \"target\": [ids], \"horizon\": H, \"dim\": D}, or\n"
    "{\"pred\": [ids], \"target_actions\": [[D numbers] x H]} (the target is then encoded with "
    "the\n"
    "tokenizer). Each output line is {\"valid\", \"fcr\", \"qacr\", \"ctar\", \"reward\", "
    "\"error\",\n"
    "\"coefficients\"} (the coefficient count the completion held; null when it did not decode "
    "that far).\n"
    "reward.json keys (defaults): alpha 5, beta 0.8, omega 0.7, lambda 0.1, pose_dims (all but "
    "the\n"
    "last), gripper_dims ([last]), gripper_threshold 0, lm_map null ({\"offset\": N},\n"
    "{\"from_end\": V, \"skip\": 128}, {\"table\": [...]}), eos_id null, strict_utf8 true, decode\n"
    "\"strict\" (\"pad_or_truncate\": QACR and CTAR read a wrong coefficient count padded or cut, "
    "as a\n"
    "FAST policy executes it; FCR stays the strict check). --decode overrides the file's decode.\n";

namespace detail {

inline core::TokenIds ids_from_json(const nlohmann::json& line, const char* field,
                                    std::size_t number) {
  if (!line.contains(field))
    throw LineError(number, std::string("missing field \"") + field + "\"");
  const auto& v = line.at(field);
  if (!v.is_array())
    throw LineError(number, std::string("\"") + field + "\" is not an array of ids");
  core::TokenIds ids;
  ids.reserve(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_number_integer() || v[i].get<std::int64_t>() < INT32_MIN ||
        v[i].get<std::int64_t>() > INT32_MAX) {
      throw LineError(number, std::string("\"") + field + "\"[" + std::to_string(i) +
                                  "] is not a 32-bit integer id");
    }
    ids.push_back(static_cast<core::TokenId>(v[i].get<std::int64_t>()));
  }
  return ids;
}

inline core::Index positive_from_json(const nlohmann::json& line, const char* field,
                                      std::size_t number) {
  if (!line.contains(field) || !line.at(field).is_number_integer() ||
      line.at(field).get<std::int64_t>() <= 0 || line.at(field).get<std::int64_t>() > 1'000'000) {
    throw LineError(number, std::string("\"") + field + "\" must be a positive integer");
  }
  return static_cast<core::Index>(line.at(field).get<std::int64_t>());
}

}  // namespace detail

/// `lrft score --tokenizer DIR [--config reward.json]`: JSON Lines of completions -> rewards.
/// Throws UsageError for a bad command line, other exceptions for bad files.
inline int score_main(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"tokenizer", "config", "decode"}, {"help"});
  if (args.flag("help")) {
    io.out << kScoreUsage;
    return 0;
  }
  reward::ProcessRewardOptions options;
  if (args.has("config")) {
    const auto path = args.required("config");
    options = reward::process_reward_options_from_json(core::read_json_file(path), path);
  }
  if (args.has("decode")) {
    try {
      options.decode = reward::reward_decode_from_string(args.required("decode"));
      options.validate();
    } catch (const core::InvalidArgument& e) {
      throw UsageError(std::string("--decode: ") + e.what());
    }
  }
  const auto tokenizer = tokenizer::FastTokenizer::load(args.required("tokenizer"));
  using Reward = reward::ProcessReward<tokenizer::FastTokenizer>;
  const Reward process_reward(tokenizer, options);
  Reward::Workspace workspace;
  tokenizer::FastTokenizer::Scratch encode_scratch;
  return for_each_json_line(io, [&](const nlohmann::json& line, std::size_t number) {
    if (!line.is_object()) throw LineError(number, "expected a JSON object");
    for (const auto& item : line.items()) {
      const auto& key = item.key();
      if (key != "pred" && key != "target" && key != "target_actions" && key != "horizon" &&
          key != "dim") {
        throw LineError(number, "unknown field \"" + key + "\"");
      }
    }
    const auto pred = detail::ids_from_json(line, "pred", number);
    std::optional<Reward::Target> target;
    if (line.contains("target_actions")) {
      if (line.contains("target"))
        throw LineError(number, "give \"target\" or \"target_actions\", not both");
      auto chunk = chunk_from_json(line, number, "target_actions");
      if (line.contains("horizon") &&
          detail::positive_from_json(line, "horizon", number) != chunk.rows()) {
        throw LineError(number, "\"horizon\" disagrees with target_actions");
      }
      if (line.contains("dim") && detail::positive_from_json(line, "dim", number) != chunk.cols()) {
        throw LineError(number, "\"dim\" disagrees with target_actions");
      }
      core::TokenIds ids;
      if (auto encoded = tokenizer.encode_into(chunk, ids, encode_scratch); !encoded) {
        throw LineError(number, "target_actions: " + encoded.error().message);
      }
      target = process_reward.make_target(std::move(ids), std::move(chunk));
    } else {
      const auto ids = detail::ids_from_json(line, "target", number);
      const core::ChunkShape shape{detail::positive_from_json(line, "horizon", number),
                                   detail::positive_from_json(line, "dim", number)};
      auto decoded = process_reward.decode_target(ids, shape, workspace);
      if (!decoded) throw LineError(number, decoded.error().message);
      target = std::move(*decoded);
    }
    const auto b = process_reward.score(pred, *target, workspace);
    return nlohmann::json{
        {"valid", b.valid},
        {"fcr", b.fcr},
        {"qacr", b.qacr},
        {"ctar", b.ctar},
        {"reward", b.total},
        {"error", b.error ? nlohmann::json(core::to_string(*b.error)) : nlohmann::json()},
        {"coefficients", b.coefficients >= 0 ? nlohmann::json(b.coefficients) : nlohmann::json()}};
  });
}

/// The `lrft score` subcommand.
[[nodiscard]] inline Command score_command() {
  return {"score", "score completions with the process reward (FCR, QACR, CTAR)", score_main,
          "(see lrft score --help)\n"};
}

/// `lrft score` as main runs it: a usage error prints the message and a pointer to --help (exit
/// status 2), any other error the message (1).
inline int run_score(std::span<const std::string> argv, Io io) {
  return run_command(score_command(), argv, io);
}

}  // namespace lrft::cli
