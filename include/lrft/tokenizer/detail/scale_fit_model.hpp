#pragma once
/// \file
/// The smooth rate-distortion model behind scale tuning (see docs/tokenizer-scales.md), written
/// once for any scalar: double, float, and ceres::Jet, through which Ceres differentiates it.
///
/// A DCT coefficient of magnitude m quantized with scale s = exp(u) has x = m s. Rounding half to
/// even maps it to zero when x < 1/2; then it costs nothing and its whole value is error. When
/// x is well above 1/2 it leaves about 1/(12 s^2) of squared error (a uniform rounding error)
/// and costs about log2(2x) bits (sign and magnitude). The model blends the two regimes with a
/// logistic in log(2x):
///
///     p(x)    = 1 / (1 + (2x)^-kappa)                        (probability of a non-zero symbol)
///     e(m, s) = m^2 [ (1 - p) + p / (1 + 12 x^2) ]            (expected squared error)
///     b(m, s) = p log2(1 + 2x)                                 (expected bits)
///
/// m^2 / (1 + 12 x^2) is a smooth minimum of m^2 and 1/(12 s^2). Every piece is an infinitely
/// differentiable function of u = log s (for m > 0), so the model's Jacobian exists everywhere,
/// unlike the true error and rate, which are piecewise constant or kinked in s. e decreases
/// strictly in u (p increases, 1/(1+12x^2) decreases, and both lie in (0, 1)); b increases.

#include "lrft/core/errors.hpp"
#include "lrft/core/types.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numbers>
#include <vector>

namespace lrft::tokenizer::detail {

/// The magnitudes of one dimension's non-zero DCT coefficients, grouped in narrow geometric
/// bins: each bin carries its count and the root mean square of its members, so that the
/// model's "whole value is error" regime reproduces the exact sum of squares.
struct MagnitudeBins {
  std::vector<double> magnitude;  ///< Root mean square magnitude of each bin (> 0).
  std::vector<double> count;      ///< Number of coefficients in each bin.
  double coefficients = 0.0;      ///< All coefficients of the dimension, zeros included (N H).
  double chunks = 0.0;            ///< N, the number of chunks.

  /// Whether the dimension has no non-zero coefficient at all.
  [[nodiscard]] bool empty() const noexcept { return magnitude.empty(); }
};

/// Groups |values| into bins whose members lie within a factor (1 + width) of the bin's
/// smallest; zeros are counted in `coefficients` only. `values` is reordered.
inline MagnitudeBins bin_magnitudes(std::vector<double>& values, double chunks,
                                    double width = 0.01) {
  MagnitudeBins bins;
  bins.coefficients = static_cast<double>(values.size());
  bins.chunks = chunks;
  for (double& v : values) v = std::abs(v);
  std::sort(values.begin(), values.end());
  std::size_t i = 0;
  while (i < values.size() && values[i] == 0.0) ++i;
  while (i < values.size()) {
    const double start = values[i];
    const double limit = start * (1.0 + width);
    double sum_sq = 0.0;
    double n = 0.0;
    while (i < values.size() && values[i] <= limit) {
      sum_sq += values[i] * values[i];
      n += 1.0;
      ++i;
    }
    bins.magnitude.push_back(std::sqrt(sum_sq / n));
    bins.count.push_back(n);
  }
  return bins;
}

/// p = 1 / (1 + exp(-z)) without overflow for any z (z = kappa log(2x)).
template <typename T>
T logistic(const T& z) {
  using std::exp;
  if (z >= T(0.0)) return T(1.0) / (T(1.0) + exp(-z));
  const T e = exp(z);
  return e / (T(1.0) + e);
}

/// Expected squared error e(m, s) of one coefficient of magnitude m > 0 at log-scale u.
template <typename T>
T coefficient_squared_error(double m, const T& u, double kappa) {
  using std::exp;
  using std::log;
  const T x = T(m) * exp(u);
  const T p = logistic(T(kappa) * (T(std::log(2.0 * m)) + u));
  return T(m * m) * ((T(1.0) - p) + p / (T(1.0) + T(12.0) * x * x));
}

/// Expected bits b(m, s) of one coefficient of magnitude m > 0 at log-scale u.
template <typename T>
T coefficient_bits(double m, const T& u, double kappa) {
  using std::exp;
  using std::log;
  const T x = T(m) * exp(u);
  const T p = logistic(T(kappa) * (T(std::log(2.0 * m)) + u));
  return p * log(T(1.0) + T(2.0) * x) / T(std::numbers::ln2);
}

/// The model's mean squared error per sample of one dimension: by Parseval (the DCT is
/// orthonormal) the time-domain squared error of a chunk equals the sum of its coefficients'
/// squared errors, so MSE = sum_b count_b e(m_b, s) / (N H).
template <typename T>
T model_mse(const MagnitudeBins& bins, const T& u, double kappa) {
  T sum(0.0);
  for (std::size_t b = 0; b < bins.magnitude.size(); ++b) {
    sum += T(bins.count[b]) * coefficient_squared_error(bins.magnitude[b], u, kappa);
  }
  return sum / T(bins.coefficients);
}

/// The model's bits per chunk of one dimension: sum_b count_b b(m_b, s) / N.
template <typename T>
T model_bits(const MagnitudeBins& bins, const T& u, double kappa) {
  T sum(0.0);
  for (std::size_t b = 0; b < bins.magnitude.size(); ++b) {
    sum += T(bins.count[b]) * coefficient_bits(bins.magnitude[b], u, kappa);
  }
  return sum / T(bins.chunks);
}

}  // namespace lrft::tokenizer::detail
