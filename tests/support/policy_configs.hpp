#pragma once
// Test support: shapes of the example policy small enough for finite differences and exact
// comparisons between code paths, for the tests of examples/policy.

#include "policy/config.hpp"

#include <lrft/core/types.hpp>

namespace lrft::testing_support {

/// One block of width 16 (2 heads, d_ff 32), one state token of 2, 2 word slots over 4 words:
/// the GRPO adapter's policy (7 action tokens, context 8) and the format mask's (its tokenizer's
/// vocabulary, context 24).
inline examples::policy::PolicyConfig one_block_policy_config(core::Index action_vocab = 7,
                                                              core::Index context = 8) {
  return {.action_vocab = action_vocab,
          .word_vocab = 4,
          .state_dim = 2,
          .state_tokens = 1,
          .max_words = 2,
          .context = context,
          .d_model = 16,
          .layers = 1,
          .heads = 2,
          .d_ff = 32};
}

/// Two blocks of width 8 (2 heads, d_ff 12), 2 state tokens of 3, 3 word slots over 5 words,
/// 7 action tokens, context 11: the policy's own tests (finite differences over every tensor,
/// sampling, checkpoints).
inline examples::policy::PolicyConfig tiny_policy_config() {
  return {.action_vocab = 7,
          .word_vocab = 5,
          .state_dim = 3,
          .state_tokens = 2,
          .max_words = 3,
          .context = 11,
          .d_model = 8,
          .layers = 2,
          .heads = 2,
          .d_ff = 12};
}

/// Two blocks of width 16 (2 heads, d_ff 24), one state token of 3, 2 word slots over 5 words,
/// 9 action tokens, context 12: the batched sampling and log-probs against the single calls.
inline examples::policy::PolicyConfig batch_policy_config() {
  return {.action_vocab = 9,
          .word_vocab = 5,
          .state_dim = 3,
          .state_tokens = 1,
          .max_words = 2,
          .context = 12,
          .d_model = 16,
          .layers = 2,
          .heads = 2,
          .d_ff = 24};
}

}  // namespace lrft::testing_support
