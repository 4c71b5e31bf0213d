#pragma once
// Test support: random GRPO batches (per-token log-probabilities of the policy, the old policy
// and the reference, a mask and one advantage per row) for the GRPO loss tests.

#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>
#include <lrft/rl/grpo_loss_types.hpp>

#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace lrft::testing_support {

/// A GRPO batch of N rows by T tokens, the arrays rl::GrpoBatch views.
template <typename Scalar>
struct GrpoTestBatch {
  rl::TokenMatrix<Scalar> lp, old, ref, mask;
  std::vector<Scalar> adv;
};

/// The lengths of the rows' prefix masks. empty_full_any: row 0 is empty, row 1 full and every
/// other row draws its length in [0, T]; empty_then_any: row 0 is empty and every other row
/// draws its length in [1, T].
enum class GrpoRowLengths { empty_full_any, empty_then_any };

/// The shape of the masks: prefix masks of the rows' lengths, masks with holes (each token on
/// with probability 0.6), or holes on the rows i with i % 3 == 2 and prefixes on the others.
enum class GrpoMasks { prefix, holes, mixed };

/// What random_grpo_batch writes at padding (tokens whose mask is 0): NaN without drawing
/// anything, or log-probabilities drawn as for the tokens that count.
enum class GrpoPadding { nan, drawn };

/// How random_grpo_batch draws a batch. Old log-probabilities are -U(old_low, old_high); the
/// policy's and the reference's are the old one plus a normal of standard deviation lp_sigma and
/// ref_sigma (so that ratios fall on both sides of the clip); the advantage of every row i with
/// (i + 1) % zero_advantage_every == 0 is exactly 0, the others standard normal.
struct GrpoBatchOptions {
  GrpoRowLengths lengths = GrpoRowLengths::empty_full_any;
  GrpoMasks masks = GrpoMasks::prefix;
  GrpoPadding padding = GrpoPadding::nan;
  double old_low = 0.05;
  double old_high = 3.0;
  double lp_sigma = 0.3;
  double ref_sigma = 0.4;
  int zero_advantage_every = 5;
};

/// A random batch of n x t from core::Rng(seed). Row by row: the row's length, then for each
/// token the mask's coin (rows with holes only) and, where the token counts or padding is
/// drawn, the old, the policy's and the reference's log-probabilities; last the row's
/// advantage (no draw where it is 0). Values are drawn in double and rounded to Scalar.
template <typename Scalar>
GrpoTestBatch<Scalar> random_grpo_batch(std::uint64_t seed, core::Index n, core::Index t,
                                        const GrpoBatchOptions& o = {}) {
  using Matrix = rl::TokenMatrix<Scalar>;
  core::Rng rng(seed);
  const auto nan = std::numeric_limits<Scalar>::quiet_NaN();
  GrpoTestBatch<Scalar> b{Matrix::Constant(n, t, nan), Matrix::Constant(n, t, nan),
                          Matrix::Constant(n, t, nan), Matrix::Zero(n, t),
                          std::vector<Scalar>(static_cast<std::size_t>(n))};
  const auto every = static_cast<core::Index>(o.zero_advantage_every);
  for (core::Index i = 0; i < n; ++i) {
    core::Index len = 0;
    if (o.lengths == GrpoRowLengths::empty_full_any) {
      len = i == 0   ? 0
            : i == 1 ? t
                     : static_cast<core::Index>(rng.below(static_cast<std::uint64_t>(t + 1)));
    } else {
      len = i == 0 ? 0 : 1 + static_cast<core::Index>(rng.below(static_cast<std::uint64_t>(t)));
    }
    const bool holes = o.masks == GrpoMasks::holes || (o.masks == GrpoMasks::mixed && i % 3 == 2);
    for (core::Index k = 0; k < t; ++k) {
      const bool on = holes ? rng.uniform(0.0, 1.0) < 0.6 : k < len;
      if (on) b.mask(i, k) = Scalar(1);
      if (!on && o.padding == GrpoPadding::nan) continue;
      const double old = -rng.uniform(o.old_low, o.old_high);
      b.old(i, k) = static_cast<Scalar>(old);
      b.lp(i, k) = static_cast<Scalar>(old + rng.normal(0.0, o.lp_sigma));
      b.ref(i, k) = static_cast<Scalar>(old + rng.normal(0.0, o.ref_sigma));
    }
    b.adv[static_cast<std::size_t>(i)] =
        (i + 1) % every == 0 ? Scalar(0) : static_cast<Scalar>(rng.normal());
  }
  return b;
}

}  // namespace lrft::testing_support
