#pragma once
/// \file
/// Policy: what a model must provide to be sampled, scored and trained by GRPO; BatchPolicy:
/// the optional refinement for a policy that also samples and scores a whole batch in one call.

#include "lrft/core/rng.hpp"
#include "lrft/core/types.hpp"

#include <concepts>
#include <cstddef>
#include <span>
#include <vector>

namespace lrft::rl {

/// One sampled completion: token ids and the log-probability of each under the sampling policy.
struct Completion {
  core::TokenIds ids;  ///< The sampled ids, eos included if the policy emits one.
  std::vector<double>
      logp;  ///< logp[t] = log pi(ids[t] | prompt, ids[< t]) at the sampling temperature.
};

/// A trainable token policy (an autoregressive model, a table, libtorch behind an adapter).
///
/// Contract (what GRPO relies on):
///  - `P::Prompt` is the policy's own input type (observation + instruction, a token prefix, ...).
///  - `p.sample(prompt, temperature, rng, completion)` (const): draws one completion at
///    `temperature` > 0 using only `rng` for randomness, so a seed reproduces it. On exit
///    completion.ids and completion.logp have the same length (possibly 0) and every logp is the
///    log-probability under softmax(logits / temperature) of the current parameters, equal to
///    what log_probs() returns for those ids.
///  - `p.log_probs(prompt, ids, temperature, logp)` (const, teacher forcing): on entry
///    logp.size() == ids.size(); on exit logp[t] = log pi(ids[t] | prompt, ids[< t]) at
///    `temperature`. Must not change the policy.
///  - `p.backward(prompt, ids, temperature, J_loss_logp)`: J_loss_logp[t] = d loss / d logp[t]
///    for the log_probs() of the same arguments; adds d loss / d parameters to the policy's
///    gradient accumulator (so several completions can be accumulated before one step).
///  - `p.step()`: applies the accumulated gradient with the policy's optimizer and clears it.
///  - `p.snapshot()` (const): an independent frozen copy (the reference policy): later steps of
///    `p` do not change it.
template <class P>
concept Policy = requires(P& p, const P& cp, const typename P::Prompt& prompt, core::Rng& rng,
                          double temperature, core::TokenSpan ids, std::span<double> logp,
                          std::span<const double> J_loss_logp, Completion& completion) {
  typename P::Prompt;
  { cp.sample(prompt, temperature, rng, completion) } -> std::same_as<void>;
  { cp.log_probs(prompt, ids, temperature, logp) } -> std::same_as<void>;
  { p.backward(prompt, ids, temperature, J_loss_logp) } -> std::same_as<void>;
  { p.step() } -> std::same_as<void>;
  { cp.snapshot() } -> std::same_as<P>;
};

/// A Policy that also samples a batch of prompts and computes a batch's log-probabilities in
/// one call (a model with a KV cache that decodes many sequences together, a server that
/// takes lists). rl::grpo_step uses these calls when the policy models this concept, and the
/// per-completion calls of Policy otherwise.
///
/// The batch is `prompts.size()` prompts with `group` completions each: completion i
/// (0 <= i < N = prompts.size() * group) belongs to prompt `prompts[i / group]`. The results
/// are defined completion by completion, independently of how the policy batches them:
///  - `p.sample_batch(prompts, group, temperature, rngs, completions)` (const): on entry
///    group >= 1, rngs.size() == completions.size() == N. Completion i is drawn at
///    `temperature` using only `rngs[i]` for randomness: it is what
///    `p.sample(prompts[i / group], temperature, rngs[i], completions[i])` would draw from the
///    same generator state, up to the rounding of the batched arithmetic (a policy whose
///    batched arithmetic is exact gives the very same completions). On exit each completion
///    satisfies Policy's sample contract (ids and logp of equal length, logp at `temperature`,
///    equal to what log_probs() returns); the state of each rngs[i] is unspecified.
///  - `p.log_probs_batch(prompts, group, ids, temperature, logp)` (const, teacher forcing): on
///    entry ids.size() == logp.size() == N and logp[i].size() == ids[i].size() (possibly 0).
///    On exit logp[i] holds what `p.log_probs(prompts[i / group], ids[i], temperature,
///    logp[i])` returns, up to the rounding of the batched arithmetic. Must not change the
///    policy.
/// Both throw core::InvalidArgument when the sizes disagree.
template <class P>
concept BatchPolicy = Policy<P> &&
    requires(const P& cp, std::span<const typename P::Prompt> prompts, std::size_t group,
             double temperature, std::span<core::Rng> rngs, std::span<Completion> completions,
             std::span<const core::TokenIds> ids, std::span<const std::span<double>> logp) {
  { cp.sample_batch(prompts, group, temperature, rngs, completions) } -> std::same_as<void>;
  { cp.log_probs_batch(prompts, group, ids, temperature, logp) } -> std::same_as<void>;
};

}  // namespace lrft::rl
