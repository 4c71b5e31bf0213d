#pragma once
// `lrft fit`: fits a FAST tokenizer to action chunks and writes it in the Hugging Face layout
// (with --tune-scales, the per-dimension scales tuned first: cli/scale_tuning.hpp).
//
// Scale tuning needs Ceres, and how a program gets it is chosen by two macros:
// LRFT_CLI_WITH_CERES (the program links Ceres: `lrft-ceres`) tunes in this process;
// LRFT_CLI_CERES_COMPANION, the name of such a program (`lrft`, which links no Ceres, so that
// it starts faster), hands a command line that asks for tuning to it (cli/companion.hpp);
// with neither, asking for tuning is a usage error. Every `lrft fit` takes the options and
// prints their usage.

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/tokenizer/fast.hpp>

// --- scale tuning: `lrft fit --tune-scales`, logic in cli/scale_tuning.hpp ---
#include "cli/scale_tuning_options.hpp"
#if defined(LRFT_CLI_WITH_CERES)
#include "cli/scale_tuning.hpp"
#elif defined(LRFT_CLI_CERES_COMPANION)
#include "cli/companion.hpp"
#endif
// --- end scale tuning ---

#include <chrono>
#include <cmath>
#include <cstdint>
#include <iomanip>
#include <ostream>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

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
  options.merge(scale_tuning_valued_options());  // scale tuning
  return options;
}

/// The flags `lrft fit` accepts.
inline std::set<std::string, std::less<>> fit_flag_options() {
  std::set<std::string, std::less<>> flags = {"help"};
  flags.merge(scale_tuning_flag_options());  // scale tuning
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

/// `lrft fit`: reads the chunks, fits (or tunes and fits) the tokenizer, writes it and prints a
/// summary. Throws UsageError for a bad command line, other exceptions for bad files.
inline int fit_main(std::span<const std::string> argv, Io io) {
  const Args args(argv, fit_valued_options(), fit_flag_options());
  if (args.flag("help")) {
    io.out << kFitUsage << kScaleTuningUsage;
    return 0;
  }
#if !defined(LRFT_CLI_WITH_CERES)
  if (scale_tuning_requested(args)) {
#if defined(LRFT_CLI_CERES_COMPANION)
    exec_companion(LRFT_CLI_CERES_COMPANION, "fit", argv, io.out, "lrft fit --tune-scales");
#else
    throw UsageError("--tune-scales needs Ceres, and this program was built without it");
#endif
  }
#endif
  const FitCommandOptions options = parse_fit_options(args);
#if defined(LRFT_CLI_WITH_CERES)
  const ScaleTuningOptions tuning = parse_scale_tuning_options(args);  // before any file is read
#endif
  const auto start = std::chrono::steady_clock::now();
  const auto chunks = read_action_chunks(options.actions);
  // --- scale tuning: --tune-scales replaces --scale, see cli/scale_tuning.hpp ---
#if defined(LRFT_CLI_WITH_CERES)
  if (tuning.tune) {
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
}

/// The `lrft fit` subcommand.
[[nodiscard]] inline Command fit_command() {
  return {"fit", "fit a FAST tokenizer to action chunks (Hugging Face layout)", fit_main,
          kFitUsage};
}

/// `lrft fit` as main runs it: a usage error prints the message and the usage (exit status
/// 2), any other error the message (1), a bad input line named by its number.
inline int run_fit(std::span<const std::string> argv, Io io) {
  return run_command(fit_command(), argv, io);
}

}  // namespace lrft::cli
