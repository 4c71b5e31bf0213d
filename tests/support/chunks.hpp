#pragma once
// Test support: random action chunks of H x D for the tokenizer, reward and policy tests (and
// the benchmarks). Every generator draws from a core::Rng in a documented order, so that a test
// that names its seed (or hands its own Rng on) sees the same chunks on every run.

#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace lrft::testing_support {

/// The walk of random_walks: each dimension starts uniform in [-start, start] and moves by a
/// normal step of standard deviation `step` per time step, clamped to [-1, 1].
struct WalkOptions {
  double start = 0.8;
  double step = 0.05;
};

/// `n` smooth random walks of h x d in [-1, 1] drawn from `rng`: chunk by chunk, dimension by
/// dimension, the start and then one step per time step.
inline std::vector<core::ActionChunk> random_walks(core::Rng& rng, int n, core::Index h,
                                                   core::Index d, WalkOptions o = {}) {
  std::vector<core::ActionChunk> chunks;
  for (int i = 0; i < n; ++i) {
    core::ActionChunk c(h, d);
    for (core::Index j = 0; j < d; ++j) {
      double x = rng.uniform(-o.start, o.start);
      for (core::Index t = 0; t < h; ++t) {
        x = std::clamp(x + rng.normal(0.0, o.step), -1.0, 1.0);
        c(t, j) = x;
      }
    }
    chunks.push_back(c);
  }
  return chunks;
}

/// random_walks drawn from a fresh core::Rng(seed).
inline std::vector<core::ActionChunk> random_walks(int n, core::Index h, core::Index d,
                                                   std::uint64_t seed, WalkOptions o = {}) {
  core::Rng rng(seed);
  return random_walks(rng, n, h, d, o);
}

/// The order in which uniform_chunk draws a chunk's entries: by_column is the storage order of
/// core::ActionChunk (each dimension's trajectory in turn), by_row one time step after another.
enum class FillOrder { by_column, by_row };

/// One h x d chunk of independent uniform values in [-1, 1), drawn from `rng` in `order`.
inline core::ActionChunk uniform_chunk(core::Rng& rng, core::Index h, core::Index d,
                                       FillOrder order) {
  core::ActionChunk c(h, d);
  if (order == FillOrder::by_column) {
    for (core::Index k = 0; k < c.size(); ++k) c.data()[k] = rng.uniform(-1.0, 1.0);
  } else {
    for (core::Index t = 0; t < h; ++t) {
      for (core::Index j = 0; j < d; ++j) c(t, j) = rng.uniform(-1.0, 1.0);
    }
  }
  return c;
}

/// `n` uniform_chunk's of h x d drawn one after another from a fresh core::Rng(seed).
inline std::vector<core::ActionChunk> uniform_chunks(int n, core::Index h, core::Index d,
                                                     std::uint64_t seed, FillOrder order) {
  core::Rng rng(seed);
  std::vector<core::ActionChunk> chunks;
  for (int i = 0; i < n; ++i) chunks.push_back(uniform_chunk(rng, h, d, order));
  return chunks;
}

/// `n` noisy ramps of h x d from a fresh core::Rng(seed): dimension j is a + b t / h plus
/// normal noise of standard deviation 0.02 per time step, with a uniform in [-1, 1) and b in
/// [-0.5, 0.5) drawn per dimension before its steps. Not clamped: it may leave [-1, 1] a little.
inline std::vector<core::ActionChunk> noisy_ramps(int n, core::Index h, core::Index d,
                                                  std::uint64_t seed) {
  core::Rng rng(seed);
  std::vector<core::ActionChunk> chunks;
  for (int i = 0; i < n; ++i) {
    core::ActionChunk c(h, d);
    for (core::Index j = 0; j < d; ++j) {
      const double a = rng.uniform(-1.0, 1.0);
      const double b = rng.uniform(-0.5, 0.5);
      for (core::Index t = 0; t < h; ++t) {
        c(t, j) = a + b * static_cast<double>(t) / static_cast<double>(h) + rng.normal(0.0, 0.02);
      }
    }
    chunks.push_back(c);
  }
  return chunks;
}

/// `count` chunks of 10 x 7 in [-1, 1]: dimension d is a + b sin(w t / 10), clamped, with a, b
/// and w drawn from `rng` per dimension.
inline std::vector<core::ActionChunk> smooth_sine_chunks(core::Rng& rng, int count) {
  std::vector<core::ActionChunk> chunks;
  for (int n = 0; n < count; ++n) {
    core::ActionChunk c(10, 7);
    for (core::Index d = 0; d < 7; ++d) {
      const double a = rng.uniform(-0.8, 0.8), b = rng.uniform(-0.5, 0.5),
                   w = rng.uniform(0.5, 3.0);
      for (core::Index t = 0; t < 10; ++t) {
        c(t, d) = std::clamp(a + b * std::sin(w * static_cast<double>(t) / 10.0), -1.0, 1.0);
      }
    }
    chunks.push_back(c);
  }
  return chunks;
}

}  // namespace lrft::testing_support
