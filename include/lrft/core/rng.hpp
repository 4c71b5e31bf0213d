#pragma once
/// \file
/// Rng: a seeded random number generator whose streams are the same on every platform and
/// standard library (xoshiro256** seeded through SplitMix64; normals by the Box-Muller
/// transform), so that a seed names one experiment everywhere.

#include "lrft/core/errors.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <span>
#include <string>

namespace lrft::core {

/// A deterministic random number generator; models std::uniform_random_bit_generator.
///
/// Not thread-safe: give each thread its own generator, e.g. `rng.split(thread_index)`.
class Rng {
 public:
  using result_type = std::uint64_t;  ///< The type of raw draws.

  /// A generator whose stream is a function of `seed` alone.
  explicit Rng(std::uint64_t seed = 0) noexcept { reseed(seed); }

  /// Restarts the stream as Rng(seed) would.
  void reseed(std::uint64_t seed) noexcept {
    std::uint64_t x = seed;
    for (auto& word : state_) word = splitmix64(x);
    has_spare_normal_ = false;
  }

  /// The smallest raw draw.
  static constexpr result_type min() noexcept { return 0; }
  /// The largest raw draw.
  static constexpr result_type max() noexcept { return std::numeric_limits<result_type>::max(); }

  /// The next 64 raw random bits (xoshiro256**).
  result_type operator()() noexcept {
    const std::uint64_t result = rotl(state_[1] * 5, 7) * 9;
    const std::uint64_t t = state_[1] << 17;
    state_[2] ^= state_[0];
    state_[3] ^= state_[1];
    state_[1] ^= state_[2];
    state_[0] ^= state_[3];
    state_[2] ^= t;
    state_[3] = rotl(state_[3], 45);
    return result;
  }

  /// A uniform double in [0, 1) with 53 random bits.
  double uniform() noexcept { return static_cast<double>((*this)() >> 11) * 0x1.0p-53; }

  /// A uniform double in [lo, hi).
  double uniform(double lo, double hi) noexcept { return lo + (hi - lo) * uniform(); }

  /// A uniform integer in [0, n); n must be positive.
  std::uint64_t below(std::uint64_t n) {
    if (n == 0) throw InvalidArgument("Rng::below: n must be positive");
    // Rejection of the lowest (2^64 mod n) raw values leaves an unbiased remainder.
    const std::uint64_t threshold = (0 - n) % n;
    std::uint64_t x = (*this)();
    while (x < threshold) x = (*this)();
    return x % n;
  }

  /// A standard normal draw (mean 0, standard deviation 1).
  double normal() noexcept {
    if (has_spare_normal_) {
      has_spare_normal_ = false;
      return spare_normal_;
    }
    double u1 = uniform();
    while (u1 <= 0.0) u1 = uniform();
    const double u2 = uniform();
    const double radius = std::sqrt(-2.0 * std::log(u1));
    const double angle = 2.0 * std::numbers::pi * u2;
    spare_normal_ = radius * std::sin(angle);
    has_spare_normal_ = true;
    return radius * std::cos(angle);
  }

  /// A normal draw with the given mean and standard deviation.
  double normal(double mean, double stddev) noexcept { return mean + stddev * normal(); }

  /// An index drawn with probability proportional to `weights` (non-negative, finite, not all
  /// zero).
  std::size_t categorical(std::span<const double> weights) {
    double total = 0.0;
    for (std::size_t i = 0; i < weights.size(); ++i) {
      if (!(weights[i] >= 0.0) || !std::isfinite(weights[i])) {
        throw InvalidArgument("Rng::categorical: weight " + std::to_string(i) +
                              " is negative or not finite");
      }
      total += weights[i];
    }
    if (!(total > 0.0)) throw InvalidArgument("Rng::categorical: weights sum to zero");
    const double target = uniform() * total;
    double cumulative = 0.0;
    std::size_t last_positive = 0;
    for (std::size_t i = 0; i < weights.size(); ++i) {
      if (weights[i] <= 0.0) continue;
      cumulative += weights[i];
      last_positive = i;
      if (target < cumulative) return i;
    }
    return last_positive;  // rounding left target at the very top
  }

  /// An independent generator for sub-stream `stream` (a thread, an episode, a task), derived
  /// from this generator's seed state without advancing it.
  [[nodiscard]] Rng split(std::uint64_t stream) const noexcept {
    std::uint64_t x = state_[0] ^ (0x9E3779B97F4A7C15ULL * (stream + 1));
    Rng child(splitmix64(x) ^ state_[3]);
    return child;
  }

 private:
  static constexpr std::uint64_t rotl(std::uint64_t x, int k) noexcept {
    return (x << k) | (x >> (64 - k));
  }
  static constexpr std::uint64_t splitmix64(std::uint64_t& x) noexcept {
    std::uint64_t z = (x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }

  std::uint64_t state_[4] = {};
  double spare_normal_ = 0.0;
  bool has_spare_normal_ = false;
};

}  // namespace lrft::core
