// Fuzz target: the command line's JSON inputs, read by the subcommands' own entry points
// (examples/cli): `score`, `encode` and `decode` (JSON Lines on stdin), `grpo` (one JSON batch
// on stdin) and `metrics` (a success-matrix file). score, encode and decode run with the fuzz
// tokenizer passed loaded (what --tokenizer would load from its directory), so that an input
// costs what its lines cost. The first byte picks the command (and decode's mode and shape),
// the rest is the input.
//
// Invariants:
//  - score, encode, decode: no exception escapes (a bad line is reported, status 1); status 0
//    means one output line per non-blank input line; every output line is a JSON object:
//    score's terms finite with FCR in {0, 1}, QACR and CTAR in [0, 1]; decode's actions H x D
//    finite numbers when valid (or in --mode reference), which read back bit for bit to the
//    library's decode of the line's ids in the same mode (and it succeeds exactly when the
//    line is valid); encode's ids within the vocabulary;
//  - grpo, metrics: status 0 with one JSON object, or core::FileError, nothing else; grpo gives
//    one advantage per reward.

#include "fast_fixture.hpp"
#include "fuzz_target.hpp"

#include "cli/decode_command.hpp"
#include "cli/encode_command.hpp"
#include "cli/grpo_command.hpp"
#include "cli/metrics_command.hpp"
#include "cli/score_command.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>

#include <bit>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

namespace cli_jsonl_fuzzer_detail {

std::vector<nlohmann::json> output_lines(const std::string& text) {
  std::vector<nlohmann::json> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::exception&) {
      LRFT_FUZZ_CHECK(!"a command printed a line that is not JSON");
    }
    LRFT_FUZZ_CHECK(j.is_object());
    lines.push_back(std::move(j));
  }
  return lines;
}

std::vector<std::string> non_blank(const std::string& text) {
  std::istringstream in(text);
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line))
    if (line.find_first_not_of(" \t\r") != std::string::npos) lines.push_back(line);
  return lines;
}

bool finite_number(const nlohmann::json& v) {
  return v.is_number() && std::isfinite(v.get<double>());
}

}  // namespace cli_jsonl_fuzzer_detail

LRFT_FUZZ_TARGET(cli_jsonl_fuzzer) {
  using namespace cli_jsonl_fuzzer_detail;
  namespace cli = lrft::cli;
  if (size < 1) return 0;
  const std::uint8_t selector = data[0];
  const std::string input(lrft::fuzz::as_text(data + 1, size - 1));
  const auto& tokenizer = lrft::fuzz::fast_tokenizer();
  const auto vocab = tokenizer.vocab_size();
  std::istringstream in(input);
  std::ostringstream out;
  std::ostringstream err;
  const cli::Io io{in, out, err};
  switch (selector % 5) {
    case 0: {  // score
      const std::vector<std::string> argv = {"--decode",
                                             selector & 0x80 ? "pad_or_truncate" : "strict"};
      int status = -1;
      try {
        status = cli::score_main(argv, io, &tokenizer);
      } catch (...) {
        LRFT_FUZZ_CHECK(!"lrft score let an exception escape");
      }
      LRFT_FUZZ_CHECK(status == 0 || status == 1);
      const auto lines = output_lines(out.str());
      if (status == 0) LRFT_FUZZ_CHECK(lines.size() == non_blank(input).size());
      for (const auto& j : lines) {
        LRFT_FUZZ_CHECK(j.at("valid").is_boolean());
        for (const char* key : {"fcr", "qacr", "ctar", "reward"})
          LRFT_FUZZ_CHECK(finite_number(j.at(key)));
        const double fcr = j.at("fcr").get<double>();
        LRFT_FUZZ_CHECK((fcr == 1.0) == j.at("valid").get<bool>() && (fcr == 0.0 || fcr == 1.0));
        for (const char* key : {"qacr", "ctar"})
          LRFT_FUZZ_CHECK(j.at(key).get<double>() >= 0.0 && j.at(key).get<double>() <= 1.0);
        LRFT_FUZZ_CHECK(j.at("error").is_null() == j.at("valid").get<bool>());
      }
      break;
    }
    case 1:    // encode
    case 2: {  // decode
      const bool encode = selector % 5 == 1;
      const char* modes[] = {"strict", "reference", "pad-or-truncate", "prefix-rows"};
      const long long h = 1 + (selector >> 3) % 8;
      const long long d = 1 + (selector >> 6);
      const char* mode = modes[(selector >> 3) % 4];
      const std::vector<std::string> argv =
          encode ? std::vector<std::string>{}
                 : std::vector<std::string>{"--horizon",       std::to_string(h), "--dim",
                                            std::to_string(d), "--mode",          mode};
      int status = -1;
      try {
        status = encode ? cli::encode_main(argv, io, &tokenizer)
                        : cli::decode_main(argv, io, &tokenizer);
      } catch (...) {
        LRFT_FUZZ_CHECK(!"lrft encode / decode let an exception escape");
      }
      LRFT_FUZZ_CHECK(status == 0 || status == 1);
      const auto lines = output_lines(out.str());
      const auto inputs = non_blank(input);
      if (status == 0) LRFT_FUZZ_CHECK(lines.size() == inputs.size());
      LRFT_FUZZ_CHECK(lines.size() <= inputs.size());
      for (std::size_t i = 0; i < lines.size(); ++i) {
        const auto& j = lines[i];
        if (encode) {
          LRFT_FUZZ_CHECK(j.at("ids").is_array());
          for (const auto& id : j.at("ids"))
            LRFT_FUZZ_CHECK(id.is_number_integer() && id.get<std::int64_t>() >= 0 &&
                            id.get<std::uint64_t>() < vocab);
          continue;
        }
        const bool valid = j.at("valid").get<bool>();
        if (valid || j.contains("actions")) {
          // The line's ids, decoded by the library in the same mode: the printed doubles read
          // back to its chunk bit for bit.
          const auto ids = nlohmann::json::parse(inputs[i]).at("ids").get<lrft::core::TokenIds>();
          static lrft::tokenizer::FastTokenizer::Scratch scratch;
          lrft::core::ActionChunk chunk;
          const lrft::tokenizer::DecodeOptions options{cli::parse_decode_mode(mode)};
          const bool decoded =
              static_cast<bool>(tokenizer.decode_into(ids, {h, d}, chunk, scratch, options));
          LRFT_FUZZ_CHECK(decoded == valid);
          const auto& rows = j.at("actions");
          LRFT_FUZZ_CHECK(rows.is_array() && static_cast<long long>(rows.size()) == h);
          for (long long t = 0; t < h; ++t) {
            const auto& row = rows[static_cast<std::size_t>(t)];
            LRFT_FUZZ_CHECK(row.is_array() && static_cast<long long>(row.size()) == d);
            for (long long k = 0; k < d; ++k) {
              const auto& v = row[static_cast<std::size_t>(k)];
              LRFT_FUZZ_CHECK(finite_number(v));
              LRFT_FUZZ_CHECK(std::bit_cast<std::uint64_t>(v.get<double>()) ==
                              std::bit_cast<std::uint64_t>(chunk(t, k)));
            }
          }
        }
        if (!valid) LRFT_FUZZ_CHECK(j.at("error").is_string());
      }
      break;
    }
    case 3: {  // grpo
      const std::vector<std::string> argv;
      try {
        LRFT_FUZZ_CHECK(cli::grpo_main(argv, io) == 0);
      } catch (const lrft::core::FileError&) {
        return 0;
      }
      const auto lines = output_lines(out.str());
      LRFT_FUZZ_CHECK(lines.size() == 1);
      const auto rewards = nlohmann::json::parse(input).at("rewards");
      LRFT_FUZZ_CHECK(lines[0].at("advantages").size() == rewards.size());
      break;
    }
    default: {  // metrics
      static const auto path = lrft::fuzz::scratch_dir() / "success.json";
      lrft::core::write_file_atomic(path, input);
      const std::vector<std::string> argv = {"--success", path.string()};
      try {
        LRFT_FUZZ_CHECK(cli::metrics_main(argv, io) == 0);
      } catch (const lrft::core::FileError&) {
        return 0;
      }
      const auto lines = output_lines(out.str());
      LRFT_FUZZ_CHECK(lines.size() == 1 && lines[0].contains("tasks"));
      break;
    }
  }
  return 0;
}
