#pragma once
/// \file
/// Data-parallel training passes: the batch is split into shards of sequences, the shards run
/// on core::parallel_for's workers (as many as it has threads, OMP_NUM_THREADS included, at
/// most one per shard), each shard's whole forward and backward pass single-threaded (Eigen
/// does not start threads inside a parallel region) with its own tape, and the shard gradients
/// are summed once at the end, in shard order: the result depends on the shard count only,
/// never on how many threads run the shards. One join per pass instead of one per matrix
/// product: on a small machine shared with other jobs, fine-grained threading (Eigen's
/// parallel GEMM spins while it waits for a descheduled thread) costs more than it gains; see
/// docs/policy.md.

#include "policy/transformer.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/parallel.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <span>
#include <vector>

namespace lrft::examples::policy {

/// Per-worker state of the data-parallel passes (reused across calls).
template <typename Scalar>
struct ShardedTape {
  /// A dynamic column vector of Scalar.
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  std::vector<Tape<Scalar>> tapes;  ///< One tape per shard.
  std::vector<Vector> gradients;    ///< One gradient per shard.
  std::vector<Scalar> losses;       ///< Weighted loss sum per shard.
  std::vector<Scalar> weights;      ///< Total weight per shard.
};

namespace detail {

// Shard s of `shards` covers sequences [b0, b1) of `n`.
inline std::pair<std::size_t, std::size_t> shard_range(std::size_t n, std::size_t shards,
                                                       std::size_t s) {
  return {n * s / shards, n * (s + 1) / shards};
}

}  // namespace detail

/// TransformerPolicy::cross_entropy computed over `shards` shards in parallel (0: one per
/// hardware thread, at most one per sequence): the same weighted-mean loss and gradient, up to
/// floating-point summation order. Throws what cross_entropy throws.
template <typename Scalar>
Scalar data_parallel_cross_entropy(const TransformerPolicy<Scalar>& policy,
                                   std::span<const Sequence<Scalar>> batch,
                                   typename TransformerPolicy<Scalar>::Vector* gradient,
                                   ShardedTape<Scalar>& state, int shards = 0) {
  if (batch.empty()) throw core::InvalidArgument("data_parallel_cross_entropy: empty batch");
  const std::size_t k = std::min<std::size_t>(
      batch.size(), static_cast<std::size_t>(shards > 0 ? shards : core::default_thread_count()));
  state.tapes.resize(k);
  state.gradients.resize(k);
  state.losses.assign(k, Scalar(0));
  state.weights.assign(k, Scalar(0));
  core::parallel_for(static_cast<Index>(k), [&](Index s, int) {
    const auto [b0, b1] = detail::shard_range(batch.size(), k, static_cast<std::size_t>(s));
    const auto shard = batch.subspan(b0, b1 - b0);
    Scalar weight = 0;
    for (const Sequence<Scalar>& seq : shard) {
      if (seq.weights.empty()) {
        weight += static_cast<Scalar>(seq.completion.size());
      } else {
        for (Scalar w : seq.weights) weight += w;
      }
    }
    state.weights[static_cast<std::size_t>(s)] = weight;
    if (!(weight > 0)) {
      state.gradients[static_cast<std::size_t>(s)].setZero(policy.parameter_count());
      (void)policy.forward(shard, state.tapes[static_cast<std::size_t>(s)]);  // checks the input
      return;
    }
    const Scalar loss = policy.cross_entropy(
        shard, gradient != nullptr ? &state.gradients[static_cast<std::size_t>(s)] : nullptr,
        state.tapes[static_cast<std::size_t>(s)]);
    state.losses[static_cast<std::size_t>(s)] = loss * weight;
  });
  Scalar total_weight = 0, total_loss = 0;
  for (std::size_t s = 0; s < k; ++s) {
    total_weight += state.weights[s];
    total_loss += state.losses[s];
  }
  if (!(total_weight > 0)) {
    throw core::InvalidArgument("data_parallel_cross_entropy: the weights sum to zero");
  }
  if (gradient != nullptr) {
    gradient->setZero(policy.parameter_count());
    for (std::size_t s = 0; s < k; ++s) {
      if (state.weights[s] > 0) *gradient += (state.weights[s] / total_weight) * state.gradients[s];
    }
  }
  return total_loss / total_weight;
}

/// TransformerPolicy::log_probs over `shards` shards in parallel (0: one per hardware thread, at
/// most one per sequence): the B x L log-probabilities at `temperature` (0 past a completion's
/// end), each shard's rows computed as one batch, with the logits masked by `mask` if given.
/// Throws what log_probs throws.
template <typename Scalar>
typename TransformerPolicy<Scalar>::Matrix data_parallel_log_probs(
    const TransformerPolicy<Scalar>& policy, std::span<const Sequence<Scalar>> batch,
    Scalar temperature, ShardedTape<Scalar>& state, int shards = 0,
    const LogitsMask<Scalar>& mask = {}) {
  using Matrix = typename TransformerPolicy<Scalar>::Matrix;
  if (batch.empty()) throw core::InvalidArgument("data_parallel_log_probs: empty batch");
  Index longest = 0;
  for (const Sequence<Scalar>& s : batch)
    longest = std::max(longest, static_cast<Index>(s.completion.size()));
  const std::size_t k = std::min<std::size_t>(
      batch.size(), static_cast<std::size_t>(shards > 0 ? shards : core::default_thread_count()));
  state.tapes.resize(k);
  Matrix logp = Matrix::Zero(static_cast<Index>(batch.size()), longest);
  core::parallel_for(static_cast<Index>(k), [&](Index s, int) {
    const auto [b0, b1] = detail::shard_range(batch.size(), k, static_cast<std::size_t>(s));
    const Matrix part = policy.log_probs(batch.subspan(b0, b1 - b0), temperature,
                                         state.tapes[static_cast<std::size_t>(s)], mask);
    logp.block(static_cast<Index>(b0), 0, part.rows(), part.cols()) = part;
  });
  return logp;
}

/// backward_log_probs over the shards of the data_parallel_log_probs pass still held in `state`
/// (the parameters unchanged since): the gradient of sum_bj J_bj logp_bj into `gradient`, for
/// J_loss_logp of B x L (B the pass's sequences, L at least its longest completion). The same
/// bits as data_parallel_log_prob_backward over the same sequences and shards, without
/// recomputing the forward pass.
template <typename Scalar>
void data_parallel_backward_log_probs(
    const TransformerPolicy<Scalar>& policy, ShardedTape<Scalar>& state,
    const Eigen::Ref<const typename TransformerPolicy<Scalar>::Matrix>& J_loss_logp,
    typename TransformerPolicy<Scalar>::Vector& gradient) {
  using Matrix = typename TransformerPolicy<Scalar>::Matrix;
  const std::size_t k = state.tapes.size();
  std::vector<Index> first(k + 1, 0);
  for (std::size_t s = 0; s < k; ++s) {
    first[s + 1] = first[s] + state.tapes[s].batch;
    if (state.tapes[s].outputs > J_loss_logp.cols()) {
      throw core::InvalidArgument("data_parallel_backward_log_probs: J_loss_logp has " +
                                  std::to_string(J_loss_logp.cols()) + " columns, shard " +
                                  std::to_string(s) + " has completions of " +
                                  std::to_string(state.tapes[s].outputs));
    }
  }
  if (k == 0 || J_loss_logp.rows() != first[k]) {
    throw core::InvalidArgument("data_parallel_backward_log_probs: J_loss_logp has " +
                                std::to_string(J_loss_logp.rows()) + " rows, the pass " +
                                std::to_string(first[k]));
  }
  state.gradients.resize(k);
  core::parallel_for(static_cast<Index>(k), [&](Index s, int) {
    auto& tape = state.tapes[static_cast<std::size_t>(s)];
    const Matrix J =
        J_loss_logp.block(first[static_cast<std::size_t>(s)], 0, tape.batch, tape.outputs);
    policy.backward_log_probs(tape, J, state.gradients[static_cast<std::size_t>(s)]);
  });
  gradient.setZero(policy.parameter_count());
  for (std::size_t s = 0; s < k; ++s) gradient += state.gradients[s];
}

/// log_probs followed by backward_log_probs over `shards` shards in parallel: the gradient of
/// sum_bj J_bj logp_bj (J_loss_logp is B x L, L the longest completion) into `gradient`; returns
/// the B x L log-probabilities at `temperature`, with the logits masked by `mask` if given.
template <typename Scalar>
typename TransformerPolicy<Scalar>::Matrix data_parallel_log_prob_backward(
    const TransformerPolicy<Scalar>& policy, std::span<const Sequence<Scalar>> batch,
    Scalar temperature,
    const Eigen::Ref<const typename TransformerPolicy<Scalar>::Matrix>& J_loss_logp,
    typename TransformerPolicy<Scalar>::Vector& gradient, ShardedTape<Scalar>& state,
    int shards = 0, const LogitsMask<Scalar>& mask = {}) {
  using Matrix = typename TransformerPolicy<Scalar>::Matrix;
  if (batch.empty()) throw core::InvalidArgument("data_parallel_log_prob_backward: empty batch");
  Index longest = 0;
  for (const Sequence<Scalar>& s : batch)
    longest = std::max(longest, static_cast<Index>(s.completion.size()));
  if (J_loss_logp.rows() != static_cast<Index>(batch.size()) || J_loss_logp.cols() != longest) {
    throw core::InvalidArgument("data_parallel_log_prob_backward: J_loss_logp must be " +
                                std::to_string(batch.size()) + " x " + std::to_string(longest));
  }
  const std::size_t k = std::min<std::size_t>(
      batch.size(), static_cast<std::size_t>(shards > 0 ? shards : core::default_thread_count()));
  state.tapes.resize(k);
  state.gradients.resize(k);
  Matrix logp = Matrix::Zero(static_cast<Index>(batch.size()), longest);
  core::parallel_for(static_cast<Index>(k), [&](Index s, int) {
    const auto [b0, b1] = detail::shard_range(batch.size(), k, static_cast<std::size_t>(s));
    auto& tape = state.tapes[static_cast<std::size_t>(s)];
    const Matrix part = policy.log_probs(batch.subspan(b0, b1 - b0), temperature, tape, mask);
    logp.block(static_cast<Index>(b0), 0, part.rows(), part.cols()) = part;
    const Matrix J = J_loss_logp.block(static_cast<Index>(b0), 0, part.rows(), part.cols());
    policy.backward_log_probs(tape, J, state.gradients[static_cast<std::size_t>(s)]);
  });
  gradient.setZero(policy.parameter_count());
  for (std::size_t s = 0; s < k; ++s) gradient += state.gradients[s];
  return logp;
}

}  // namespace lrft::examples::policy
