#pragma once
/// \file
/// The example policy under a FAST format constraint (lrft::tokenizer::FormatConstraint): the
/// policy's output ids are the action tokens 0 .. action_vocab - 1 and eos = action_vocab, so the
/// constraint it takes is built on action ids (the identity map) with eos_id = eos_id():
///
///     auto constraint = std::make_shared<const lrft::tokenizer::FormatConstraint>(
///         tokenizer, lrft::core::ChunkShape{H, D},
///         lrft::tokenizer::FormatConstraintOptions{.eos_id = config.eos_id()});
///
/// Under the constraint every completion is a valid H x D chunk followed by eos within the
/// sampler's max_tokens; its log-probabilities are those of the masked, renormalized softmax,
/// in sampling and in teacher forcing alike (log_probs and its backward pass see the same masks,
/// recomputed along the given ids), so that GRPO's ratios and gradients are the constrained
/// policy's.

#include "policy/config.hpp"
#include "policy/transformer.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/types.hpp>
#include <lrft/tokenizer/format_constraint.hpp>

#include <Eigen/Core>

#include <memory>
#include <optional>
#include <span>
#include <string>

namespace lrft::examples::policy {

/// A shared, immutable format constraint (null: none).
using FormatConstraintPtr = std::shared_ptr<const tokenizer::FormatConstraint>;

/// Throws InvalidArgument unless `constraint` fits the policy's ids: the identity map, the
/// action vocabulary of `config` and eos_id() as its end of sequence, and room for a valid
/// chunk and the eos within `max_tokens`.
inline void check_constraint(const tokenizer::FormatConstraint& constraint,
                             const PolicyConfig& config, Index max_tokens) {
  if (constraint.lm_map().kind() != tokenizer::LmMap::Kind::identity ||
      static_cast<Index>(constraint.action_vocab_size()) != config.action_vocab ||
      constraint.eos_id() !=
          std::optional<core::TokenId>(static_cast<core::TokenId>(config.eos_id()))) {
    throw core::InvalidArgument(
        "format constraint: the policy emits action ids 0.." +
        std::to_string(config.action_vocab - 1) + " and eos " + std::to_string(config.eos_id()) +
        "; build the constraint on a tokenizer of " + std::to_string(config.action_vocab) +
        " tokens, the identity map and eos_id " + std::to_string(config.eos_id()));
  }
  (void)constraint.start(max_tokens);  // throws when max_tokens is too small
}

/// The teacher-forced mask of `constraint` for completions of at most `max_tokens` ids: at
/// position j of a completion, the ids the sampler could draw after its first j ids. Throws
/// InvalidArgument naming the completion and position of an id the constraint does not allow
/// (the completion could not have been sampled under it).
template <typename Scalar>
LogitsMask<Scalar> teacher_forced_mask(FormatConstraintPtr constraint, Index max_tokens) {
  if (!constraint) return {};
  return [constraint = std::move(constraint), max_tokens](
             std::span<const Sequence<Scalar>> batch,
             Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>& logits, Index outputs) {
    for (std::size_t b = 0; b < batch.size(); ++b) {
      tokenizer::FormatState state = constraint->start(max_tokens);
      const core::TokenSpan ids = batch[b].completion;
      for (std::size_t j = 0; j < ids.size(); ++j) {
        const Index column = static_cast<Index>(b) * outputs + static_cast<Index>(j);
        constraint->mask_logits(state, std::span<Scalar>(logits.col(column).data(),
                                                         static_cast<std::size_t>(logits.rows())));
        if (auto r = constraint->advance(state, ids[j]); !r) {
          throw core::InvalidArgument("format constraint: completion " + std::to_string(b) +
                                      ", token " + std::to_string(j) + " (id " +
                                      std::to_string(ids[j]) +
                                      ") is not allowed: " + r.error().message);
        }
      }
    }
  };
}

}  // namespace lrft::examples::policy
