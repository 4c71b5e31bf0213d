#pragma once
// lrft: requires ceres
/// \file
/// Per-dimension quantization scales for FAST, tuned with Ceres (docs/tokenizer-scales.md).
///
/// FAST quantizes every DCT coefficient with one scale; tune_scales chooses one scale s_d > 0
/// per action dimension instead, either to hold each dimension's reconstruction error under a
/// target (RMSE or max-abs, normalized units) with as few tokens as possible, or to spend at
/// most a token budget per chunk with as little error as possible. Dimensions named as state
/// dimensions (a gripper) must reproduce their open/close state, the side of a threshold, at
/// every step. The choice is a smooth nonlinear least-squares problem in u_d = log s_d over the
/// rate-distortion model of detail/scale_fit_model.hpp, solved by Ceres with automatic
/// differentiation; then each result is checked and corrected with the true rounding (and, for
/// tokens, the true BPE) so that the reported guarantee holds on the fitting data.

#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/byte_level.hpp"
#include "lrft/tokenizer/dct.hpp"
#include "lrft/tokenizer/detail/scale_fit_model.hpp"
#include "lrft/tokenizer/detail/scale_search.hpp"
#include "lrft/tokenizer/fast.hpp"
#include "lrft/tokenizer/quantize.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace lrft::tokenizer {

/// Which per-dimension reconstruction error a max-error target bounds.
enum class ErrorMetric {
  rmse,     ///< Root mean square over every step of every chunk.
  max_abs,  ///< Largest absolute error over every step of every chunk.
};

/// What tune_scales aims for and how it searches.
struct ScaleFitOptions {
  /// Max-error mode: the largest admissible error of each dimension, in normalized units; one
  /// value for every dimension or one per dimension (entries of state dimensions are ignored).
  std::vector<double> max_error = {};
  /// The error that max_error bounds.
  ErrorMetric metric = ErrorMetric::rmse;
  /// Budget mode (instead of max_error): the most tokens per chunk, on average over the fitting
  /// chunks, with the true BPE. Needs a token counter.
  std::optional<double> token_budget = std::nullopt;
  /// Dimensions whose state (value > state_threshold or not) must be reproduced at every step.
  std::vector<core::Index> state_dims = {};
  /// The state threshold in normalized units (0: the sign; NORA's raw [0, 1] gripper: 0.5).
  double state_threshold = 0.0;
  /// The smallest scale considered.
  double min_scale = 1e-2;
  /// The largest scale considered; errors it cannot reach are below the rounding floor.
  double max_scale = 1e3;
  /// The largest rounded coefficient magnitude allowed, which caps each dimension's scale at
  /// max_coefficient / max|c_d| (tune_fast_tokenizer sets it so that the alphabet fits the BPE
  /// vocabulary); infinity: no cap.
  double max_coefficient = std::numeric_limits<double>::infinity();
  /// kappa, the steepness of the model's logistic transition (larger: closer to hard rounding).
  double sharpness = 4.0;
  /// Fewer fitting chunks than this are refused.
  std::size_t min_chunks = 8;
  /// Relative width at which the bracketing searches on a scale stop.
  double tolerance = 1e-3;
  /// The most token counts (BPE fits) budget mode may spend.
  int max_token_evaluations = 12;
  /// The most iterations of each Ceres solve.
  int max_solver_iterations = 100;
  /// tune_fast_tokenizer in max-error mode: how many scale vectors that keep every target it
  /// codes with the true BPE, the tuned one and the best-ranked alternatives (the byte-level
  /// pre-tokenizer makes tokens depend on where min_token shifts the coefficients, which no
  /// smooth model sees); 1: the tuned scales only.
  int token_refinements = 8;
  /// The step between the common factors 1 + k step (k = 1..24) tried on the non-state scales.
  double refinement_step = 0.025;

  /// Throws core::InvalidArgument, with the message tune_scales gives, for the first setting
  /// out of its domain: neither or both targets, a max_error or token_budget that is not
  /// positive and finite, scale bounds out of order, a max_coefficient that is not positive,
  /// sharpness or tolerance not positive, state_threshold not finite. What depends on the chunks
  /// (state_dims within D, max_error with 1 or D values) tune_scales checks after splitting them.
  void validate() const;
};

/// The true quantization error of one dimension (exact rounding half to even, no clamping).
struct DimensionError {
  double rmse = 0.0;                 ///< Root mean square error over all steps.
  double max_abs = 0.0;              ///< Largest absolute error over all steps.
  std::size_t state_mismatches = 0;  ///< Steps whose state (side of the threshold) flips.
};

/// The outcome for one dimension.
struct DimensionFit {
  double scale = 0.0;       ///< The tuned scale s_d.
  DimensionError error;     ///< True error on the fitting chunks at `scale`.
  double model_rmse = 0.0;  ///< The smooth model's RMSE at `scale`.
  double target = 0.0;      ///< The error target (max-error mode, non-state dimensions), else 0.
  bool state = false;       ///< Whether it is a state dimension.
  bool constant = false;    ///< Whether it has zero variance on the fitting chunks.
};

/// The result of tune_scales.
struct ScaleFit {
  std::vector<double> scales;      ///< One scale per dimension.
  std::vector<DimensionFit> dims;  ///< Per-dimension outcome.
  double mean_tokens =
      std::numeric_limits<double>::quiet_NaN();  ///< True tokens per chunk (NaN without a counter).
  double model_bits = 0.0;                       ///< The model's bits per chunk at `scales`.
  int token_evaluations = 0;                     ///< Token counts (BPE fits) spent.
  int solver_runs = 0;                           ///< Ceres solves run.
  double seconds = 0.0;                          ///< Wall-clock time of the tuning.
  std::vector<std::string> notes;                ///< Remarks for people (constant dimensions, ...).
};

/// Mean tokens per chunk of the fitting chunks with the true BPE at `scales` (one per dimension).
using TokenCounter = std::function<double(std::span<const double> scales)>;

inline void ScaleFitOptions::validate() const {
  using detail::number;
  auto bad = [](const std::string& what) { throw core::InvalidArgument("tune_scales: " + what); };
  if (token_budget.has_value() == !max_error.empty())
    bad("give exactly one target: max_error or token_budget");
  if (!(min_scale > 0.0) || !(max_scale > min_scale) || !std::isfinite(max_scale)) {
    bad("need 0 < min_scale < max_scale < infinity, got " + number(min_scale) + " and " +
        number(max_scale));
  }
  if (!(max_coefficient > 0.0))
    bad("max_coefficient must be positive, got " + number(max_coefficient));
  if (!(sharpness > 0.0) || !std::isfinite(sharpness) || !(tolerance > 0.0) ||
      !std::isfinite(state_threshold)) {
    bad("sharpness and tolerance must be positive, state_threshold finite");
  }
  for (std::size_t d = 0; d < max_error.size(); ++d) {
    if (!(max_error[d] > 0.0) || !std::isfinite(max_error[d])) {
      bad("max_error for dimension " + std::to_string(d) + " must be positive and finite, got " +
          number(max_error[d]));
    }
  }
  if (token_budget && (!(*token_budget > 0.0) || !std::isfinite(*token_budget)))
    bad("token_budget must be positive and finite, got " + number(*token_budget));
}

namespace detail {

/// A RoundingError as the public DimensionError.
inline DimensionError dimension_error(const RoundingError& e) {
  return DimensionError{
      .rmse = e.rmse, .max_abs = e.max_abs, .state_mismatches = e.state_mismatches};
}

/// The query of a dimension's whole error: RMSE and max-abs, and its state flips against
/// `threshold` when it is a state dimension.
inline ErrorQuery whole_error(bool is_state, double threshold) {
  return {.max_abs = true,
          .state_threshold = is_state ? std::optional<double>(threshold) : std::nullopt};
}

/// The search over `data` with `options`' bounds and settings: each dimension's model bins (from
/// its coefficients over data.front().coefficients.cols() chunks) and largest scale. Fails with
/// Errc::unreachable for a dimension whose coefficient cap leaves no scale above min_scale.
inline core::Result<ScaleSearch> make_search(std::vector<DimensionData> data,
                                             std::vector<bool> is_state,
                                             const ScaleFitOptions& options) {
  ScaleSearch search;
  const double chunks = static_cast<double>(data.front().coefficients.cols());
  for (const auto& d : data) {
    std::vector<double> coefficients(d.coefficients.data(),
                                     d.coefficients.data() + d.coefficients.size());
    search.bins.push_back(bin_magnitudes(coefficients, chunks));
  }
  search.upper = scale_caps(data, options.max_scale, options.max_coefficient);
  for (std::size_t d = 0; d < data.size(); ++d) {
    if (search.upper[d] <= options.min_scale) {
      return core::fail(core::Errc::unreachable,
                        "dimension " + std::to_string(d) + ": the coefficient cap " +
                            number(options.max_coefficient) + " allows no scale above min_scale " +
                            number(options.min_scale) + " (largest |coefficient| " +
                            number(data[d].coefficients.cwiseAbs().maxCoeff()) + ")");
    }
  }
  search.data = std::move(data);
  search.is_state = std::move(is_state);
  search.lower = options.min_scale;
  search.kappa = options.sharpness;
  search.tolerance = options.tolerance;
  search.state_threshold = options.state_threshold;
  search.max_solver_iterations = options.max_solver_iterations;
  return search;
}

/// A ScaleFit before the search: every scale 1, each dimension's kind and target, and a note
/// for each constant dimension.
inline ScaleFit start_fit(const ScaleSearch& search, const ErrorTargets& targets) {
  ScaleFit fit;
  fit.scales.assign(search.dims(), 1.0);
  fit.dims.resize(search.dims());
  for (std::size_t d = 0; d < search.dims(); ++d) {
    const auto& values = search.data[d].values;
    fit.dims[d].state = search.is_state[d];
    fit.dims[d].target = targets.max_error[d];
    const double first = values(0, 0);
    fit.dims[d].constant = (values.array() == first).all();
    if (fit.dims[d].constant) {
      fit.notes.push_back("dimension " + std::to_string(d) + " is constant (" + number(first) +
                          ", zero variance) on the fitting chunks" +
                          (search.bins[d].empty()
                               ? "; every scale codes it exactly, it keeps scale 1"
                               : "; its scale only has to reproduce that value"));
    }
  }
  return fit;
}

/// Fills in each dimension's scale, true error and model RMSE, and the model's bits, at
/// fit.scales.
inline void finish_fit(const ScaleSearch& search, ScaleFit& fit) {
  for (std::size_t d = 0; d < search.dims(); ++d) {
    auto& out = fit.dims[d];
    const auto& bins = search.bins[d];
    out.scale = fit.scales[d];
    out.error = dimension_error(true_error(
        search.data[d], out.scale, whole_error(search.is_state[d], search.state_threshold)));
    const double u = std::log(out.scale);
    out.model_rmse = bins.empty() ? 0.0 : std::sqrt(model_mse(bins, u, search.kappa));
    if (!bins.empty()) fit.model_bits += model_bits(bins, u, search.kappa);
  }
}

}  // namespace detail

/// The true per-dimension quantization error of `chunks` at `scales` (one value or one per
/// dimension): exact rounding half to even, no BPE (which is lossless) and no clamping at
/// min_token. States are compared against `state_threshold` for the dimensions in
/// `state_dims`. Throws InvalidArgument for empty, ragged or non-finite chunks or bad scales.
inline std::vector<DimensionError> quantization_errors(std::span<const core::ActionChunk> chunks,
                                                       std::span<const double> scales,
                                                       std::span<const core::Index> state_dims = {},
                                                       double state_threshold = 0.0) {
  const auto data = detail::split_dimensions(chunks, "quantization_errors");
  const auto dim = static_cast<core::Index>(data.size());
  check_scale(scales, dim);
  std::vector<DimensionError> out;
  for (core::Index d = 0; d < dim; ++d) {
    const bool state = std::find(state_dims.begin(), state_dims.end(), d) != state_dims.end();
    out.push_back(detail::dimension_error(
        detail::true_error(data[static_cast<std::size_t>(d)], std::abs(scale_of(scales, d)),
                           detail::whole_error(state, state_threshold))));
  }
  return out;
}

/// Tunes one quantization scale per dimension on normalized `chunks` (all H x D, finite).
///
/// In both modes each state dimension first gets the smallest scale that reproduces its state
/// at every step of `chunks` (detail::fit_state_scales). Max-error mode (options.max_error,
/// detail::fit_error_scales): each non-state dimension d gets the smallest scale whose true
/// error (options.metric) on `chunks` is at most max_error[d]; the Ceres solve of
/// log MSE_model(u_d) = log target^2 gives the start and a bracketing search with the true
/// rounding the answer. Budget mode (options.token_budget, detail::fit_budget_scales): the
/// scales minimize sum_d MSE_model_d + lambda * sum_d bits_model_d (residuals sqrt(MSE_d),
/// sqrt(lambda bits_d)), and a search on lambda with `count_tokens` (the true BPE) finds the
/// smallest lambda whose mean tokens per chunk stay within the budget.
///
/// `count_tokens` measures mean tokens per chunk at a scale vector; it is required in budget
/// mode and, in max-error mode, called once to report ScaleFit::mean_tokens.
///
/// Throws InvalidArgument for malformed options (options.validate(), checked first), budget
/// mode without a counter, malformed chunks, and then a state dimension out of range or a
/// max_error with neither 1 nor D values. Fails with Errc::invalid_argument when there are fewer
/// than options.min_chunks chunks, and with Errc::unreachable for a target no scale in [min_scale,
/// max_scale] reaches: an error below the rounding floor, a state that max_scale cannot reproduce,
/// a budget under one token per dimension or below what min_scale needs.
inline core::Result<ScaleFit> tune_scales(std::span<const core::ActionChunk> chunks,
                                          const ScaleFitOptions& options,
                                          const TokenCounter& count_tokens = {}) {
  const auto started = std::chrono::steady_clock::now();
  options.validate();
  const bool budget_mode = options.token_budget.has_value();
  if (budget_mode && !count_tokens) {
    throw core::InvalidArgument("tune_scales: a token budget needs a token counter (the true BPE)");
  }
  const std::size_t fewest = std::max<std::size_t>(options.min_chunks, 1);
  if (chunks.size() < fewest) {
    return core::fail(core::Errc::invalid_argument,
                      std::to_string(chunks.size()) +
                          " chunks are too few to tune scales (at least " + std::to_string(fewest) +
                          ")");
  }
  auto data = detail::split_dimensions(chunks, "tune_scales");
  const auto dim = static_cast<core::Index>(data.size());
  auto is_state = detail::state_mask(options.state_dims, dim);
  const detail::ErrorTargets targets{
      .max_error = budget_mode ? std::vector<double>(data.size(), 0.0)
                               : detail::error_targets(options.max_error, is_state),
      .max_abs = options.metric == ErrorMetric::max_abs};
  if (budget_mode && *options.token_budget < static_cast<double>(dim)) {
    return core::fail(
        core::Errc::unreachable,
        "a budget of " + detail::number(*options.token_budget) +
            " tokens per chunk is under one token per dimension (D = " + std::to_string(dim) + ")");
  }
  auto search = detail::make_search(std::move(data), std::move(is_state), options);
  if (!search) return core::Failure{search.error()};

  ScaleFit fit = detail::start_fit(*search, targets);
  detail::SearchCost cost;
  if (auto states = detail::fit_state_scales(*search, fit.scales); !states)
    return core::Failure{states.error()};
  if (budget_mode) {
    const detail::TokenBudget budget{.tokens = *options.token_budget,
                                     .max_evaluations = options.max_token_evaluations};
    auto spent = detail::fit_budget_scales(*search, budget, count_tokens, fit.scales, cost);
    if (!spent) return core::Failure{spent.error()};
    fit.mean_tokens = *spent;
  } else if (auto met = detail::fit_error_scales(*search, targets, fit.scales, cost); !met) {
    return core::Failure{met.error()};
  }
  fit.solver_runs = cost.solver_runs;
  fit.token_evaluations = cost.token_evaluations;
  detail::finish_fit(*search, fit);
  if (!budget_mode && count_tokens) {
    ++fit.token_evaluations;
    fit.mean_tokens = count_tokens(fit.scales);
  }
  fit.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return fit;
}

/// What a FastTokenizer does to chunks, measured through the whole pipeline: encode (DCT,
/// rounding, BPE) and strict decode.
struct TokenizerMeasurement {
  std::vector<DimensionError> dims;  ///< Per-dimension error of the decoded chunks.
  double mean_tokens = 0.0;          ///< Mean tokens per chunk over the chunks that encode.
  std::size_t failures = 0;          ///< Chunks that fail to encode or decode (left out above).
  std::string first_failure;         ///< The first failure's message, empty when none.
};

/// Encodes and decodes every chunk with `tokenizer` and measures per-dimension error (and state
/// flips for `state_dims` against `state_threshold`) and mean tokens per chunk. Throws
/// InvalidArgument for empty or ragged chunks.
inline TokenizerMeasurement measure_tokenizer(const FastTokenizer& tokenizer,
                                              std::span<const core::ActionChunk> chunks,
                                              std::span<const core::Index> state_dims = {},
                                              double state_threshold = 0.0, int threads = 0) {
  if (chunks.empty()) throw core::InvalidArgument("measure_tokenizer: no chunks");
  const core::ChunkShape shape{chunks.front().rows(), chunks.front().cols()};
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    if (chunks[i].rows() != shape.horizon || chunks[i].cols() != shape.dim) {
      throw core::InvalidArgument("measure_tokenizer: chunk " + std::to_string(i) +
                                  " has another shape than chunk 0");
    }
  }
  const auto ids = tokenizer.encode_batch(chunks, threads);
  std::vector<core::TokenIds> encoded;
  std::vector<std::size_t> which;
  TokenizerMeasurement out;
  double tokens = 0.0;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (!ids[i]) {
      if (out.failures++ == 0)
        out.first_failure = "chunk " + std::to_string(i) + ": " + ids[i].error().message;
      continue;
    }
    tokens += static_cast<double>(ids[i]->size());
    encoded.push_back(*ids[i]);
    which.push_back(i);
  }
  const auto decoded = tokenizer.decode_batch(encoded, shape, {}, threads);
  const auto udim = static_cast<std::size_t>(shape.dim);
  std::vector<double> sum_sq(udim, 0.0);
  out.dims.assign(udim, DimensionError{});
  double steps = 0.0;
  for (std::size_t j = 0; j < decoded.size(); ++j) {
    if (!decoded[j]) {
      if (out.failures++ == 0)
        out.first_failure = "chunk " + std::to_string(which[j]) + ": " + decoded[j].error().message;
      continue;
    }
    const auto& original = chunks[which[j]];
    const auto& back = *decoded[j];
    for (core::Index d = 0; d < shape.dim; ++d) {
      const bool state = std::find(state_dims.begin(), state_dims.end(), d) != state_dims.end();
      auto& e = out.dims[static_cast<std::size_t>(d)];
      for (core::Index t = 0; t < shape.horizon; ++t) {
        const double err = original(t, d) - back(t, d);
        sum_sq[static_cast<std::size_t>(d)] += err * err;
        e.max_abs = std::max(e.max_abs, std::abs(err));
        if (state && ((original(t, d) > state_threshold) != (back(t, d) > state_threshold)))
          ++e.state_mismatches;
      }
    }
    steps += static_cast<double>(shape.horizon);
  }
  for (std::size_t d = 0; d < udim; ++d)
    out.dims[d].rmse = steps > 0.0 ? std::sqrt(sum_sq[d] / steps) : 0.0;
  out.mean_tokens = encoded.empty() ? 0.0 : tokens / static_cast<double>(encoded.size());
  return out;
}

namespace detail {

/// Mean number of GPT-2 pre-tokenizer pieces per chunk of the chr() strings FAST would build
/// at `scales` (min_token the smallest rounded coefficient): a lower bound on, and a cheap
/// proxy for, the BPE's tokens per chunk.
inline double pre_token_pieces(const std::vector<DimensionData>& data,
                               const std::vector<double>& scales) {
  const core::Index h = data.front().coefficients.rows();
  const core::Index n = data.front().coefficients.cols();
  const auto dim = static_cast<core::Index>(data.size());
  Eigen::MatrixXd q(h * dim, n);
  for (core::Index d = 0; d < dim; ++d) {
    const auto& c = data[static_cast<std::size_t>(d)].coefficients;
    const double s = scales[static_cast<std::size_t>(d)];
    for (core::Index i = 0; i < n; ++i) {
      for (core::Index k = 0; k < h; ++k) q(k * dim + d, i) = round_half_even(c(k, i) * s);
    }
  }
  const double low = q.minCoeff();
  constexpr bool use_regex = true;  // FAST's pre-tokenizer splits with the GPT-2 regex
  std::vector<char32_t> codes(static_cast<std::size_t>(h * dim));
  double pieces = 0.0;
  for (core::Index i = 0; i < n; ++i) {
    for (core::Index j = 0; j < h * dim; ++j)
      codes[static_cast<std::size_t>(j)] = static_cast<char32_t>(q(j, i) - low);
    split_gpt2(codes, use_regex, [&](std::size_t, std::size_t) { pieces += 1.0; });
  }
  return pieces / static_cast<double>(n);
}

}  // namespace detail

/// A FastTokenizer fitted with tuned scales, and what it achieves on the fitting chunks.
struct TunedTokenizer {
  FastTokenizer tokenizer;        ///< Fitted with FastFitOptions whose scale is fit.scales.
  ScaleFit fit;                   ///< The tuning (fit.mean_tokens from `measured`).
  TokenizerMeasurement measured;  ///< The true pipeline on the fitting chunks.
};

/// tune_scales with the true BPE: every token count fits a FastTokenizer with `fast` (its
/// scale replaced by the candidate) on `chunks` and encodes them; scales are capped so that the
/// coefficient range fits fast.vocab_size. The tokenizer with the final scales is then measured
/// through encode and decode; should a target be missed there (the DCT's last bits can round
/// differently), the offending dimensions' scales rise by options.tolerance and it is refitted,
/// so that on return every target holds on `chunks` with the true pipeline, or the Result fails
/// with Errc::unreachable. Errors as tune_scales.
inline core::Result<TunedTokenizer> tune_fast_tokenizer(std::span<const core::ActionChunk> chunks,
                                                        ScaleFitOptions options,
                                                        FastFitOptions fast = {}) {
  const auto started = std::chrono::steady_clock::now();
  options.max_coefficient =
      std::min(options.max_coefficient, static_cast<double>(fast.vocab_size) / 2.0 - 1.0);
  std::optional<FastTokenizer> last;
  std::vector<double> last_scales;
  auto fit_with = [&](std::span<const double> scales) -> const FastTokenizer& {
    if (!last ||
        !std::equal(scales.begin(), scales.end(), last_scales.begin(), last_scales.end())) {
      fast.scale.assign(scales.begin(), scales.end());
      last.emplace(FastTokenizer::fit(chunks, fast));
      last_scales = fast.scale;
    }
    return *last;
  };
  TokenCounter counter = [&](std::span<const double> scales) {
    const auto& tokenizer = fit_with(scales);
    const auto ids = tokenizer.encode_batch(chunks, fast.threads);
    double total = 0.0;
    for (std::size_t i = 0; i < ids.size(); ++i) {
      if (!ids[i])
        throw core::InvalidArgument("tune_fast_tokenizer: chunk " + std::to_string(i) + ": " +
                                    ids[i].error().message);
      total += static_cast<double>(ids[i]->size());
    }
    return total / static_cast<double>(ids.size());
  };
  auto tuned = tune_scales(chunks, options, options.token_budget ? counter : TokenCounter{});
  if (!tuned) return core::Failure{tuned.error()};
  ScaleFit fit = std::move(*tuned);
  const double threshold = options.state_threshold;
  if (!options.token_budget && options.token_refinements > 1) {
    // Byte-level BPE splits the chr() string at every change of GPT-2 character class (digits,
    // letters, punctuation, ...) before merging, so tokens depend on where min_token puts the
    // frequent small coefficients, which no smooth model sees. Candidates that keep every
    // target (checked with the true rounding): the tuned scales times a common factor
    // 1 + k refinement_step on the non-state dimensions; each state dimension's scale raised
    // along a geometric grid up to its cap; the scale of the dimension that sets min_token
    // raised up to 4x. They are ranked by the GPT-2 pre-tokenizer's piece count (cheap, no
    // BPE) and the best token_refinements - 1 of them, with the tuned scales themselves, are
    // coded with the true BPE; the fewest tokens win.
    const auto data = detail::split_dimensions(chunks, "tune_fast_tokenizer");
    const std::vector<double> base = fit.scales;
    const std::size_t udim = base.size();
    const std::vector<double> cap =
        detail::scale_caps(data, options.max_scale, options.max_coefficient);
    auto keeps_targets = [&](const std::vector<double>& scales) {
      for (std::size_t d = 0; d < udim; ++d) {
        if (scales[d] == base[d]) continue;
        if (scales[d] > cap[d]) return false;
        const bool state = fit.dims[d].state;
        const auto e = detail::true_error(
            data[d], scales[d],
            {.max_abs = options.metric == ErrorMetric::max_abs,
             .state_threshold = state ? std::optional<double>(threshold) : std::nullopt});
        if (state
                ? e.state_mismatches > 0
                : (options.metric == ErrorMetric::rmse ? e.rmse : e.max_abs) > fit.dims[d].target) {
          return false;
        }
      }
      return true;
    };
    std::vector<std::vector<double>> candidates;
    for (int k = 1; k <= 24; ++k) {
      auto scales = base;
      for (std::size_t d = 0; d < udim; ++d) {
        if (!fit.dims[d].state && fit.dims[d].target > 0.0)
          scales[d] *= 1.0 + options.refinement_step * k;
      }
      candidates.push_back(std::move(scales));
    }
    core::Index setter = -1;
    double lowest = 0.0;
    for (std::size_t d = 0; d < udim; ++d) {
      const double low = (data[d].coefficients.array() * base[d]).minCoeff();
      if (low < lowest) {
        lowest = low;
        setter = static_cast<core::Index>(d);
      }
    }
    for (std::size_t d = 0; d < udim; ++d) {
      const bool is_setter = static_cast<core::Index>(d) == setter;
      if (!fit.dims[d].state && !is_setter) continue;
      const double top = fit.dims[d].state ? cap[d] : std::min(cap[d], 4.0 * base[d]);
      if (!(top > base[d])) continue;
      const int steps = fit.dims[d].state ? 48 : 16;
      for (int j = 1; j <= steps; ++j) {
        auto scales = base;
        scales[d] = base[d] * std::pow(top / base[d], static_cast<double>(j) / steps);
        candidates.push_back(std::move(scales));
      }
    }
    std::vector<std::pair<double, std::size_t>> ranked;
    for (std::size_t c = 0; c < candidates.size(); ++c) {
      if (keeps_targets(candidates[c]))
        ranked.emplace_back(detail::pre_token_pieces(data, candidates[c]), c);
    }
    std::stable_sort(ranked.begin(), ranked.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    double best_tokens = counter(base);
    ++fit.token_evaluations;
    std::vector<double> best = base;
    const auto tries = std::min<std::size_t>(
        ranked.size(), static_cast<std::size_t>(options.token_refinements - 1));
    for (std::size_t r = 0; r < tries; ++r) {
      const auto& scales = candidates[ranked[r].second];
      ++fit.token_evaluations;
      const double t = counter(scales);
      if (t < best_tokens) {
        best_tokens = t;
        best = scales;
      }
    }
    fit.scales = best;
  }
  constexpr int kNudges = 8;
  for (int attempt = 0;; ++attempt) {
    const auto& tokenizer = fit_with(fit.scales);
    auto measured =
        measure_tokenizer(tokenizer, chunks, options.state_dims, threshold, fast.threads);
    if (measured.failures > 0) {
      return core::fail(core::Errc::unreachable,
                        "the tuned tokenizer does not round-trip its own fitting data: " +
                            measured.first_failure);
    }
    bool missed = false;
    for (std::size_t d = 0; d < fit.dims.size(); ++d) {
      const auto& e = measured.dims[d];
      const bool bad =
          fit.dims[d].state ? e.state_mismatches > 0
          : options.token_budget
              ? false
              : (options.metric == ErrorMetric::rmse ? e.rmse : e.max_abs) > fit.dims[d].target;
      if (bad) {
        missed = true;
        fit.scales[d] *= 1.0 + std::max(options.tolerance, 1e-3);
      }
    }
    if (!missed || attempt == kNudges) {
      if (missed) {
        return core::fail(core::Errc::unreachable,
                          "the tuned scales miss a target through the true pipeline");
      }
      for (std::size_t d = 0; d < fit.dims.size(); ++d) {
        fit.dims[d].scale = fit.scales[d];
        fit.dims[d].error = measured.dims[d];
      }
      fit.mean_tokens = measured.mean_tokens;
      ++fit.token_evaluations;
      fit.seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
      FastTokenizer out = *last;
      return TunedTokenizer{std::move(out), std::move(fit), std::move(measured)};
    }
  }
}

}  // namespace lrft::tokenizer
