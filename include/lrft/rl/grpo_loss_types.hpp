#pragma once
/// \file
/// What the GRPO loss (grpo_loss.hpp) takes and returns: a batch of N completions padded to T
/// tokens, as row-major N x T matrices of per-token values (TokenMatrix, or a view of a
/// framework's buffer), and the loss with what a trainer logs about it (GrpoLoss).

#include "lrft/core/types.hpp"

#include <Eigen/Core>

#include <optional>
#include <span>

namespace lrft::rl {

/// A batch of per-token values: one row per completion, one column per token position.
template <typename Scalar>
using TokenMatrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// A read-only view of a TokenMatrix (an Eigen::Map of a framework's buffer works).
template <typename Scalar>
using TokenMatrixRef = Eigen::Ref<const TokenMatrix<Scalar>>;

/// The inputs of the GRPO loss for N completions padded to T tokens.
template <typename Scalar>
struct GrpoBatch {
  TokenMatrixRef<Scalar> logp;      ///< N x T log-probs under the policy being optimized.
  TokenMatrixRef<Scalar> old_logp;  ///< N x T log-probs under the policy that sampled.
  TokenMatrixRef<Scalar>
      ref_logp;  ///< N x T log-probs under the frozen reference; 0 x 0 when kl_coef is 0.
  TokenMatrixRef<Scalar> mask;         ///< N x T, 1 for completion tokens and 0 for padding.
  std::span<const Scalar> advantages;  ///< N advantages, one per completion.
  /// dapo's normalizer (TRL's num_items_in_batch): the token count of the whole generation
  /// batch when this call sees a micro-batch of it; default the mask's sum.
  std::optional<Scalar> num_items_in_batch = std::nullopt;
};

/// The loss and what a trainer logs about it.
template <typename Scalar>
struct GrpoLoss {
  Scalar loss = 0;         ///< The aggregated loss (clipped surrogate plus kl_coef * KL).
  Scalar policy_loss = 0;  ///< The clipped-surrogate part of `loss`.
  Scalar kl = 0;           ///< Mean KL estimator over completion tokens (0 without ref_logp).
  Scalar clip_fraction =
      0;  ///< Share of tokens (sequences, for sequence ratios) whose gradient the clip stops.
  core::Index tokens = 0;  ///< Number of completion tokens (mask sum).
};

}  // namespace lrft::rl
