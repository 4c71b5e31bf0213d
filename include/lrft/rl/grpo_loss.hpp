#pragma once
/// \file
/// The GRPO loss of a padded batch of N completions by T tokens and its analytic gradient
/// J_loss_logp = d loss / d logp for every token, so that any framework can backpropagate it.
///
/// Per token (TRL GRPOTrainer._compute_loss; verl compute_policy_loss and kl_penalty):
///
///     x        = logp - old_logp                          (importance "token"), or one per
///     completion:
///                sum_t m_t (logp_t - old_t)               ("sequence_sum"), or
///                sum_t m_t (logp_t - old_t) / len         ("sequence_mean" = "sequence", TRL's
///                GSPO)
///     ratio    = exp(clamp(x, -L, L))                     L = log_ratio_clamp (verl: 20); none if
///     unset clipped  = clamp(ratio, 1 - clip_low, 1 + clip_high) pg       = -min(ratio * A,
///     clipped * A) pg       = min(pg, -A * c) where A < 0               dual clip, c =
///     clip_ratio_c (verl: 3); off if unset l_t      = pg + kl_coef * KL_t KL_t     = k1: logp -
///     ref | k2: 0.5 (logp - ref)^2 | k3: exp(ref - logp) - (ref - logp) - 1
///                | low_var_kl: k3 of clamp(ref - logp, -20, 20), clamped to [-10, 10] | abs: |logp
///                - ref|
///
/// aggregated with the padding mask m (loss_type, TRL's names):
///
///     grpo     mean_i ( sum_t m_it l_it / max(1, len_i) )
///     bnpo     sum_it m_it l_it / max(1, sum_it m_it)
///     dr_grpo  sum_it m_it l_it / (N * max_len)            max_len defaults to T
///     dapo     sum_it m_it l_it / num_items_in_batch        defaults to max(1, sum_it m_it)
///
/// Padded positions (m = 0) are never read for their values, so they may hold anything.

#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/rl/detail/grpo_loss_kernel.hpp"
#include "lrft/rl/grpo_loss_types.hpp"
#include "lrft/rl/grpo_options.hpp"

#include <Eigen/Core>

#include <string>
#include <type_traits>

namespace lrft::rl {

/// The GRPO loss of `batch` under `options` (the formulas at the top of this header).
///
/// Throws core::InvalidArgument when shapes disagree (old_logp, ref_logp or mask not N x T,
/// not N advantages), on an empty batch, a mask value other than 0 or 1, kl_coef > 0 without
/// ref_logp, options out of range, or a max_len shorter than a completion; fails with
/// Errc::non_finite naming the array, row and token when a log-prob at a completion token or an
/// advantage is NaN or infinite. Allocates nothing; safe to call from many threads.
template <typename Scalar>
core::Result<GrpoLoss<Scalar>> grpo_loss(const GrpoBatch<Scalar>& batch,
                                         const GrpoOptions& options = {}) {
  return detail::grpo_loss_impl(batch, options, static_cast<Scalar*>(nullptr), 0);
}

/// The GRPO loss and, in `J_loss_logp` (N x T, same shape as batch.logp), d loss / d logp of
/// every token (0 at padding). Same errors as the overload without gradient, plus
/// core::InvalidArgument when J_loss_logp has another shape; on failure J_loss_logp holds
/// unspecified values.
template <typename Scalar>
core::Result<GrpoLoss<Scalar>> grpo_loss(
    const GrpoBatch<Scalar>& batch, const GrpoOptions& options,
    std::type_identity_t<Eigen::Ref<TokenMatrix<Scalar>>> J_loss_logp) {
  if (J_loss_logp.rows() != batch.logp.rows() || J_loss_logp.cols() != batch.logp.cols()) {
    throw core::InvalidArgument("grpo_loss: J_loss_logp is " + std::to_string(J_loss_logp.rows()) +
                                " x " + std::to_string(J_loss_logp.cols()) + ", logp is " +
                                std::to_string(batch.logp.rows()) + " x " +
                                std::to_string(batch.logp.cols()));
  }
  return detail::grpo_loss_impl(batch, options, J_loss_logp.data(), J_loss_logp.outerStride());
}

}  // namespace lrft::rl
