#pragma once
// `lrft decode`: decodes FAST token ids (JSON Lines or .npy) to action chunks (JSON Lines or
// .npy). The common line {"ids": [...]} is read and its reply written without a JSON document
// (cli/json_fast.hpp); any other line goes through nlohmann::json as before.

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"
#include "cli/json_fast.hpp"
#include "cli/tokenizer_option.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/npy.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <fstream>
#include <limits>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

inline constexpr std::string_view kDecodeUsage =
    "usage: lrft decode --tokenizer DIR --horizon H --dim D\n"
    "                   [--mode strict|reference|pad-or-truncate|prefix-rows]\n"
    "                   [--ids ids.jsonl|ids.npy] [--out chunks.jsonl|chunks.npy [--float32]\n"
    "                   [--valid valid.npy]] [< ids.jsonl] [> chunks.jsonl]\n"
    "\n"
    "Reads JSON Lines {\"ids\": [...]} and writes {\"valid\": true, \"actions\": [[...]]} or\n"
    "{\"valid\": false, \"error\": \"...\"} per line. --mode reference reproduces the Python\n"
    "processor (invalid UTF-8 as U+FFFD, an all-zero chunk where it fails, with the reason).\n"
    "--ids reads the ids from a file instead of the standard input: JSON Lines, or a .npy of\n"
    "int32 or int64 of shape N x L whose rows' trailing -1s are padding (what lrft encode --out\n"
    "ids.npy writes). --out writes to a file instead of the standard output: JSON Lines, or with\n"
    "the extension .npy the N decoded chunks as one float64 array of shape N x H x D (float32\n"
    "with --float32), a row that does not decode holding the chunk its mode leaves (all zeros\n"
    "but in --mode reference); --valid then writes which rows decoded (bool, N), and the count\n"
    "of those that did not, with the first one's error, goes to the standard error.\n";

/// Parses --mode of `lrft decode`.
inline tokenizer::DecodeMode parse_decode_mode(const std::string& text) {
  if (text == "strict") return tokenizer::DecodeMode::strict;
  if (text == "reference") return tokenizer::DecodeMode::reference;
  if (text == "pad-or-truncate") return tokenizer::DecodeMode::pad_or_truncate;
  if (text == "prefix-rows") return tokenizer::DecodeMode::prefix_rows;
  throw UsageError("--mode must be strict, reference, pad-or-truncate or prefix-rows, got '" +
                   text + "'");
}

/// Token ids from a .npy file of int32 or int64, N x L, trailing -1s of a row being padding,
/// read from the file row by row as they are asked for (core::NpyReader).
class NpyIds {
 public:
  explicit NpyIds(const std::string& path) : file_(path) {
    const auto& header = file_.header();
    if (header.dtype != "<i4" && header.dtype != "<i8") {
      throw core::FileError(file_.path(), "descr", "expected int32 or int64, got " + header.dtype);
    }
    if (header.shape.size() != 2) throw core::FileError(file_.path(), "shape", "expected N x L");
  }

  /// The number of rows, N.
  [[nodiscard]] std::size_t size() const noexcept { return file_.rows(); }

  /// Row `i` without its trailing -1s into `ids`; throws FileError for a value beyond 32 bits.
  void get(std::size_t i, core::TokenIds& ids) {
    row_.resize(file_.row_size());
    file_.read_row(i, row_);
    std::size_t length = row_.size();
    while (length > 0 && row_[length - 1] == -1) --length;
    ids.resize(length);
    for (std::size_t j = 0; j < length; ++j) {
      if (row_[j] < std::numeric_limits<core::TokenId>::min() ||
          row_[j] > std::numeric_limits<core::TokenId>::max()) {
        throw core::FileError(file_.path(), "",
                              "row " + std::to_string(i) + ", column " + std::to_string(j) +
                                  " is not a 32-bit integer");
      }
      ids[j] = static_cast<core::TokenId>(row_[j]);
    }
  }

 private:
  core::NpyReader file_;
  std::vector<double> row_;  // one row, widened
};

/// The ids of a JSON Lines record {"ids": [...]} into `ids`, as the full JSON reader checks them.
inline void ids_from_json_line(const nlohmann::json& line, std::size_t number,
                               core::TokenIds& ids) {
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
}

/// `lrft decode`: one {"valid", "actions"} line per {"ids"} line of io.in (or per row of
/// --ids). With `preloaded` given, it is the tokenizer and --tokenizer is not taken. Throws
/// UsageError for a bad command line, other exceptions for a missing tokenizer or file.
inline int decode_main(std::span<const std::string> argv, Io io,
                       const tokenizer::FastTokenizer* preloaded = nullptr) {
  TokenizerOption tokenizer_option(preloaded);
  const Args args(argv, tokenizer_option.options({"horizon", "dim", "mode", "ids", "out", "valid"}),
                  {"help", "float32"});
  if (args.flag("help")) {
    io.out << kDecodeUsage;
    return 0;
  }
  const long long h = Args::parse_int("horizon", args.required("horizon"));
  const long long d = Args::parse_int("dim", args.required("dim"));
  if (h <= 0 || d <= 0) throw UsageError("--horizon and --dim must be positive");
  const tokenizer::DecodeOptions options{parse_decode_mode(args.get("mode", "strict"))};
  const std::string ids_path = args.get("ids", "");
  const std::string out_path = args.get("out", "");
  const bool npy_out = !out_path.empty() && is_npy(out_path);
  if ((args.flag("float32") || args.has("valid")) && !npy_out) {
    throw UsageError("--float32 and --valid go with --out chunks.npy");
  }
  const tokenizer::FastTokenizer& tok = tokenizer_option.get(args);
  const auto& scale = tok.scale();
  if (scale.size() != 1 && static_cast<long long>(scale.size()) != d) {
    throw UsageError("--dim " + std::to_string(d) + " disagrees with the tokenizer's " +
                     std::to_string(scale.size()) + " per-dimension scales");
  }
  const core::ChunkShape shape{static_cast<core::Index>(h), static_cast<core::Index>(d)};
  std::ostringstream out_file;  // the text of --out chunks.jsonl
  std::ostream& out = out_path.empty() ? io.out : out_file;
  // --out chunks.npy: the chunks, written as they decode.
  std::optional<core::NpyWriter> chunks_out;
  if (npy_out) {
    chunks_out.emplace(
        out_path,
        std::vector<std::size_t>{static_cast<std::size_t>(h), static_cast<std::size_t>(d)},
        args.flag("float32"));
  }
  std::vector<double> row;          // one chunk in C order
  std::vector<std::uint8_t> valid;  // which of them decoded
  std::size_t failures = 0;
  std::string first_failure;

  tokenizer::FastTokenizer::Scratch scratch;
  core::TokenIds ids;
  core::ActionChunk chunk;
  // Decodes `ids` and appends its reply line to `text` (nothing for --out chunks.npy).
  auto decode = [&](std::string& text, auto&& where) {
    const auto r = tok.decode_into(ids, shape, chunk, scratch, options);
    if (npy_out) {
      row.clear();
      for (core::Index t = 0; t < shape.horizon; ++t) {
        for (core::Index k = 0; k < shape.dim; ++k) row.push_back(chunk(t, k));
      }
      chunks_out->append(row);
      valid.push_back(r ? 1 : 0);
      if (!r && failures++ == 0) {
        first_failure = where() + ": " + std::string(core::to_string(r.error().code)) + ": " +
                        r.error().message;
      }
      return;
    }
    if (r) {
      text += "{\"actions\":";
      json_fast::append_chunk(text, chunk);
      text += ",\"valid\":true}";
      return;
    }
    // {"actions" (in --mode reference), "error", "valid"}: the keys sorted, as dump() prints them
    text += '{';
    if (options.mode == tokenizer::DecodeMode::reference) {
      text += "\"actions\":";
      json_fast::append_chunk(text, chunk);
      text += ',';
    }
    text += "\"error\":";
    text += nlohmann::json(std::string(core::to_string(r.error().code)) + ": " + r.error().message)
                .dump();
    text += ",\"valid\":false}";
  };

  if (!ids_path.empty() && is_npy(ids_path)) {
    NpyIds rows(ids_path);
    if (npy_out) valid.reserve(rows.size());
    std::string text;
    LineWriter lines(out);
    for (std::size_t i = 0; i < rows.size(); ++i) {
      rows.get(i, ids);
      text.clear();
      decode(text, [&] { return "row " + std::to_string(i); });
      lines.line(text);
    }
  } else {
    std::ifstream file;
    const int status =
        for_each_line(Io{input_stream(ids_path, file, io.in), out, io.err},
                      [&](std::string_view text, std::size_t number, std::string& reply) {
                        if (!json_fast::read_ids_line(text, ids)) {
                          ids_from_json_line(parse_json_line(text, number), number, ids);
                        }
                        decode(reply, [&] { return "line " + std::to_string(number); });
                      });
    if (status != 0) return status;
  }
  if (npy_out) {
    chunks_out->finish();
    if (args.has("valid")) {
      const std::vector<std::size_t> n{valid.size()};
      core::write_npy_bool(args.required("valid"), n, valid);
    }
    if (failures != 0) {
      io.err << "lrft decode: " << failures << " of " << valid.size()
             << " did not decode; the first, " << first_failure << "\n";
    }
  } else if (!out_path.empty()) {
    core::write_file_atomic(out_path, out_file.str());
  }
  io.out.flush();
  return 0;
}

/// The `lrft decode` subcommand.
[[nodiscard]] inline Command decode_command() {
  return {"decode", "decode FAST token ids (JSON Lines) to action chunks",
          [](std::span<const std::string> argv, Io io) { return decode_main(argv, io); },
          kDecodeUsage};
}

/// `lrft decode` as main runs it: a usage error prints the message and the usage (exit status
/// 2), any other error the message (1), a bad input line named by its number.
inline int run_decode(std::span<const std::string> argv, Io io) {
  return run_command(decode_command(), argv, io);
}

}  // namespace lrft::cli
