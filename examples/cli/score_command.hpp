#pragma once
// `lrft score`: scores completions (JSON Lines of token ids) with the process reward (FCR,
// QACR, CTAR).

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"
#include "cli/json_fast.hpp"
#include "cli/tokenizer_option.hpp"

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
#include <utility>
#include <vector>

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

/// The fields of a score line as the fast reader (cli/json_fast.hpp) reads them.
struct ScoreLine {
  core::TokenIds pred, target;
  std::vector<double> actions;  // target_actions, row after row
  core::Index rows = 0, cols = 0;
  std::int32_t horizon = 0, dim = 0;
  bool has_pred = false, has_target = false, has_actions = false, has_horizon = false,
       has_dim = false;
};

/// A score line in one of its two common shapes, every field well formed, none twice, nothing
/// that the full reader would reject; false for anything else (the full reader then reports it).
inline bool read_score_line(std::string_view text, ScoreLine& s) {
  s.has_pred = s.has_target = s.has_actions = s.has_horizon = s.has_dim = false;
  json_fast::Cursor c(text);
  if (!c.eat('{')) return false;
  auto positive = [&](std::int32_t& v, bool& seen) {
    if (seen || !c.int32(v) || v <= 0 || v > 1'000'000) return false;
    seen = true;
    return true;
  };
  do {
    std::string_view key;
    if (!c.key(key)) return false;
    bool ok = false;
    if (key == "pred" && !s.has_pred) {
      ok = s.has_pred = c.int32_array(s.pred);
    } else if (key == "target" && !s.has_target) {
      ok = s.has_target = c.int32_array(s.target);
    } else if (key == "target_actions" && !s.has_actions) {
      ok = s.has_actions = c.number_rows(s.actions, s.rows, s.cols);
    } else if (key == "horizon") {
      ok = positive(s.horizon, s.has_horizon);
    } else if (key == "dim") {
      ok = positive(s.dim, s.has_dim);
    }
    if (!ok) return false;
  } while (c.eat(','));
  if (!c.eat('}') || !c.at_end() || !s.has_pred) return false;
  if (s.has_actions) {
    return !s.has_target && (!s.has_horizon || s.horizon == s.rows) &&
           (!s.has_dim || s.dim == s.cols);
  }
  return s.has_target && s.has_horizon && s.has_dim;
}

/// Appends a reward breakdown as the JSON object of a score reply, keys sorted (as
/// nlohmann::json::dump prints it).
template <typename Breakdown>
void append_breakdown(std::string& out, const Breakdown& b) {
  out += "{\"coefficients\":";
  if (b.coefficients >= 0) {
    json_fast::append_int(out, b.coefficients);
  } else {
    out += "null";
  }
  out += ",\"ctar\":";
  json_fast::append_double(out, b.ctar);
  out += ",\"error\":";
  if (b.error) {
    out += nlohmann::json(std::string(core::to_string(*b.error))).dump();
  } else {
    out += "null";
  }
  out += ",\"fcr\":";
  json_fast::append_double(out, b.fcr);
  out += ",\"qacr\":";
  json_fast::append_double(out, b.qacr);
  out += ",\"reward\":";
  json_fast::append_double(out, b.total);
  out += b.valid ? ",\"valid\":true}" : ",\"valid\":false}";
}

}  // namespace detail

/// `lrft score --tokenizer DIR [--config reward.json]`: JSON Lines of completions -> rewards.
/// With `preloaded` given, it is the tokenizer and --tokenizer is not taken. Throws UsageError
/// for a bad command line, other exceptions for bad files.
inline int score_main(std::span<const std::string> argv, Io io,
                      const tokenizer::FastTokenizer* preloaded = nullptr) {
  TokenizerOption tokenizer_option(preloaded);
  const Args args(argv, tokenizer_option.options({"config", "decode"}), {"help"});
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
  const tokenizer::FastTokenizer& tokenizer = tokenizer_option.get(args);
  using Reward = reward::ProcessReward<tokenizer::FastTokenizer>;
  const Reward process_reward(tokenizer, options);
  Reward::Workspace workspace;
  tokenizer::FastTokenizer::Scratch encode_scratch;
  core::TokenIds encoded_target;
  core::ActionChunk target_chunk;
  detail::ScoreLine fast;
  // The target from actions (encoded with the tokenizer) or from ids (decoded).
  auto target_from_actions = [&](core::ActionChunk chunk, std::size_t number) {
    if (auto encoded = tokenizer.encode_into(chunk, encoded_target, encode_scratch); !encoded) {
      throw LineError(number, "target_actions: " + encoded.error().message);
    }
    return process_reward.make_target(encoded_target, std::move(chunk));
  };
  auto target_from_ids = [&](core::TokenSpan ids, core::ChunkShape shape, std::size_t number) {
    auto decoded = process_reward.decode_target(ids, shape, workspace);
    if (!decoded) throw LineError(number, decoded.error().message);
    return std::move(*decoded);
  };
  return for_each_line(io, [&](std::string_view text, std::size_t number, std::string& reply) {
    if (detail::read_score_line(text, fast)) {
      std::optional<Reward::Target> target;
      if (fast.has_actions) {
        json_fast::fill_chunk(fast.actions, fast.rows, fast.cols, target_chunk);
        target = target_from_actions(target_chunk, number);
      } else {
        target = target_from_ids(fast.target, {fast.horizon, fast.dim}, number);
      }
      detail::append_breakdown(reply, process_reward.score(fast.pred, *target, workspace));
      return;
    }
    const auto line = parse_json_line(text, number);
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
      target = target_from_actions(std::move(chunk), number);
    } else {
      const auto ids = detail::ids_from_json(line, "target", number);
      const core::ChunkShape shape{detail::positive_from_json(line, "horizon", number),
                                   detail::positive_from_json(line, "dim", number)};
      target = target_from_ids(ids, shape, number);
    }
    detail::append_breakdown(reply, process_reward.score(pred, *target, workspace));
  });
}

/// The `lrft score` subcommand.
[[nodiscard]] inline Command score_command() {
  return {"score", "score completions with the process reward (FCR, QACR, CTAR)",
          [](std::span<const std::string> argv, Io io) { return score_main(argv, io); },
          "(see lrft score --help)\n"};
}

/// `lrft score` as main runs it: a usage error prints the message and a pointer to --help (exit
/// status 2), any other error the message (1).
inline int run_score(std::span<const std::string> argv, Io io) {
  return run_command(score_command(), argv, io);
}

}  // namespace lrft::cli
