#pragma once
// `lrft encode`: encodes action chunks (JSON Lines or .npy) to FAST token ids (JSON Lines or
// .npy). The common line {"actions": [[...]]} is read and its reply written without a JSON
// document (cli/json_fast.hpp); any other line goes through nlohmann::json as before.

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"
#include "cli/json_fast.hpp"
#include "cli/tokenizer_option.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <span>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::cli {

inline constexpr std::string_view kEncodeUsage =
    "usage: lrft encode --tokenizer DIR [--actions chunks.npy|chunks.jsonl]\n"
    "                   [--out ids.jsonl|ids.npy] [< chunks.jsonl] [> ids.jsonl]\n"
    "\n"
    "Reads JSON Lines {\"actions\": [[D numbers] x H]} and writes {\"ids\": [...]} per line, with\n"
    "the FAST tokenizer in DIR (Hugging Face layout). --actions reads the chunks from a file\n"
    "instead of the standard input: a .npy of shape N x H x D (float32 or float64; N x D is N\n"
    "chunks of H = 1), or JSON Lines. --out writes the ids to a file instead of the standard\n"
    "output, once every chunk has encoded: JSON Lines, or with the extension .npy an int32\n"
    "array of shape N x L (L the longest chunk's id count) whose shorter rows are padded with -1\n"
    "(lrft decode --ids reads it back).\n";

/// The ids of many chunks, one after the other, and where each chunk's ids start.
struct IdRows {
  std::vector<core::TokenId> ids;
  std::vector<std::size_t> starts{0};  // row i is ids[starts[i], starts[i + 1])

  void push_back(core::TokenSpan row) {
    ids.insert(ids.end(), row.begin(), row.end());
    starts.push_back(ids.size());
  }
  [[nodiscard]] std::size_t size() const noexcept { return starts.size() - 1; }
};

/// Writes ids as an int32 .npy of shape N x L, rows shorter than L padded with -1.
inline void write_padded_ids(const std::string& path, const IdRows& rows) {
  std::size_t width = 0;
  for (std::size_t i = 0; i < rows.size(); ++i)
    width = std::max(width, rows.starts[i + 1] - rows.starts[i]);
  std::vector<std::int32_t> values(rows.size() * width, -1);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    std::copy(rows.ids.begin() + static_cast<std::ptrdiff_t>(rows.starts[i]),
              rows.ids.begin() + static_cast<std::ptrdiff_t>(rows.starts[i + 1]),
              values.begin() + static_cast<std::ptrdiff_t>(i * width));
  }
  const std::vector<std::size_t> shape{rows.size(), width};
  core::write_npy_int32(path, shape, values);
}

/// `lrft encode`: one {"ids"} line per {"actions"} line of io.in (or per chunk of --actions).
/// With `preloaded` given, it is the tokenizer and --tokenizer is not taken. Throws UsageError
/// for a bad command line, other exceptions for a missing tokenizer or file.
inline int encode_main(std::span<const std::string> argv, Io io,
                       const tokenizer::FastTokenizer* preloaded = nullptr) {
  TokenizerOption tokenizer_option(preloaded);
  const Args args(argv, tokenizer_option.options({"actions", "out"}), {"help"});
  if (args.flag("help")) {
    io.out << kEncodeUsage;
    return 0;
  }
  const tokenizer::FastTokenizer& tok = tokenizer_option.get(args);
  const std::string actions = args.get("actions", "");
  const std::string out_path = args.get("out", "");
  const bool npy_out = !out_path.empty() && is_npy(out_path);
  std::ostringstream out_file;  // the text of --out ids.jsonl
  std::ostream& out = out_path.empty() ? io.out : out_file;
  IdRows rows;  // the ids of --out ids.npy

  tokenizer::FastTokenizer::Scratch scratch;
  core::TokenIds ids;
  core::ActionChunk chunk;
  // Encodes `chunk` and appends its reply line to `text` (nothing for --out ids.npy); an error
  // is the message of the LineError or FileError that `fail` makes.
  auto encode = [&](const core::ChunkRef<double>& input, std::string& text, auto&& fail) {
    if (auto r = tok.encode_into(input, ids, scratch); !r) {
      throw fail(std::string(core::to_string(r.error().code)) + ": " + r.error().message);
    }
    if (npy_out) {
      rows.push_back(ids);
      return;
    }
    text += "{\"ids\":";
    json_fast::append_ids(text, ids);
    text += '}';
  };

  if (!actions.empty() && is_npy(actions)) {
    NpyChunks chunks(actions);
    if (npy_out) rows.starts.reserve(chunks.size() + 1);
    std::string text;
    LineWriter lines(out);
    for (std::size_t i = 0; i < chunks.size(); ++i) {
      chunks.get(i, chunk);
      text.clear();
      encode(chunk, text, [&](const std::string& message) {
        return core::FileError(actions, "", "chunk " + std::to_string(i) + ": " + message);
      });
      lines.line(text);
    }
  } else {
    std::ifstream file;
    std::vector<double> values;
    const int status = for_each_line(
        Io{input_stream(actions, file, io.in), out, io.err},
        [&](std::string_view text, std::size_t number, std::string& reply) {
          auto fail = [&](const std::string& message) { return LineError(number, message); };
          core::Index h = 0;
          core::Index d = 0;
          if (json_fast::read_actions_line(text, values, h, d)) {
            json_fast::fill_chunk(values, h, d, chunk);
            encode(chunk, reply, fail);
          } else {
            encode(chunk_from_json(parse_json_line(text, number), number), reply, fail);
          }
        });
    if (status != 0) return status;
  }
  if (npy_out) {
    write_padded_ids(out_path, rows);
  } else if (!out_path.empty()) {
    core::write_file_atomic(out_path, out_file.str());
  }
  io.out.flush();
  return 0;
}

/// The `lrft encode` subcommand.
[[nodiscard]] inline Command encode_command() {
  return {"encode", "encode action chunks (JSON Lines) to FAST token ids",
          [](std::span<const std::string> argv, Io io) { return encode_main(argv, io); },
          kEncodeUsage};
}

/// `lrft encode` as main runs it: a usage error prints the message and the usage (exit status
/// 2), any other error the message (1), a bad input line named by its number.
inline int run_encode(std::span<const std::string> argv, Io io) {
  return run_command(encode_command(), argv, io);
}

}  // namespace lrft::cli
