#pragma once
// `lrft encode`: encodes action chunks (JSON Lines) to FAST token ids.

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

#include <span>
#include <string>
#include <string_view>

namespace lrft::cli {

inline constexpr std::string_view kEncodeUsage =
    "usage: lrft encode --tokenizer DIR < chunks.jsonl > ids.jsonl\n"
    "\n"
    "Reads JSON Lines {\"actions\": [[D numbers] x H]} and writes {\"ids\": [...]} per line, with\n"
    "the FAST tokenizer in DIR (Hugging Face layout).\n";

/// `lrft encode`: one {"ids"} line per {"actions"} line of io.in. Throws UsageError for a bad
/// command line, other exceptions for a missing tokenizer.
inline int encode_main(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"tokenizer"}, {"help"});
  if (args.flag("help")) {
    io.out << kEncodeUsage;
    return 0;
  }
  const auto tok = tokenizer::FastTokenizer::load(args.required("tokenizer"));
  tokenizer::FastTokenizer::Scratch scratch;
  core::TokenIds ids;
  return for_each_json_line(io, [&](const nlohmann::json& line, std::size_t number) {
    const auto chunk = chunk_from_json(line, number);
    if (auto r = tok.encode_into(chunk, ids, scratch); !r) {
      throw LineError(number,
                      std::string(core::to_string(r.error().code)) + ": " + r.error().message);
    }
    return nlohmann::json{{"ids", ids}};
  });
}

/// The `lrft encode` subcommand.
[[nodiscard]] inline Command encode_command() {
  return {"encode", "encode action chunks (JSON Lines) to FAST token ids", encode_main,
          kEncodeUsage};
}

/// `lrft encode` as main runs it: a usage error prints the message and the usage (exit status
/// 2), any other error the message (1), a bad input line named by its number.
inline int run_encode(std::span<const std::string> argv, Io io) {
  return run_command(encode_command(), argv, io);
}

}  // namespace lrft::cli
