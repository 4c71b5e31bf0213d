// Types that must and must not model lrft::rl::Policy.
#include <lrft/rl/concepts/policy.hpp>

#include <span>

namespace {

using lrft::core::Rng;
using lrft::core::TokenSpan;
using lrft::rl::Completion;

struct GoodPolicy {
  struct Prompt {};
  void sample(const Prompt&, double, Rng&, Completion&) const {}
  void log_probs(const Prompt&, TokenSpan, double, std::span<double>) const {}
  void backward(const Prompt&, TokenSpan, double, std::span<const double>) {}
  void step() {}
  [[nodiscard]] GoodPolicy snapshot() const { return *this; }
};

struct NoPromptType {
  void sample(const int&, double, Rng&, Completion&) const {}
  void log_probs(const int&, TokenSpan, double, std::span<double>) const {}
  void backward(const int&, TokenSpan, double, std::span<const double>) {}
  void step() {}
  [[nodiscard]] NoPromptType snapshot() const { return *this; }
};

struct NoStep {
  struct Prompt {};
  void sample(const Prompt&, double, Rng&, Completion&) const {}
  void log_probs(const Prompt&, TokenSpan, double, std::span<double>) const {}
  void backward(const Prompt&, TokenSpan, double, std::span<const double>) {}
  [[nodiscard]] NoStep snapshot() const { return *this; }
};

struct MutatingSample {  // sample must be callable on a const policy
  struct Prompt {};
  void sample(const Prompt&, double, Rng&, Completion&) {}
  void log_probs(const Prompt&, TokenSpan, double, std::span<double>) const {}
  void backward(const Prompt&, TokenSpan, double, std::span<const double>) {}
  void step() {}
  [[nodiscard]] MutatingSample snapshot() const { return *this; }
};

struct SnapshotOfAnotherType {
  struct Prompt {};
  void sample(const Prompt&, double, Rng&, Completion&) const {}
  void log_probs(const Prompt&, TokenSpan, double, std::span<double>) const {}
  void backward(const Prompt&, TokenSpan, double, std::span<const double>) {}
  void step() {}
  [[nodiscard]] GoodPolicy snapshot() const { return {}; }
};

static_assert(lrft::rl::Policy<GoodPolicy>);
static_assert(!lrft::rl::Policy<NoPromptType>);
static_assert(!lrft::rl::Policy<NoStep>);
static_assert(!lrft::rl::Policy<MutatingSample>);
static_assert(!lrft::rl::Policy<SnapshotOfAnotherType>);
static_assert(!lrft::rl::Policy<int>);

}  // namespace
