// Types that must and must not model lrft::rl::BatchPolicy (the batched refinement of Policy).
#include <lrft/rl/concepts/policy.hpp>

#include <cstddef>
#include <span>

namespace {

using lrft::core::Rng;
using lrft::core::TokenIds;
using lrft::core::TokenSpan;
using lrft::rl::Completion;

// The per-completion calls every Policy has (members of a base count for the concepts).
template <class Self>
struct PolicyMembers {
  struct Prompt {};
  void sample(const Prompt&, double, Rng&, Completion&) const {}
  void log_probs(const Prompt&, TokenSpan, double, std::span<double>) const {}
  void backward(const Prompt&, TokenSpan, double, std::span<const double>) {}
  void step() {}
  [[nodiscard]] Self snapshot() const { return static_cast<const Self&>(*this); }
};

struct GoodBatchPolicy : PolicyMembers<GoodBatchPolicy> {
  void sample_batch(std::span<const Prompt>, std::size_t, double, std::span<Rng>,
                    std::span<Completion>) const {}
  void log_probs_batch(std::span<const Prompt>, std::size_t, std::span<const TokenIds>, double,
                       std::span<const std::span<double>>) const {}
};

// A Policy without the batched calls.
struct PlainPolicy : PolicyMembers<PlainPolicy> {};

struct OnlyBatchSampling : PolicyMembers<OnlyBatchSampling> {
  void sample_batch(std::span<const Prompt>, std::size_t, double, std::span<Rng>,
                    std::span<Completion>) const {}
};

// log_probs_batch must be callable on a const policy.
struct MutatingBatchLogProbs : PolicyMembers<MutatingBatchLogProbs> {
  void sample_batch(std::span<const Prompt>, std::size_t, double, std::span<Rng>,
                    std::span<Completion>) const {}
  void log_probs_batch(std::span<const Prompt>, std::size_t, std::span<const TokenIds>, double,
                       std::span<const std::span<double>>) {}
};

// One generator for the whole batch cannot give each completion its own stream.
struct OneSharedRng : PolicyMembers<OneSharedRng> {
  void sample_batch(std::span<const Prompt>, std::size_t, double, Rng&,
                    std::span<Completion>) const {}
  void log_probs_batch(std::span<const Prompt>, std::size_t, std::span<const TokenIds>, double,
                       std::span<const std::span<double>>) const {}
};

// The batched calls alone do not make a Policy.
struct BatchWithoutStep {
  struct Prompt {};
  void sample(const Prompt&, double, Rng&, Completion&) const {}
  void log_probs(const Prompt&, TokenSpan, double, std::span<double>) const {}
  void backward(const Prompt&, TokenSpan, double, std::span<const double>) {}
  [[nodiscard]] BatchWithoutStep snapshot() const { return *this; }
  void sample_batch(std::span<const Prompt>, std::size_t, double, std::span<Rng>,
                    std::span<Completion>) const {}
  void log_probs_batch(std::span<const Prompt>, std::size_t, std::span<const TokenIds>, double,
                       std::span<const std::span<double>>) const {}
};

static_assert(lrft::rl::BatchPolicy<GoodBatchPolicy>);
static_assert(lrft::rl::Policy<GoodBatchPolicy>, "a BatchPolicy is a Policy");
static_assert(lrft::rl::Policy<PlainPolicy> && !lrft::rl::BatchPolicy<PlainPolicy>);
static_assert(!lrft::rl::BatchPolicy<OnlyBatchSampling>);
static_assert(!lrft::rl::BatchPolicy<MutatingBatchLogProbs>);
static_assert(!lrft::rl::BatchPolicy<OneSharedRng>);
static_assert(!lrft::rl::BatchPolicy<BatchWithoutStep>);
static_assert(!lrft::rl::BatchPolicy<int>);

}  // namespace
