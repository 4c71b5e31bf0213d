#pragma once
// lrft: requires ceres
/// \file
/// The searches behind tune_scales (lrft/tokenizer/scale_fit.hpp, docs/tokenizer-scales.md):
/// the true rounding error of one dimension, the bracketing search on a scale, and one function
/// per mode: the state search, the max-error solve and the budget mode's search on lambda.

#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/dct.hpp"
#include "lrft/tokenizer/detail/scale_fit_model.hpp"
#include "lrft/tokenizer/quantize.hpp"

#include <ceres/ceres.h>
#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <vector>

namespace lrft::tokenizer::detail {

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

/// The true quantization error of one dimension; tokenizer::DimensionError has the same fields.
struct RoundingError {
  double rmse = 0.0;                 ///< Root mean square error over all steps.
  double max_abs = 0.0;              ///< Largest absolute error over all steps (if measured).
  std::size_t state_mismatches = 0;  ///< Steps whose state flips (if measured).
};

/// What true_error measures besides the RMSE, which Parseval gives from the coefficients alone.
struct ErrorQuery {
  /// Also the largest absolute error over the time steps (an inverse DCT per chunk).
  bool max_abs = false;
  /// Also the steps that change side of this threshold; needs the inverse DCT, so it measures
  /// max_abs as well.
  std::optional<double> state_threshold = std::nullopt;
};

/// The true error of one dimension at scale s: coefficients rounded half to even and divided
/// back; transformed back to time steps when `query` asks for max_abs or states.
inline RoundingError true_error(const DimensionData& data, double s, const ErrorQuery& query) {
  const core::Index h = data.coefficients.rows();
  const core::Index n = data.coefficients.cols();
  const bool time_domain = query.max_abs || query.state_threshold.has_value();
  const auto& basis = dct_basis<double>(h);
  Eigen::VectorXd err(h);
  Eigen::VectorXd err_time(h);
  RoundingError out;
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
    if (query.state_threshold) {
      const double threshold = *query.state_threshold;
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

/// Which dimensions are state dimensions; throws InvalidArgument for one outside [0, dim).
inline std::vector<bool> state_mask(std::span<const core::Index> state_dims, core::Index dim) {
  std::vector<bool> is_state(static_cast<std::size_t>(dim), false);
  for (const core::Index d : state_dims) {
    if (d < 0 || d >= dim) {
      throw core::InvalidArgument("tune_scales: state dimension " + std::to_string(d) +
                                  " is out of range (D = " + std::to_string(dim) + ")");
    }
    is_state[static_cast<std::size_t>(d)] = true;
  }
  return is_state;
}

/// Each dimension's error target from max_error (one value, or one per dimension), 0 for state
/// dimensions; throws InvalidArgument for another count of values.
inline std::vector<double> error_targets(std::span<const double> max_error,
                                         const std::vector<bool>& is_state) {
  const std::size_t udim = is_state.size();
  if (max_error.size() != 1 && max_error.size() != udim) {
    throw core::InvalidArgument("tune_scales: max_error has " + std::to_string(max_error.size()) +
                                " values; expected 1 or one per dimension (" +
                                std::to_string(udim) + ")");
  }
  std::vector<double> targets(udim, 0.0);
  for (std::size_t d = 0; d < udim; ++d)
    targets[d] = is_state[d] ? 0.0 : (max_error.size() == 1 ? max_error[0] : max_error[d]);
  return targets;
}

/// Each dimension's largest scale: max_scale, or less where max_coefficient / max|c_d| caps it.
inline std::vector<double> scale_caps(const std::vector<DimensionData>& data, double max_scale,
                                      double max_coefficient) {
  std::vector<double> caps(data.size(), max_scale);
  for (std::size_t d = 0; d < data.size(); ++d) {
    const double largest = data[d].coefficients.cwiseAbs().maxCoeff();
    if (largest > 0.0) caps[d] = std::min(max_scale, max_coefficient / largest);
  }
  return caps;
}

/// What every mode searches over: the fitting data per dimension, its model, and the bounds on
/// its scale.
struct ScaleSearch {
  std::vector<DimensionData> data;  ///< Samples and coefficients per dimension.
  std::vector<MagnitudeBins> bins;  ///< The model's coefficient bins per dimension.
  std::vector<bool> is_state;       ///< Whether each dimension is a state dimension.
  std::vector<double> upper;        ///< Each dimension's largest scale (max_scale or its cap).
  double lower = 0.0;               ///< The smallest scale (min_scale).
  double kappa = 0.0;               ///< The model's sharpness.
  double tolerance = 0.0;           ///< Relative width at which a search on a scale stops.
  double state_threshold = 0.0;     ///< The state threshold.
  int max_solver_iterations = 0;    ///< The most iterations of each Ceres solve.

  /// Whether dimension d is tuned by the mode's model: not a state dimension and not all zero.
  [[nodiscard]] bool modelled(std::size_t d) const { return !is_state[d] && !bins[d].empty(); }
  /// The number of dimensions.
  [[nodiscard]] std::size_t dims() const noexcept { return data.size(); }
};

/// What the searches spend, for ScaleFit.
struct SearchCost {
  int solver_runs = 0;        ///< Ceres solves run.
  int token_evaluations = 0;  ///< Token counts spent.
};

/// The state search: each state dimension's scale becomes the smallest in [lower, upper[d]] at
/// which no step of the fitting chunks changes side of the threshold. Fails with
/// Errc::unreachable for a state dimension that not even upper[d] reproduces.
inline core::Result<void> fit_state_scales(const ScaleSearch& search, std::vector<double>& scales) {
  const ErrorQuery states{.max_abs = true, .state_threshold = search.state_threshold};
  for (std::size_t d = 0; d < search.dims(); ++d) {
    if (!search.is_state[d]) continue;
    auto holds = [&](double s) {
      return true_error(search.data[d], s, states).state_mismatches == 0;
    };
    const double hi = search.upper[d];
    const auto s = smallest_scale(1.0, search.lower, hi, search.tolerance, holds);
    if (!s) {
      const auto at_max = true_error(search.data[d], hi, states);
      return core::fail(
          core::Errc::unreachable,
          "state dimension " + std::to_string(d) + ": even the largest scale " + number(hi) +
              " flips the state at " + std::to_string(at_max.state_mismatches) +
              " steps (values at or next to the threshold " + number(search.state_threshold) + ")");
    }
    scales[d] = *s;
  }
  return {};
}

/// The error targets of max-error mode: each modelled dimension's largest error, and which
/// error it bounds.
struct ErrorTargets {
  std::vector<double> max_error;  ///< Per dimension; 0 for state dimensions.
  bool max_abs = false;           ///< The largest absolute error, not the RMSE.
};

/// The model's scale for each modelled dimension's target (1 elsewhere): Ceres solves
/// log MSE_model(u_d) = log E_d^2 per dimension, bounded to [log lower, log upper[d]]. For
/// max-abs targets the RMSE target is E_d / r_d, with r_d = 3 in a first solve and then the
/// max-abs / RMSE ratio measured with the true rounding at its answer.
inline std::vector<double> model_error_scales(const ScaleSearch& search,
                                              const ErrorTargets& targets, SearchCost& cost) {
  const std::size_t udim = search.dims();
  std::vector<double> start(udim, 1.0);
  for (int pass = 0; pass < (targets.max_abs ? 2 : 1); ++pass) {
    ceres::Problem problem;
    std::vector<double> u(udim, 0.0);
    bool any = false;
    for (std::size_t d = 0; d < udim; ++d) {
      if (!search.modelled(d)) continue;
      double rmse_target = targets.max_error[d];
      if (targets.max_abs) {
        double ratio = 3.0;
        if (pass == 1) {
          const auto e = true_error(search.data[d], start[d], {.max_abs = true});
          if (e.rmse > 0.0) ratio = std::max(1.0, e.max_abs / e.rmse);
        }
        rmse_target = targets.max_error[d] / ratio;
      }
      u[d] = std::log(
          std::clamp(1.0 / (std::sqrt(12.0) * rmse_target), search.lower, search.upper[d]));
      const double log_target = 2.0 * std::log(rmse_target);
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ErrorResidual, 1, 1>(
                                   new ErrorResidual{&search.bins[d], search.kappa, log_target}),
                               nullptr, &u[d]);
      problem.SetParameterLowerBound(&u[d], 0, std::log(search.lower));
      problem.SetParameterUpperBound(&u[d], 0, std::log(search.upper[d]));
      any = true;
    }
    if (!any) break;
    solve_quietly(problem, search.max_solver_iterations);
    ++cost.solver_runs;
    for (std::size_t d = 0; d < udim; ++d) {
      if (search.modelled(d)) start[d] = std::exp(u[d]);
    }
  }
  return start;
}

/// The max-error solve: each modelled dimension's scale becomes the smallest in
/// [lower, upper[d]] (within the tolerance) whose true error is at most its target, searched
/// from the model's scale. Fails with Errc::unreachable for a target below the rounding floor.
inline core::Result<void> fit_error_scales(const ScaleSearch& search, const ErrorTargets& targets,
                                           std::vector<double>& scales, SearchCost& cost) {
  const std::vector<double> start = model_error_scales(search, targets, cost);
  for (std::size_t d = 0; d < search.dims(); ++d) {
    if (!search.modelled(d)) continue;
    auto error_of = [&](double s) {
      const auto e = true_error(search.data[d], s, {.max_abs = targets.max_abs});
      return targets.max_abs ? e.max_abs : e.rmse;
    };
    auto holds = [&](double s) { return error_of(s) <= targets.max_error[d]; };
    const double hi = search.upper[d];
    const auto s = smallest_scale(start[d], search.lower, hi, search.tolerance, holds);
    if (!s) {
      return core::fail(core::Errc::unreachable,
                        "dimension " + std::to_string(d) + ": a max " +
                            (targets.max_abs ? "absolute error" : "RMSE") + " of " +
                            number(targets.max_error[d]) +
                            " is below the rounding floor; the largest scale " + number(hi) +
                            " still leaves " + number(error_of(hi)) +
                            " (about 1/(sqrt(12) scale) for RMSE)");
    }
    scales[d] = *s;
  }
  return {};
}

/// The scales minimizing sum_d MSE_model_d + lambda sum_d bits_model_d over the modelled
/// dimensions, each started at scale 10 and bounded to [lower, upper[d]]; the other dimensions
/// keep their entries of `held`.
inline std::vector<double> rate_distortion_scales(const ScaleSearch& search, double lambda,
                                                  const std::vector<double>& held,
                                                  SearchCost& cost) {
  const std::size_t udim = search.dims();
  std::vector<double> scales = held;
  ceres::Problem problem;
  std::vector<double> u(udim, 0.0);
  bool any = false;
  for (std::size_t d = 0; d < udim; ++d) {
    if (!search.modelled(d)) continue;
    u[d] = std::log(std::clamp(10.0, search.lower, search.upper[d]));
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<DistortionResidual, 1, 1>(
                                 new DistortionResidual{&search.bins[d], search.kappa}),
                             nullptr, &u[d]);
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<RateResidual, 1, 1>(
                                 new RateResidual{&search.bins[d], search.kappa, lambda}),
                             nullptr, &u[d]);
    problem.SetParameterLowerBound(&u[d], 0, std::log(search.lower));
    problem.SetParameterUpperBound(&u[d], 0, std::log(search.upper[d]));
    any = true;
  }
  if (any) {
    solve_quietly(problem, search.max_solver_iterations);
    ++cost.solver_runs;
    for (std::size_t d = 0; d < udim; ++d) {
      if (search.modelled(d)) scales[d] = std::exp(u[d]);
    }
  }
  return scales;
}

/// Mean tokens per chunk at a scale vector (tokenizer::TokenCounter).
using CountTokens = std::function<double(std::span<const double> scales)>;

/// What budget mode may spend.
struct TokenBudget {
  double tokens = 0.0;      ///< The most mean tokens per chunk.
  int max_evaluations = 0;  ///< The most token counts, cost.token_evaluations included.
};

/// The budget mode's root finding: regula falsi on log tokens against log lambda, kept inside
/// the bracket [-30, 5] by bisection, for the smallest lambda whose rate_distortion_scales stay
/// within the budget, with `count_tokens` (the true BPE) measuring each candidate. `scales` holds
/// the state dimensions' scales on entry and the best feasible point found on return; the result is
/// its mean tokens per chunk. Fails with Errc::unreachable when not even `lower` on every modelled
/// dimension fits the budget; throws InvalidArgument when the counter returns a negative or
/// non-finite count.
inline core::Result<double> fit_budget_scales(const ScaleSearch& search, const TokenBudget& budget,
                                              const CountTokens& count_tokens,
                                              std::vector<double>& scales, SearchCost& cost) {
  auto tokens = [&](const std::vector<double>& at) {
    ++cost.token_evaluations;
    const double t = count_tokens(at);
    if (!std::isfinite(t) || t < 0.0) {
      throw core::InvalidArgument("tune_scales: the token counter returned " + number(t));
    }
    return t;
  };
  constexpr double kLogLambdaLow = -30.0;  // lambda = e^-30: scales near max_scale
  constexpr double kLogLambdaHigh = 5.0;   // lambda = e^5: scales at min_scale
  const std::vector<double> held = scales;
  // A feasible point first: the coarsest scales decide whether the budget is reachable.
  std::vector<double> best = held;
  for (std::size_t d = 0; d < search.dims(); ++d) {
    if (search.modelled(d)) best[d] = search.lower;
  }
  const double coarsest = tokens(best);
  if (coarsest > budget.tokens) {
    return core::fail(core::Errc::unreachable,
                      "a budget of " + number(budget.tokens) + " tokens per chunk is below the " +
                          number(coarsest) + " that the smallest scale " + number(search.lower) +
                          " (with the state dimensions held) needs");
  }
  double feasible = kLogLambdaHigh;
  double infeasible = kLogLambdaLow;
  double t_feasible = coarsest;
  double t_infeasible = std::numeric_limits<double>::quiet_NaN();
  double guess = std::log(1e-4);
  while (cost.token_evaluations < budget.max_evaluations) {
    double next = guess;
    if (!(next < feasible && next > infeasible)) next = 0.5 * (feasible + infeasible);
    const auto candidate = rate_distortion_scales(search, std::exp(next), held, cost);
    const double t = tokens(candidate);
    if (t <= budget.tokens) {
      feasible = next;
      t_feasible = t;
      best = candidate;
      if (t >= budget.tokens * 0.99) break;
    } else {
      infeasible = next;
      t_infeasible = t;
    }
    if (std::isfinite(t_infeasible) && t_feasible > 0.0) {
      const double a = std::log(t_infeasible) - std::log(budget.tokens);
      const double b = std::log(budget.tokens) - std::log(t_feasible);
      guess = infeasible + (feasible - infeasible) * a / (a + b);
      if (std::abs(guess - feasible) < 1e-3 || std::abs(guess - infeasible) < 1e-3) {
        guess = 0.5 * (feasible + infeasible);
      }
    } else {
      guess = next - 3.0;  // no infeasible point yet: finer scales
    }
    if (feasible - infeasible < 1e-3) break;
  }
  scales = best;
  return t_feasible;
}

}  // namespace lrft::tokenizer::detail
