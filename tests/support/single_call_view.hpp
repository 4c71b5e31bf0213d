#pragma once
// Test support: a batch policy seen as a plain rl::Policy, so that grpo_step takes its
// per-completion path through a policy that also has the batched one.

#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>
#include <lrft/rl/concepts/policy.hpp>

#include <span>
#include <utility>

namespace lrft::testing_support {

/// Forwards the rl::Policy calls (one completion at a time) to `Inner` and hides its batch
/// calls: a model of rl::Policy that is not an rl::BatchPolicy. snapshot() wraps the inner
/// policy's snapshot, which must be an `Inner` again.
template <class Inner>
class SingleCallView {
 public:
  using Prompt = typename Inner::Prompt;
  explicit SingleCallView(Inner inner) : inner_(std::move(inner)) {}
  void sample(const Prompt& p, double t, core::Rng& rng, rl::Completion& out) const {
    inner_.sample(p, t, rng, out);
  }
  void log_probs(const Prompt& p, core::TokenSpan ids, double t, std::span<double> logp) const {
    inner_.log_probs(p, ids, t, logp);
  }
  void backward(const Prompt& p, core::TokenSpan ids, double t, std::span<const double> J) {
    inner_.backward(p, ids, t, J);
  }
  void step() { inner_.step(); }
  [[nodiscard]] SingleCallView snapshot() const { return SingleCallView(inner_.snapshot()); }
  [[nodiscard]] const Inner& inner() const { return inner_; }

 private:
  Inner inner_;
};

}  // namespace lrft::testing_support
