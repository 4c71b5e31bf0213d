#pragma once
// `lrft decode`: decodes FAST token ids (JSON Lines) to action chunks.

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <string_view>

namespace lrft::cli {

inline constexpr std::string_view kDecodeUsage =
    "usage: lrft decode --tokenizer DIR --horizon H --dim D\n"
    "                   [--mode strict|reference|pad-or-truncate|prefix-rows] < ids.jsonl\n"
    "\n"
    "Reads JSON Lines {\"ids\": [...]} and writes {\"valid\": true, \"actions\": [[...]]} or\n"
    "{\"valid\": false, \"error\": \"...\"} per line. --mode reference reproduces the Python\n"
    "processor (invalid UTF-8 as U+FFFD, an all-zero chunk where it fails, with the reason).\n";

/// Parses --mode of `lrft decode`.
inline tokenizer::DecodeMode parse_decode_mode(const std::string& text) {
  if (text == "strict") return tokenizer::DecodeMode::strict;
  if (text == "reference") return tokenizer::DecodeMode::reference;
  if (text == "pad-or-truncate") return tokenizer::DecodeMode::pad_or_truncate;
  if (text == "prefix-rows") return tokenizer::DecodeMode::prefix_rows;
  throw UsageError("--mode must be strict, reference, pad-or-truncate or prefix-rows, got '" +
                   text + "'");
}

/// `lrft decode`: one {"valid", "actions"} line per {"ids"} line of io.in. Throws UsageError
/// for a bad command line, other exceptions for a missing tokenizer.
inline int decode_main(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"tokenizer", "horizon", "dim", "mode"}, {"help"});
  if (args.flag("help")) {
    io.out << kDecodeUsage;
    return 0;
  }
  const long long h = Args::parse_int("horizon", args.required("horizon"));
  const long long d = Args::parse_int("dim", args.required("dim"));
  if (h <= 0 || d <= 0) throw UsageError("--horizon and --dim must be positive");
  const tokenizer::DecodeOptions options{parse_decode_mode(args.get("mode", "strict"))};
  const auto tok = tokenizer::FastTokenizer::load(args.required("tokenizer"));
  const auto& scale = tok.scale();
  if (scale.size() != 1 && static_cast<long long>(scale.size()) != d) {
    throw UsageError("--dim " + std::to_string(d) + " disagrees with the tokenizer's " +
                     std::to_string(scale.size()) + " per-dimension scales");
  }
  const core::ChunkShape shape{static_cast<core::Index>(h), static_cast<core::Index>(d)};
  tokenizer::FastTokenizer::Scratch scratch;
  core::TokenIds ids;
  core::ActionChunk out;
  return for_each_json_line(io, [&](const nlohmann::json& line, std::size_t number) {
    if (!line.is_object() || !line.contains("ids") || !line["ids"].is_array()) {
      throw LineError(number, "expected an object with an array field \"ids\"");
    }
    ids.clear();
    for (std::size_t i = 0; i < line["ids"].size(); ++i) {
      const auto& v = line["ids"][i];
      if (!v.is_number_integer() ||
          (v.is_number_unsigned() &&
           v.get<std::uint64_t>() > std::numeric_limits<core::TokenId>::max()) ||
          (!v.is_number_unsigned() &&
           (v.get<std::int64_t>() < std::numeric_limits<core::TokenId>::min() ||
            v.get<std::int64_t>() > std::numeric_limits<core::TokenId>::max()))) {
        throw LineError(number, "ids[" + std::to_string(i) + "] is not a 32-bit integer");
      }
      ids.push_back(static_cast<core::TokenId>(v.get<std::int64_t>()));
    }
    const auto r = tok.decode_into(ids, shape, out, scratch, options);
    if (!r) {
      nlohmann::json reply = {
          {"valid", false},
          {"error", std::string(core::to_string(r.error().code)) + ": " + r.error().message}};
      if (options.mode == tokenizer::DecodeMode::reference) reply["actions"] = chunk_to_json(out);
      return reply;
    }
    return nlohmann::json{{"valid", true}, {"actions", chunk_to_json(out)}};
  });
}

/// The `lrft decode` subcommand.
[[nodiscard]] inline Command decode_command() {
  return {"decode", "decode FAST token ids (JSON Lines) to action chunks", decode_main,
          kDecodeUsage};
}

/// `lrft decode` as main runs it: a usage error prints the message and the usage (exit status
/// 2), any other error the message (1), a bad input line named by its number.
inline int run_decode(std::span<const std::string> argv, Io io) {
  return run_command(decode_command(), argv, io);
}

}  // namespace lrft::cli
