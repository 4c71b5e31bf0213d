#pragma once
/// \file
/// Policy: what a model must provide to be sampled, scored and trained by GRPO.

#include "lrft/core/rng.hpp"
#include "lrft/core/types.hpp"

#include <concepts>
#include <span>
#include <vector>

namespace lrft::rl {

/// One sampled completion: token ids and the log-probability of each under the sampling policy.
struct Completion {
  core::TokenIds ids;        ///< The sampled ids, eos included if the policy emits one.
  std::vector<double> logp;  ///< logp[t] = log pi(ids[t] | prompt, ids[< t]) at the sampling temperature.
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
concept Policy = requires(P& p, const P& cp, const typename P::Prompt& prompt, core::Rng& rng, double temperature,
                          core::TokenSpan ids, std::span<double> logp, std::span<const double> J_loss_logp,
                          Completion& completion) {
  typename P::Prompt;
  { cp.sample(prompt, temperature, rng, completion) } -> std::same_as<void>;
  { cp.log_probs(prompt, ids, temperature, logp) } -> std::same_as<void>;
  { p.backward(prompt, ids, temperature, J_loss_logp) } -> std::same_as<void>;
  { p.step() } -> std::same_as<void>;
  { cp.snapshot() } -> std::same_as<P>;
};

}  // namespace lrft::rl
