#pragma once
/// \file
/// GrpoPolicy: the example transformer, its AdamW optimizer and a gradient accumulator behind
/// the interface of lrft::rl::Policy, so that lrft::rl::grpo_step trains it unchanged.
///
/// The concept hands over one completion at a time. backward() only records (prompt, ids,
/// J_loss_logp); step() runs all recorded completions as one batched teacher-forced pass
/// (in chunks of `backward_batch` sequences, split into data-parallel shards) and one backward
/// pass, which is exact because the
/// parameters do not change between backward() and step() and the gradient is linear in
/// J_loss_logp. Then it clips the gradient by its global norm and takes one AdamW step.
///
/// Ids: action tokens are 0 .. action_vocab - 1 and eos is PolicyConfig::eos_id() (=
/// action_vocab); a reward scoring these completions must use the same eos id.

#include "policy/adamw.hpp"
#include "policy/data_parallel.hpp"
#include "policy/sampler.hpp"
#include "policy/transformer.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>
#include <lrft/rl/concepts/policy.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace lrft::examples::policy {

/// A TransformerPolicy with its optimizer, modelling lrft::rl::Policy.
///
/// Not thread-safe: sample() and log_probs() reuse one mutable tape.
template <typename Scalar = float>
class GrpoPolicy {
 public:
  /// A dynamic column vector of Scalar.
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

  /// The policy's input (owning): the observation state and the instruction's word ids.
  struct Prompt {
    std::vector<Scalar> state;          ///< state_dim values.
    std::vector<std::int32_t> words;    ///< At most max_words word ids.
    /// A view for TransformerPolicy.
    [[nodiscard]] policy::Prompt<Scalar> view() const { return {state, words}; }
  };

  /// Optimizer and sampling settings.
  struct Options {
    AdamWOptions adamw = {};        ///< The optimizer.
    double max_grad_norm = 1.0;     ///< Global-norm clipping before each step (0: none).
    Index max_tokens = 0;           ///< Most sampled tokens (0: the policy's max_completion()).
    Index min_tokens = 0;           ///< eos is not sampled before this many tokens.
    Index backward_batch = 64;      ///< Sequences per batched pass in step().
    int shards = 0;                 ///< Data-parallel shards of that pass (0: one per core).
  };

  /// Wraps `policy` with a fresh AdamW (weight decay on the weight matrices only).
  explicit GrpoPolicy(TransformerPolicy<Scalar> policy, Options options = {})
      : policy_(std::move(policy)),
        options_(options),
        optimizer_(policy_.parameter_count(), options.adamw, decay_mask<Scalar>(policy_.layout())) {
    if (options_.backward_batch < 1) throw core::InvalidArgument("GrpoPolicy: backward_batch must be >= 1");
    if (options_.max_grad_norm < 0) throw core::InvalidArgument("GrpoPolicy: max_grad_norm must be >= 0");
  }

  /// Draws one completion at `temperature` (see sampler.hpp; logp as rl::Policy requires).
  void sample(const Prompt& prompt, double temperature, core::Rng& rng, rl::Completion& completion) const {
    SamplingOptions<Scalar> options;
    options.temperature = temperature;
    options.max_tokens = options_.max_tokens;
    options.min_tokens = options_.min_tokens;
    const policy::Prompt<Scalar> view = prompt.view();
    auto drawn = policy::sample(policy_, std::span(&view, 1), options, rng, &cache_);
    completion.ids = std::move(drawn[0].ids);
    completion.logp.assign(drawn[0].logp.begin(), drawn[0].logp.end());
  }

  /// Teacher-forced log-probabilities of `ids` at `temperature` into `logp` (same size).
  void log_probs(const Prompt& prompt, core::TokenSpan ids, double temperature, std::span<double> logp) const {
    if (logp.size() != ids.size()) {
      throw core::InvalidArgument("GrpoPolicy::log_probs: " + std::to_string(logp.size()) +
                                  " outputs for " + std::to_string(ids.size()) + " ids");
    }
    if (ids.empty()) return;
    const Sequence<Scalar> seq{prompt.view(), ids, {}};
    const auto values = policy_.log_probs(std::span(&seq, 1), static_cast<Scalar>(temperature), tape_);
    for (std::size_t t = 0; t < ids.size(); ++t) logp[t] = static_cast<double>(values(0, static_cast<Index>(t)));
  }

  /// Records d loss / d logp of one completion; step() backpropagates all recorded ones.
  void backward(const Prompt& prompt, core::TokenSpan ids, double temperature,
                std::span<const double> J_loss_logp) {
    if (J_loss_logp.size() != ids.size()) {
      throw core::InvalidArgument("GrpoPolicy::backward: " + std::to_string(J_loss_logp.size()) +
                                  " gradients for " + std::to_string(ids.size()) + " ids");
    }
    if (ids.empty()) return;
    if (!pending_.empty() && pending_.front().temperature != temperature) flush();
    pending_.push_back({prompt, core::TokenIds(ids.begin(), ids.end()),
                        std::vector<double>(J_loss_logp.begin(), J_loss_logp.end()), temperature});
  }

  /// Backpropagates what backward() recorded, clips, takes one AdamW step and clears the
  /// accumulator. Does nothing when nothing was recorded.
  void step() {
    flush();
    if (!has_gradient_) return;
    last_grad_norm_ = options_.max_grad_norm > 0
                          ? clip_grad_norm<Scalar>(gradient_, options_.max_grad_norm)
                          : std::sqrt(gradient_.template cast<double>().squaredNorm());
    optimizer_.step(policy_.parameters(), gradient_);
    gradient_.setZero();
    has_gradient_ = false;
  }

  /// An independent copy (the frozen reference of GRPO).
  [[nodiscard]] GrpoPolicy snapshot() const {
    GrpoPolicy copy(*this);
    copy.pending_.clear();
    copy.gradient_.setZero();
    copy.has_gradient_ = false;
    return copy;
  }

  /// The wrapped transformer.
  [[nodiscard]] TransformerPolicy<Scalar>& model() noexcept { return policy_; }
  /// The wrapped transformer.
  [[nodiscard]] const TransformerPolicy<Scalar>& model() const noexcept { return policy_; }
  /// The optimizer.
  [[nodiscard]] AdamW<Scalar>& optimizer() noexcept { return optimizer_; }
  /// The optimizer.
  [[nodiscard]] const AdamW<Scalar>& optimizer() const noexcept { return optimizer_; }
  /// The gradient norm before clipping at the last step().
  [[nodiscard]] double last_grad_norm() const noexcept { return last_grad_norm_; }

 private:
  struct Pending {
    Prompt prompt;
    core::TokenIds ids;
    std::vector<double> J;
    double temperature = 1.0;
  };

  // Batched backward over the recorded completions, added to gradient_.
  void flush() {
    if (pending_.empty()) return;
    if (gradient_.size() != policy_.parameter_count()) gradient_.setZero(policy_.parameter_count());
    const auto chunk = static_cast<std::size_t>(options_.backward_batch);
    for (std::size_t begin = 0; begin < pending_.size(); begin += chunk) {
      const std::size_t end = std::min(pending_.size(), begin + chunk);
      std::vector<Sequence<Scalar>> batch;
      Index longest = 0;
      for (std::size_t i = begin; i < end; ++i) {
        batch.push_back({pending_[i].prompt.view(), pending_[i].ids, {}});
        longest = std::max(longest, static_cast<Index>(pending_[i].ids.size()));
      }
      const auto tau = static_cast<Scalar>(pending_[begin].temperature);
      typename TransformerPolicy<Scalar>::Matrix J =
          TransformerPolicy<Scalar>::Matrix::Zero(static_cast<Index>(end - begin), longest);
      for (std::size_t i = begin; i < end; ++i) {
        for (std::size_t t = 0; t < pending_[i].J.size(); ++t) {
          J(static_cast<Index>(i - begin), static_cast<Index>(t)) = static_cast<Scalar>(pending_[i].J[t]);
        }
      }
      (void)data_parallel_log_prob_backward<Scalar>(policy_, batch, tau, J, chunk_gradient_, shards_,
                                                    options_.shards);
      gradient_ += chunk_gradient_;
    }
    pending_.clear();
    has_gradient_ = true;
  }

  TransformerPolicy<Scalar> policy_;
  Options options_;
  AdamW<Scalar> optimizer_;
  std::vector<Pending> pending_;
  Vector gradient_;
  Vector chunk_gradient_;
  bool has_gradient_ = false;
  double last_grad_norm_ = 0.0;
  mutable Tape<Scalar> tape_;
  ShardedTape<Scalar> shards_;
  mutable KvCache<Scalar> cache_;
};

static_assert(rl::Policy<GrpoPolicy<float>>, "GrpoPolicy must model lrft::rl::Policy");

}  // namespace lrft::examples::policy
