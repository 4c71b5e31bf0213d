#pragma once
// The FAST tokenizer's subcommands, `lrft fit`, `lrft encode` and `lrft decode`, as functions
// over Io streams so that tests can run them without a shell. Each returns the exit status:
// 0 success, 1 a data or file error (on io.err, a bad input line named by its number),
// 2 a usage error.

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/tokenizer/fast.hpp>

// --- scale tuning: `lrft fit --tune-scales`, logic in cli/scale_tuning.hpp ---
#if defined(LRFT_CLI_WITH_CERES)
#include "cli/scale_tuning.hpp"
#endif
// --- end scale tuning ---

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

/// Runs `body` and turns exceptions into messages on io.err and exit statuses, as main does.
template <typename Body>
int run_guarded(std::string_view name, std::string_view usage, Io io, Body&& body) {
  try {
    return body();
  } catch (const UsageError& e) {
    io.err << "lrft " << name << ": " << e.what() << "\n" << usage;
    return 2;
  } catch (const std::exception& e) {
    io.err << "lrft " << name << ": error: " << e.what() << "\n";
    return 1;
  }
}

// ---------------------------------------------------------------------------------------------
// lrft fit

inline constexpr std::string_view kFitUsage =
    "usage: lrft fit --actions FILE --out DIR [--vocab-size N] [--scale S|S1,S2,...]\n"
    "                [--min-frequency F] [--initial-alphabet range|none] [--max-token-length L]\n"
    "                [--alphabet-margin M]\n"
    "\n"
    "Fits a FAST tokenizer (as UniversalActionProcessor.fit: scale 10, vocab size 1024, min\n"
    "frequency 2, the whole coefficient range as initial alphabet, max token length 10000) to\n"
    "action chunks from FILE (.npy float32/float64 of shape N x H x D, or JSON Lines with one\n"
    "{\"actions\": [[D numbers] x H]} per line) and writes it to DIR in the Hugging Face layout.\n"
    "A comma-separated --scale gives one scale per dimension. --alphabet-margin M (default 0,\n"
    "the reference's) widens the alphabet by M coefficients on each side, so that chunks a little\n"
    "outside the fitting data still decode. Prints a summary.\n";

/// The options of `lrft fit`, parsed; later stages (scale tuning) add their own fields here.
struct FitCommandOptions {
  std::string actions;            ///< --actions FILE.
  std::string out;                ///< --out DIR.
  tokenizer::FastFitOptions fit;  ///< Everything FastTokenizer::fit takes.
};

/// The valued options `lrft fit` accepts; extend this set to add options.
inline std::set<std::string, std::less<>> fit_valued_options() {
  std::set<std::string, std::less<>> options = {"actions",          "out",
                                                "vocab-size",       "scale",
                                                "min-frequency",    "initial-alphabet",
                                                "max-token-length", "alphabet-margin"};
#if defined(LRFT_CLI_WITH_CERES)
  options.merge(scale_tuning_valued_options());  // scale tuning
#endif
  return options;
}

/// The flags `lrft fit` accepts.
inline std::set<std::string, std::less<>> fit_flag_options() {
  std::set<std::string, std::less<>> flags = {"help"};
#if defined(LRFT_CLI_WITH_CERES)
  flags.merge(scale_tuning_flag_options());  // scale tuning
#endif
  return flags;
}

/// Parses the options of `lrft fit`; throws UsageError.
inline FitCommandOptions parse_fit_options(const Args& args) {
  FitCommandOptions o;
  o.actions = args.required("actions");
  o.out = args.required("out");
  const long long vocab = args.get_int("vocab-size", static_cast<long long>(o.fit.vocab_size));
  if (vocab <= 0) throw UsageError("--vocab-size must be positive");
  o.fit.vocab_size = static_cast<std::size_t>(vocab);
  if (args.has("scale")) {
    o.fit.scale = Args::parse_double_list("scale", args.required("scale"));
    for (double s : o.fit.scale) {
      if (s == 0.0) throw UsageError("--scale must be non-zero");
    }
  }
  const long long min_frequency =
      args.get_int("min-frequency", static_cast<long long>(o.fit.min_frequency));
  if (min_frequency < 0) throw UsageError("--min-frequency must not be negative");
  o.fit.min_frequency = static_cast<std::uint64_t>(min_frequency);
  const std::string alphabet = args.get("initial-alphabet", "range");
  if (alphabet == "range") {
    o.fit.initial_alphabet = tokenizer::InitialAlphabet::range;
  } else if (alphabet == "none") {
    o.fit.initial_alphabet = tokenizer::InitialAlphabet::none;
  } else {
    throw UsageError("--initial-alphabet must be range or none, got '" + alphabet + "'");
  }
  const long long max_len = args.get_int("max-token-length", 10000);
  if (max_len <= 0) throw UsageError("--max-token-length must be positive");
  o.fit.max_token_length = static_cast<std::size_t>(max_len);
  const long long margin = args.get_int("alphabet-margin", 0);
  if (margin < 0) throw UsageError("--alphabet-margin must not be negative");
  if (margin > 0 && o.fit.initial_alphabet != tokenizer::InitialAlphabet::range) {
    throw UsageError("--alphabet-margin needs --initial-alphabet range");
  }
  o.fit.alphabet_margin = margin;
  return o;
}

/// What `lrft fit` reports about a fitted tokenizer on its chunks.
struct FitSummary {
  std::size_t chunks = 0;          ///< Number of chunks.
  std::int64_t alphabet_size = 0;  ///< max_token - min_token + 1.
  std::size_t vocab_size = 0;      ///< BPE vocabulary size.
  double mean_tokens = 0;          ///< Mean ids per chunk.
  std::vector<double> rmse;        ///< Reconstruction RMSE per dimension.
  std::size_t failed = 0;          ///< Chunks that did not round-trip.
};

/// Encodes and decodes every chunk with `tok` and summarizes the result.
inline FitSummary summarize_fit(const tokenizer::FastTokenizer& tok,
                                std::span<const core::ActionChunk> chunks) {
  FitSummary s;
  s.chunks = chunks.size();
  s.vocab_size = tok.vocab_size();
  s.alphabet_size = tok.max_token() ? *tok.max_token() - tok.min_token() + 1 : 0;
  const core::Index h = chunks.front().rows();
  const core::Index d = chunks.front().cols();
  std::vector<double> sq(static_cast<std::size_t>(d), 0.0);
  tokenizer::FastTokenizer::Scratch scratch;
  core::TokenIds ids;
  core::ActionChunk out;
  std::size_t tokens = 0;
  for (const auto& chunk : chunks) {
    if (!tok.encode_into(chunk, ids, scratch) || !tok.decode_into(ids, {h, d}, out, scratch)) {
      ++s.failed;
      continue;
    }
    tokens += ids.size();
    for (core::Index j = 0; j < d; ++j)
      sq[static_cast<std::size_t>(j)] += (out.col(j) - chunk.col(j)).squaredNorm();
  }
  const std::size_t ok = s.chunks - s.failed;
  s.mean_tokens = ok > 0 ? static_cast<double>(tokens) / static_cast<double>(ok) : 0.0;
  for (double v : sq)
    s.rmse.push_back(ok > 0 ? std::sqrt(v / static_cast<double>(ok * static_cast<std::size_t>(h)))
                            : 0.0);
  return s;
}

/// Prints a FitSummary.
inline void print_fit_summary(const FitSummary& s, double seconds, std::ostream& out) {
  out << "chunks:               " << s.chunks << "\n"
      << "alphabet size:        " << s.alphabet_size << "\n"
      << "vocabulary size:      " << s.vocab_size << "\n"
      << "mean tokens / chunk:  " << std::fixed << std::setprecision(2) << s.mean_tokens << "\n"
      << "RMSE per dimension:  ";
  out << std::setprecision(6);
  for (double r : s.rmse) out << " " << r;
  out << "\n";
  if (s.failed > 0) out << "chunks not round-tripping: " << s.failed << "\n";
  out << "time:                 " << std::setprecision(3) << seconds << " s\n";
  out.unsetf(std::ios::fixed);
}

/// `lrft fit`.
inline int run_fit(std::span<const std::string> argv, Io io) {
  return run_guarded("fit", kFitUsage, io, [&] {
    const Args args(argv, fit_valued_options(), fit_flag_options());
    if (args.flag("help")) {
      io.out << kFitUsage;
#if defined(LRFT_CLI_WITH_CERES)
      io.out << kScaleTuningUsage;  // scale tuning
#endif
      return 0;
    }
    const FitCommandOptions options = parse_fit_options(args);
    const auto start = std::chrono::steady_clock::now();
    const auto chunks = read_action_chunks(options.actions);
    // --- scale tuning: --tune-scales replaces --scale, see cli/scale_tuning.hpp ---
#if defined(LRFT_CLI_WITH_CERES)
    if (const ScaleTuningOptions tuning = parse_scale_tuning_options(args); tuning.tune) {
      const auto tuned = tune_scales_for_fit(tuning, chunks, options.fit, io.out);
      tuned.save(options.out);
      const double tuned_seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      io.out << "\n";
      print_fit_summary(summarize_fit(tuned, chunks), tuned_seconds, io.out);
      return 0;
    }
#endif
    // --- end scale tuning ---
    const auto tok = tokenizer::FastTokenizer::fit(chunks, options.fit);
    tok.save(options.out);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    print_fit_summary(summarize_fit(tok, chunks), seconds, io.out);
    return 0;
  });
}

// ---------------------------------------------------------------------------------------------
// lrft encode

inline constexpr std::string_view kEncodeUsage =
    "usage: lrft encode --tokenizer DIR < chunks.jsonl > ids.jsonl\n"
    "\n"
    "Reads JSON Lines {\"actions\": [[D numbers] x H]} and writes {\"ids\": [...]} per line, with\n"
    "the FAST tokenizer in DIR (Hugging Face layout).\n";

/// `lrft encode`.
inline int run_encode(std::span<const std::string> argv, Io io) {
  return run_guarded("encode", kEncodeUsage, io, [&] {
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
  });
}

// ---------------------------------------------------------------------------------------------
// lrft decode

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

/// `lrft decode`.
inline int run_decode(std::span<const std::string> argv, Io io) {
  return run_guarded("decode", kDecodeUsage, io, [&] {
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
  });
}

}  // namespace lrft::cli
