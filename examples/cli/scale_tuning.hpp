#pragma once
// `lrft fit --tune-scales`: per-dimension quantization scales tuned with Ceres
// (lrft/tokenizer/scale_fit.hpp) instead of one scale, with a report of what they achieve and,
// with --compare-scalar, of what scale 10 achieves on the same chunks. `lrft fit` parses these
// options beside its own and hands over to tune_scales_for_fit when --tune-scales is given.
// Needs Ceres: only the programs that link it include this file (see fit_command.hpp; the
// option names and the usage text, which every `lrft fit` knows, are in
// scale_tuning_options.hpp).

#include "cli/args.hpp"
#include "cli/scale_tuning_options.hpp"

#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/scale_fit.hpp>

#include <algorithm>
#include <cstdio>
#include <ostream>
#include <set>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

/// The scale-tuning options of `lrft fit`, parsed.
struct ScaleTuningOptions {
  bool tune = false;               ///< --tune-scales.
  bool compare_scalar = false;     ///< --compare-scalar.
  tokenizer::ScaleFitOptions fit;  ///< The target and the state dimensions.
};

/// Parses the scale-tuning options; throws UsageError when they are inconsistent (a target
/// without --tune-scales, neither or both targets, --scale together with --tune-scales).
inline ScaleTuningOptions parse_scale_tuning_options(const Args& args) {
  ScaleTuningOptions o;
  o.tune = args.flag("tune-scales");
  o.compare_scalar = args.flag("compare-scalar");
  if (!o.tune) {
    if (scale_tuning_requested(args))  // an option of tuning without --tune-scales
      throw UsageError(
          "--max-error, --token-budget, --state-dims and --compare-scalar need --tune-scales");
    return o;
  }
  if (args.has("scale")) throw UsageError("--scale and --tune-scales exclude each other");
  if (args.has("max-error") == args.has("token-budget")) {
    throw UsageError("--tune-scales needs exactly one of --max-error and --token-budget");
  }
  if (args.has("max-error")) {
    o.fit.max_error = Args::parse_double_list("max-error", args.required("max-error"));
    for (const double e : o.fit.max_error) {
      if (!(e > 0.0)) throw UsageError("--max-error values must be positive");
    }
  } else {
    o.fit.token_budget = Args::parse_double("token-budget", args.required("token-budget"));
    if (!(*o.fit.token_budget > 0.0)) throw UsageError("--token-budget must be positive");
  }
  const std::string metric = args.get("error-metric", "rmse");
  if (metric == "rmse") {
    o.fit.metric = tokenizer::ErrorMetric::rmse;
  } else if (metric == "max-abs") {
    o.fit.metric = tokenizer::ErrorMetric::max_abs;
  } else {
    throw UsageError("--error-metric must be rmse or max-abs, got '" + metric + "'");
  }
  if (args.has("state-dims")) {
    for (const long long d : Args::parse_int_list("state-dims", args.required("state-dims"))) {
      if (d < 0) throw UsageError("--state-dims must not be negative");
      o.fit.state_dims.push_back(static_cast<core::Index>(d));
    }
  }
  o.fit.state_threshold = args.get_double("state-threshold", 0.0);
  return o;
}

namespace detail {

inline std::string fixed(double v, int precision) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", precision, v);
  return buffer;
}

inline std::string padded(const std::string& text, std::size_t width) {
  return text.size() >= width ? text : std::string(width - text.size(), ' ') + text;
}

/// Tunes, or throws std::runtime_error with the reason the target is unreachable.
inline tokenizer::TunedTokenizer tune_or_throw(std::span<const core::ActionChunk> chunks,
                                               const tokenizer::ScaleFitOptions& options,
                                               const tokenizer::FastFitOptions& base) {
  auto tuned = tokenizer::tune_fast_tokenizer(chunks, options, base);
  if (!tuned) {
    throw std::runtime_error("cannot tune scales (" +
                             std::string(core::to_string(tuned.error().code)) +
                             "): " + tuned.error().message);
  }
  return std::move(*tuned);
}

}  // namespace detail

/// Prints the report of one tuning: per dimension the scale, RMSE and max error (and state
/// flips), mean tokens per chunk and time.
inline void print_scale_report(const tokenizer::TunedTokenizer& tuned,
                               const tokenizer::ScaleFitOptions& options, std::ostream& out) {
  using detail::fixed;
  using detail::padded;
  const auto& fit = tuned.fit;
  out << "tuned scales (";
  if (options.token_budget) {
    out << "budget " << fixed(*options.token_budget, 2) << " tokens per chunk";
  } else {
    out << "max " << (options.metric == tokenizer::ErrorMetric::rmse ? "RMSE" : "absolute error")
        << " per dimension";
  }
  if (!options.state_dims.empty()) out << "; state threshold " << options.state_threshold;
  out << ")\n  dim       scale       rmse    max_abs   target\n";
  for (std::size_t d = 0; d < fit.dims.size(); ++d) {
    const auto& f = fit.dims[d];
    out << padded(std::to_string(d), 5) << padded(fixed(f.scale, 4), 12)
        << padded(fixed(f.error.rmse, 5), 11) << padded(fixed(f.error.max_abs, 5), 11) << "   ";
    if (f.state) {
      out << "state, " << f.error.state_mismatches << " flips";
    } else if (f.target > 0.0) {
      out << fixed(f.target, 5);
    } else {
      out << "-";
    }
    out << "\n";
  }
  for (const auto& note : fit.notes) out << "  note: " << note << "\n";
  out << "mean tokens / chunk:  " << fixed(fit.mean_tokens, 3)
      << "  (model: " << fixed(fit.model_bits, 1) << " bits / chunk)\n"
      << "tuning time:          " << fixed(fit.seconds, 3) << " s (" << fit.solver_runs
      << " Ceres solves, " << fit.token_evaluations << " BPE fits)\n";
}

/// `lrft fit --tune-scales`: tunes scales on `chunks` with FastFitOptions `base` (its scale is
/// replaced), prints the report (and the scale-10 comparison with --compare-scalar) on `out`,
/// and returns the tokenizer to save. Throws std::runtime_error when the target is unreachable.
inline tokenizer::FastTokenizer tune_scales_for_fit(const ScaleTuningOptions& options,
                                                    std::span<const core::ActionChunk> chunks,
                                                    const tokenizer::FastFitOptions& base,
                                                    std::ostream& out) {
  using detail::fixed;
  using detail::padded;
  auto tuned = detail::tune_or_throw(chunks, options.fit, base);
  print_scale_report(tuned, options.fit, out);
  if (!options.compare_scalar) return std::move(tuned.tokenizer);

  auto scalar_options = base;
  scalar_options.scale = {10.0};
  const auto scalar = tokenizer::FastTokenizer::fit(chunks, scalar_options);
  const auto scalar_measured = tokenizer::measure_tokenizer(
      scalar, chunks, options.fit.state_dims, options.fit.state_threshold, base.threads);
  out << "\ncompared with scale 10 on the same chunks\n"
      << "  dim   rmse (10)  max_abs (10)      tuned scale       rmse    max_abs\n";
  double largest = 0.0;
  std::size_t largest_dim = 0;
  for (std::size_t d = 0; d < tuned.fit.dims.size(); ++d) {
    const auto& s = scalar_measured.dims[d];
    const auto& f = tuned.fit.dims[d];
    out << padded(std::to_string(d), 5) << padded(fixed(s.rmse, 5), 12)
        << padded(fixed(s.max_abs, 5), 14) << padded(fixed(f.scale, 4), 17)
        << padded(fixed(f.error.rmse, 5), 11) << padded(fixed(f.error.max_abs, 5), 11);
    if (f.state)
      out << "   state flips: " << s.state_mismatches << " (10), " << f.error.state_mismatches
          << " (tuned)";
    out << "\n";
    if (!f.state && s.rmse > largest) {
      largest = s.rmse;
      largest_dim = d;
    }
  }
  const auto change = [](double tuned_tokens, double scalar_tokens) {
    return (tuned_tokens <= scalar_tokens ? "" : "+") +
           fixed(100.0 * (tuned_tokens / scalar_tokens - 1.0), 1) + "%";
  };
  out << "mean tokens / chunk:  " << fixed(scalar_measured.mean_tokens, 3) << " (10), "
      << fixed(tuned.fit.mean_tokens, 3) << " (tuned, "
      << change(tuned.fit.mean_tokens, scalar_measured.mean_tokens) << ")\n";
  if (largest > 0.0) {
    auto at_scalar = options.fit;
    at_scalar.token_budget.reset();
    at_scalar.metric = tokenizer::ErrorMetric::rmse;
    at_scalar.max_error = {largest};
    const auto same_error = detail::tune_or_throw(chunks, at_scalar, base);
    out << "at scale 10's largest per-dimension RMSE, " << fixed(largest, 5) << " (dimension "
        << largest_dim << "), for every dimension";
    if (!at_scalar.state_dims.empty()) out << " but the state dimensions";
    out << ": tuned scales need " << fixed(same_error.fit.mean_tokens, 3)
        << " tokens per chunk against " << fixed(scalar_measured.mean_tokens, 3) << " ("
        << change(same_error.fit.mean_tokens, scalar_measured.mean_tokens) << ")\n";
  }
  return std::move(tuned.tokenizer);
}

}  // namespace lrft::cli
