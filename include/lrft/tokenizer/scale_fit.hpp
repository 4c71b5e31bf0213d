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
#include "lrft/tokenizer/fast.hpp"
#include "lrft/tokenizer/quantize.hpp"

#include <ceres/ceres.h>
#include <Eigen/Core>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <sstream>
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

namespace detail {

/// One dimension's samples and DCT coefficients, one column per chunk (H x N).
struct DimensionData {
  Eigen::MatrixXd values;
  Eigen::MatrixXd coefficients;
};

/// Validates chunks (same shape, finite) and splits them per dimension.
inline std::vector<DimensionData> split_dimensions(std::span<const core::ActionChunk> chunks,
                                                   const char* what) {
  if (chunks.empty()) throw core::InvalidArgument(std::string(what) + ": no chunks");
  const core::Index h = chunks.front().rows();
  const core::Index dim = chunks.front().cols();
  if (h <= 0 || dim <= 0) {
    throw core::InvalidArgument(std::string(what) + ": chunk 0 has shape " + std::to_string(h) +
                                " x " + std::to_string(dim));
  }
  const auto n = static_cast<core::Index>(chunks.size());
  std::vector<DimensionData> data(static_cast<std::size_t>(dim));
  for (auto& d : data) d.values.resize(h, n);
  for (core::Index i = 0; i < n; ++i) {
    const auto& chunk = chunks[static_cast<std::size_t>(i)];
    if (chunk.rows() != h || chunk.cols() != dim) {
      throw core::InvalidArgument(std::string(what) + ": chunk " + std::to_string(i) +
                                  " has shape " + std::to_string(chunk.rows()) + " x " +
                                  std::to_string(chunk.cols()) + ", chunk 0 has " +
                                  std::to_string(h) + " x " + std::to_string(dim));
    }
    for (core::Index d = 0; d < dim; ++d) {
      for (core::Index t = 0; t < h; ++t) {
        const double v = chunk(t, d);
        if (!std::isfinite(v)) {
          throw core::InvalidArgument(std::string(what) + ": chunk " + std::to_string(i) +
                                      ", step " + std::to_string(t) + ", dimension " +
                                      std::to_string(d) + " is not finite");
        }
        data[static_cast<std::size_t>(d)].values(t, i) = v;
      }
    }
  }
  const auto& basis = dct_basis<double>(h);
  for (auto& d : data) d.coefficients = basis * d.values;
  return data;
}

/// The true error of one dimension at scale s: coefficients rounded half to even, divided back,
/// and (for max-abs and states) transformed back to time steps.
inline DimensionError true_error(const DimensionData& data, double s, bool time_domain, bool state,
                                 double threshold) {
  const core::Index h = data.coefficients.rows();
  const core::Index n = data.coefficients.cols();
  const auto& basis = dct_basis<double>(h);
  Eigen::VectorXd err(h);
  Eigen::VectorXd err_time(h);
  DimensionError out;
  double sum_sq = 0.0;
  for (core::Index i = 0; i < n; ++i) {
    for (core::Index k = 0; k < h; ++k) {
      const double c = data.coefficients(k, i);
      err(k) = c - round_half_even(c * s) / s;
    }
    sum_sq += err.squaredNorm();
    if (!time_domain) continue;
    err_time.noalias() = basis.transpose() * err;
    out.max_abs = std::max(out.max_abs, err_time.cwiseAbs().maxCoeff());
    if (state) {
      for (core::Index t = 0; t < h; ++t) {
        const double v = data.values(t, i);
        const double r = v - err_time(t);
        if ((v > threshold) != (r > threshold)) ++out.state_mismatches;
      }
    }
  }
  out.rmse = std::sqrt(sum_sq / static_cast<double>(h * n));
  return out;
}

/// Smallest s in [lo_bound, hi_bound] (within a factor 1 + tol) at which holds(s) is true,
/// found by bracketing from s0 and bisecting in log s; the returned s always satisfies
/// holds. std::nullopt when not even hi_bound does.
template <typename Holds>
std::optional<double> smallest_scale(double s0, double lo_bound, double hi_bound, double tol,
                                     Holds&& holds) {
  constexpr double kStep = 1.5;
  double s = std::clamp(s0, lo_bound, hi_bound);
  double lo = 0.0;
  double hi = 0.0;
  if (holds(s)) {
    hi = s;
    for (;;) {
      if (hi <= lo_bound) return hi;
      const double next = std::max(hi / kStep, lo_bound);
      if (!holds(next)) {
        lo = next;
        break;
      }
      hi = next;
    }
  } else {
    lo = s;
    for (;;) {
      if (lo >= hi_bound) return std::nullopt;
      const double next = std::min(lo * kStep, hi_bound);
      if (holds(next)) {
        hi = next;
        break;
      }
      lo = next;
    }
  }
  while (hi / lo > 1.0 + tol) {
    const double mid = std::sqrt(lo * hi);
    if (holds(mid)) {
      hi = mid;
    } else {
      lo = mid;
    }
  }
  return hi;
}

/// Residual of max-error mode: log(model MSE(u)) - log(target MSE), zero at the target.
struct ErrorResidual {
  const MagnitudeBins* bins;
  double kappa;
  double log_target_mse;

  template <typename T>
  bool operator()(const T* u, T* residual) const {
    using std::log;
    residual[0] = log(model_mse(*bins, u[0], kappa)) - T(log_target_mse);
    return true;
  }
};

/// Distortion residual of budget mode: sqrt(model MSE(u)); its square is the dimension's MSE.
struct DistortionResidual {
  const MagnitudeBins* bins;
  double kappa;

  template <typename T>
  bool operator()(const T* u, T* residual) const {
    using std::sqrt;
    residual[0] = sqrt(model_mse(*bins, u[0], kappa));
    return true;
  }
};

/// Rate residual of budget mode: sqrt(lambda * model bits(u)); its square prices the bits.
struct RateResidual {
  const MagnitudeBins* bins;
  double kappa;
  double lambda;

  template <typename T>
  bool operator()(const T* u, T* residual) const {
    using std::sqrt;
    residual[0] = sqrt(T(lambda) * (model_bits(*bins, u[0], kappa) + T(1e-12)));
    return true;
  }
};

/// Runs one Ceres solve quietly and deterministically.
inline void solve_quietly(ceres::Problem& problem, int max_iterations) {
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = max_iterations;
  options.function_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.parameter_tolerance = 1e-10;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
}

/// A compact rendering of a number for messages.
inline std::string number(double v) {
  std::ostringstream out;
  out.precision(4);
  out << v;
  return out.str();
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
    out.push_back(detail::true_error(data[static_cast<std::size_t>(d)],
                                     std::abs(scale_of(scales, d)), true, state, state_threshold));
  }
  return out;
}

/// Tunes one quantization scale per dimension on normalized `chunks` (all H x D, finite).
///
/// Max-error mode (options.max_error): each non-state dimension d gets the smallest scale whose
/// true error (options.metric) on `chunks` is at most max_error[d]; the Ceres solve of
/// log MSE_model(u_d) = log target^2 gives the start and a bracketing search with the true
/// rounding the answer. Budget mode (options.token_budget): the scales minimize
/// sum_d MSE_model_d + lambda * sum_d bits_model_d (residuals sqrt(MSE_d), sqrt(lambda bits_d)),
/// and a search on lambda with `count_tokens` (the true BPE) finds the smallest lambda whose
/// mean tokens per chunk stay within the budget. In both modes each state dimension gets the
/// smallest scale that reproduces its state at every step of `chunks`.
///
/// `count_tokens` measures mean tokens per chunk at a scale vector; it is required in budget
/// mode and, in max-error mode, called once to report ScaleFit::mean_tokens.
///
/// Throws InvalidArgument for malformed chunks or options (neither or both targets, a target
/// that is not positive and finite, a state dimension out of range, scale bounds out of order,
/// budget mode without a counter). Fails with Errc::invalid_argument when there are fewer than
/// options.min_chunks chunks, and with Errc::unreachable for a target no scale in
/// [min_scale, max_scale] reaches: an error below the rounding floor, a state that max_scale
/// cannot reproduce, a budget under one token per dimension or below what min_scale needs.
inline core::Result<ScaleFit> tune_scales(std::span<const core::ActionChunk> chunks,
                                          const ScaleFitOptions& options,
                                          const TokenCounter& count_tokens = {}) {
  using detail::number;
  const auto started = std::chrono::steady_clock::now();
  const bool budget_mode = options.token_budget.has_value();
  if (budget_mode == !options.max_error.empty()) {
    throw core::InvalidArgument("tune_scales: give exactly one target: max_error or token_budget");
  }
  if (!(options.min_scale > 0.0) || !(options.max_scale > options.min_scale) ||
      !std::isfinite(options.max_scale)) {
    throw core::InvalidArgument("tune_scales: need 0 < min_scale < max_scale < infinity, got " +
                                number(options.min_scale) + " and " + number(options.max_scale));
  }
  if (!(options.max_coefficient > 0.0)) {
    throw core::InvalidArgument("tune_scales: max_coefficient must be positive, got " +
                                number(options.max_coefficient));
  }
  if (!(options.sharpness > 0.0) || !std::isfinite(options.sharpness) ||
      !(options.tolerance > 0.0) || !std::isfinite(options.state_threshold)) {
    throw core::InvalidArgument(
        "tune_scales: sharpness and tolerance must be positive, state_threshold finite");
  }
  if (budget_mode && !count_tokens) {
    throw core::InvalidArgument("tune_scales: a token budget needs a token counter (the true BPE)");
  }
  if (chunks.size() < std::max<std::size_t>(options.min_chunks, 1)) {
    return core::fail(core::Errc::invalid_argument,
                      std::to_string(chunks.size()) +
                          " chunks are too few to tune scales (at least " +
                          std::to_string(std::max<std::size_t>(options.min_chunks, 1)) + ")");
  }
  const auto data = detail::split_dimensions(chunks, "tune_scales");
  const auto dim = static_cast<core::Index>(data.size());
  const auto udim = static_cast<std::size_t>(dim);

  std::vector<bool> is_state(udim, false);
  for (const core::Index d : options.state_dims) {
    if (d < 0 || d >= dim) {
      throw core::InvalidArgument("tune_scales: state dimension " + std::to_string(d) +
                                  " is out of range (D = " + std::to_string(dim) + ")");
    }
    is_state[static_cast<std::size_t>(d)] = true;
  }
  std::vector<double> targets(udim, 0.0);
  if (!budget_mode) {
    if (options.max_error.size() != 1 && options.max_error.size() != udim) {
      throw core::InvalidArgument(
          "tune_scales: max_error has " + std::to_string(options.max_error.size()) +
          " values; expected 1 or one per dimension (" + std::to_string(dim) + ")");
    }
    for (std::size_t d = 0; d < udim; ++d) {
      const double e = options.max_error.size() == 1 ? options.max_error[0] : options.max_error[d];
      if (!(e > 0.0) || !std::isfinite(e)) {
        throw core::InvalidArgument("tune_scales: max_error for dimension " + std::to_string(d) +
                                    " must be positive and finite, got " + number(e));
      }
      targets[d] = is_state[d] ? 0.0 : e;
    }
  } else {
    const double budget = *options.token_budget;
    if (!(budget > 0.0) || !std::isfinite(budget)) {
      throw core::InvalidArgument("tune_scales: token_budget must be positive and finite, got " +
                                  number(budget));
    }
    if (budget < static_cast<double>(dim)) {
      return core::fail(core::Errc::unreachable,
                        "a budget of " + number(budget) +
                            " tokens per chunk is under one token per dimension (D = " +
                            std::to_string(dim) + ")");
    }
  }

  ScaleFit fit;
  fit.scales.assign(udim, 1.0);
  fit.dims.resize(udim);
  const double n_chunks = static_cast<double>(chunks.size());
  std::vector<detail::MagnitudeBins> bins(udim);
  for (std::size_t d = 0; d < udim; ++d) {
    const auto& values = data[d].values;
    std::vector<double> coefficients(data[d].coefficients.data(),
                                     data[d].coefficients.data() + data[d].coefficients.size());
    bins[d] = detail::bin_magnitudes(coefficients, n_chunks);
    fit.dims[d].state = is_state[d];
    fit.dims[d].target = targets[d];
    const double first = values(0, 0);
    fit.dims[d].constant = (values.array() == first).all();
    if (fit.dims[d].constant) {
      fit.notes.push_back("dimension " + std::to_string(d) + " is constant (" + number(first) +
                          ", zero variance) on the fitting chunks" +
                          (bins[d].empty() ? "; every scale codes it exactly, it keeps scale 1"
                                           : "; its scale only has to reproduce that value"));
    }
  }
  const double lo = options.min_scale;
  // Each dimension's largest scale: max_scale, or less where max_coefficient caps it.
  std::vector<double> hi_of(udim, options.max_scale);
  for (std::size_t d = 0; d < udim; ++d) {
    const double largest = data[d].coefficients.cwiseAbs().maxCoeff();
    if (largest > 0.0) hi_of[d] = std::min(options.max_scale, options.max_coefficient / largest);
    if (hi_of[d] <= lo) {
      return core::fail(core::Errc::unreachable,
                        "dimension " + std::to_string(d) + ": the coefficient cap " +
                            number(options.max_coefficient) + " allows no scale above min_scale " +
                            number(lo) + " (largest |coefficient| " + number(largest) + ")");
    }
  }
  const double kappa = options.sharpness;
  const bool time_domain = options.metric == ErrorMetric::max_abs;

  // State dimensions: the smallest scale that keeps every step on its side of the threshold.
  for (std::size_t d = 0; d < udim; ++d) {
    if (!is_state[d]) continue;
    auto holds = [&](double s) {
      return detail::true_error(data[d], s, true, true, options.state_threshold).state_mismatches ==
             0;
    };
    const double hi = hi_of[d];
    const auto s = detail::smallest_scale(1.0, lo, hi, options.tolerance, holds);
    if (!s) {
      const auto at_max = detail::true_error(data[d], hi, true, true, options.state_threshold);
      return core::fail(core::Errc::unreachable, "state dimension " + std::to_string(d) +
                                                     ": even the largest scale " + number(hi) +
                                                     " flips the state at " +
                                                     std::to_string(at_max.state_mismatches) +
                                                     " steps (values at or next to the threshold " +
                                                     number(options.state_threshold) + ")");
    }
    fit.scales[d] = *s;
  }

  if (!budget_mode) {
    // The smooth model's scale for each target, then the true rounding decides.
    std::vector<double> start(udim, 1.0);
    std::vector<double> log_target(udim, 0.0);
    for (int pass = 0; pass < (time_domain ? 2 : 1); ++pass) {
      ceres::Problem problem;
      std::vector<double> u(udim, 0.0);
      bool any = false;
      for (std::size_t d = 0; d < udim; ++d) {
        if (is_state[d] || bins[d].empty()) continue;
        double rmse_target = targets[d];
        if (time_domain) {
          // max-abs = ratio * RMSE; the ratio starts at 3 and is then measured on the data.
          double ratio = 3.0;
          if (pass == 1) {
            const auto e = detail::true_error(data[d], start[d], true, false, 0.0);
            if (e.rmse > 0.0) ratio = std::max(1.0, e.max_abs / e.rmse);
          }
          rmse_target = targets[d] / ratio;
        }
        u[d] = std::log(std::clamp(1.0 / (std::sqrt(12.0) * rmse_target), lo, hi_of[d]));
        log_target[d] = 2.0 * std::log(rmse_target);
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<detail::ErrorResidual, 1, 1>(
                                     new detail::ErrorResidual{&bins[d], kappa, log_target[d]}),
                                 nullptr, &u[d]);
        problem.SetParameterLowerBound(&u[d], 0, std::log(lo));
        problem.SetParameterUpperBound(&u[d], 0, std::log(hi_of[d]));
        any = true;
      }
      if (!any) break;
      detail::solve_quietly(problem, options.max_solver_iterations);
      ++fit.solver_runs;
      for (std::size_t d = 0; d < udim; ++d) {
        if (!is_state[d] && !bins[d].empty()) start[d] = std::exp(u[d]);
      }
    }
    for (std::size_t d = 0; d < udim; ++d) {
      if (is_state[d] || bins[d].empty()) continue;
      auto error_of = [&](double s) {
        const auto e = detail::true_error(data[d], s, time_domain, false, 0.0);
        return time_domain ? e.max_abs : e.rmse;
      };
      auto holds = [&](double s) { return error_of(s) <= targets[d]; };
      const double hi = hi_of[d];
      const auto s = detail::smallest_scale(start[d], lo, hi, options.tolerance, holds);
      if (!s) {
        return core::fail(
            core::Errc::unreachable,
            "dimension " + std::to_string(d) + ": a max " +
                (time_domain ? "absolute error" : "RMSE") + " of " + number(targets[d]) +
                " is below the rounding floor; the largest scale " + number(hi) + " still leaves " +
                number(error_of(hi)) + " (about 1/(sqrt(12) scale) for RMSE)");
      }
      fit.scales[d] = *s;
    }
  } else {
    const double budget = *options.token_budget;
    // Scales minimizing sum MSE_d + lambda sum bits_d for one lambda (state and empty
    // dimensions keep their scales).
    auto solve_lambda = [&](double lambda) {
      std::vector<double> scales = fit.scales;
      ceres::Problem problem;
      std::vector<double> u(udim, 0.0);
      bool any = false;
      for (std::size_t d = 0; d < udim; ++d) {
        if (is_state[d] || bins[d].empty()) continue;
        u[d] = std::log(std::clamp(10.0, lo, hi_of[d]));
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<detail::DistortionResidual, 1, 1>(
                                     new detail::DistortionResidual{&bins[d], kappa}),
                                 nullptr, &u[d]);
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<detail::RateResidual, 1, 1>(
                                     new detail::RateResidual{&bins[d], kappa, lambda}),
                                 nullptr, &u[d]);
        problem.SetParameterLowerBound(&u[d], 0, std::log(lo));
        problem.SetParameterUpperBound(&u[d], 0, std::log(hi_of[d]));
        any = true;
      }
      if (any) {
        detail::solve_quietly(problem, options.max_solver_iterations);
        ++fit.solver_runs;
        for (std::size_t d = 0; d < udim; ++d) {
          if (!is_state[d] && !bins[d].empty()) scales[d] = std::exp(u[d]);
        }
      }
      return scales;
    };
    auto tokens = [&](const std::vector<double>& scales) {
      ++fit.token_evaluations;
      const double t = count_tokens(scales);
      if (!std::isfinite(t) || t < 0.0) {
        throw core::InvalidArgument("tune_scales: the token counter returned " + number(t));
      }
      return t;
    };
    constexpr double kLogLambdaLow = -30.0;  // lambda = e^-30: scales near max_scale
    constexpr double kLogLambdaHigh = 5.0;   // lambda = e^5: scales at min_scale
    // A feasible point first: the coarsest scales decide whether the budget is reachable.
    std::vector<double> best = fit.scales;
    for (std::size_t d = 0; d < udim; ++d) {
      if (!is_state[d] && !bins[d].empty()) best[d] = lo;
    }
    const double coarsest = tokens(best);
    if (coarsest > budget) {
      return core::fail(core::Errc::unreachable,
                        "a budget of " + number(budget) + " tokens per chunk is below the " +
                            number(coarsest) + " that the smallest scale " + number(lo) +
                            " (with the state dimensions held) needs");
    }
    double feasible = kLogLambdaHigh;
    double infeasible = kLogLambdaLow;
    // Regula falsi on log tokens against log lambda, kept inside the bracket by bisection.
    double t_feasible = coarsest;
    double t_infeasible = std::numeric_limits<double>::quiet_NaN();
    double guess = std::log(1e-4);
    while (fit.token_evaluations < options.max_token_evaluations) {
      double next = guess;
      if (!(next < feasible && next > infeasible)) next = 0.5 * (feasible + infeasible);
      const auto scales = solve_lambda(std::exp(next));
      const double t = tokens(scales);
      if (t <= budget) {
        feasible = next;
        t_feasible = t;
        best = scales;
        if (t >= budget * 0.99) break;
      } else {
        infeasible = next;
        t_infeasible = t;
      }
      if (std::isfinite(t_infeasible) && t_feasible > 0.0) {
        const double a = std::log(t_infeasible) - std::log(budget);
        const double b = std::log(budget) - std::log(t_feasible);
        guess = infeasible + (feasible - infeasible) * a / (a + b);
        if (std::abs(guess - feasible) < 1e-3 || std::abs(guess - infeasible) < 1e-3) {
          guess = 0.5 * (feasible + infeasible);
        }
      } else {
        guess = next - 3.0;  // no infeasible point yet: finer scales
      }
      if (feasible - infeasible < 1e-3) break;
    }
    fit.scales = best;
    fit.mean_tokens = t_feasible;
  }

  for (std::size_t d = 0; d < udim; ++d) {
    auto& out = fit.dims[d];
    out.scale = fit.scales[d];
    out.error = detail::true_error(data[d], out.scale, true, is_state[d], options.state_threshold);
    out.model_rmse =
        bins[d].empty() ? 0.0 : std::sqrt(detail::model_mse(bins[d], std::log(out.scale), kappa));
    if (!bins[d].empty()) fit.model_bits += detail::model_bits(bins[d], std::log(out.scale), kappa);
  }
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
  std::vector<char32_t> codes(static_cast<std::size_t>(h * dim));
  double pieces = 0.0;
  for (core::Index i = 0; i < n; ++i) {
    for (core::Index j = 0; j < h * dim; ++j)
      codes[static_cast<std::size_t>(j)] = static_cast<char32_t>(q(j, i) - low);
    split_gpt2(codes, true, [&](std::size_t, std::size_t) { pieces += 1.0; });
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
    std::vector<double> cap(udim);
    for (std::size_t d = 0; d < udim; ++d) {
      const double largest = data[d].coefficients.cwiseAbs().maxCoeff();
      cap[d] = largest > 0.0 ? std::min(options.max_scale, options.max_coefficient / largest)
                             : options.max_scale;
    }
    auto keeps_targets = [&](const std::vector<double>& scales) {
      for (std::size_t d = 0; d < udim; ++d) {
        if (scales[d] == base[d]) continue;
        if (scales[d] > cap[d]) return false;
        const bool state = fit.dims[d].state;
        const auto e = detail::true_error(
            data[d], scales[d], state || options.metric == ErrorMetric::max_abs, state, threshold);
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
