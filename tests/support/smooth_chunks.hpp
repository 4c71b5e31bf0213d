#pragma once
// Test support: smooth random 10 x 7 action chunks (one sine per dimension), the fitting and
// scoring data of the reward tests over a real FastTokenizer.

#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

namespace lrft::testing_support {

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
