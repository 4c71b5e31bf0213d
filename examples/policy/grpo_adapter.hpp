#pragma once
/// \file
/// GrpoPolicy: the example transformer, its AdamW optimizer and a gradient accumulator behind
/// the interface of lrft::rl::BatchPolicy (hence lrft::rl::Policy), so that lrft::rl::grpo_step
/// trains it unchanged.
///
/// Sampling and log-probs come one completion at a time (Policy) or as a whole batch
/// (BatchPolicy: the KV-cache sampler over `shards` data-parallel shards, and batched
/// teacher-forced passes in chunks of `batch` sequences over `shards` shards). A completion
/// draws only from the generator it is given, so the batched and the single calls draw the same
/// ids (the log-probs agree to the rounding of the batched products). backward() only records
/// (prompt, ids, J_loss_logp); step() runs all recorded completions as one batched
/// teacher-forced pass (the same chunks and shards) and one backward pass, which is exact
/// because the parameters do not change between backward() and step() and the gradient is
/// linear in J_loss_logp. When the last log_probs_batch() ran exactly the recorded completions
/// as one pass (what grpo_step does in each iteration), step() backpropagates through that
/// pass's activations instead of recomputing them (the same bits). Then it clips the gradient
/// by its global norm and takes one AdamW step.
/// With a fixed shard count (not 0) the results do not depend on the machine's core count.
///
/// Ids: action tokens are 0 .. action_vocab - 1 and eos is PolicyConfig::eos_id() (=
/// action_vocab); a reward scoring these completions must use the same eos id.
///
/// With Options::constraint (a FAST format constraint, format_mask.hpp) the policy is the
/// constrained one: it samples only valid chunks (each followed by eos within max_tokens), and
/// sampling, log_probs, log_probs_batch and the backward pass all use the masked, renormalized
/// softmax (masks recomputed along the given ids), so GRPO's ratios and gradients are those of
/// the constrained policy. Teacher-forced ids it could not have sampled throw InvalidArgument.

#include "policy/adamw.hpp"
#include "policy/data_parallel.hpp"
#include "policy/format_mask.hpp"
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

/// A TransformerPolicy with its optimizer, modelling lrft::rl::BatchPolicy.
///
/// Not thread-safe: the sampling and log-prob calls reuse mutable tapes and caches.
template <typename Scalar = float>
class GrpoPolicy {
 public:
  /// A dynamic column vector of Scalar.
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

  /// The policy's input (owning): the observation state and the instruction's word ids.
  struct Prompt {
    std::vector<Scalar> state;        ///< state_dim values.
    std::vector<std::int32_t> words;  ///< At most max_words word ids.
    /// A view for TransformerPolicy.
    [[nodiscard]] policy::Prompt<Scalar> view() const { return {state, words}; }
  };

  /// Optimizer and sampling settings.
  struct Options {
    AdamWOptions adamw = {};     ///< The optimizer.
    double max_grad_norm = 1.0;  ///< Global-norm clipping before each step (0: none).
    Index max_tokens = 0;        ///< Most sampled tokens (0: the policy's max_completion()).
    Index min_tokens = 0;        ///< eos is not sampled before this many tokens.
    Index backward_batch = 64;   ///< Sequences per batched pass in step() and log_probs_batch().
    int shards = 0;              ///< Data-parallel shards of the batched passes (0: one per core).
    /// Format-constrained sampling and log-probs (null: none, the policy as it is). Build it on
    /// the action tokenizer and the chunk shape with eos_id = PolicyConfig::eos_id():
    /// make_shared<const FormatConstraint>(tokenizer, {H, D}, {.eos_id = config.eos_id()}).
    FormatConstraintPtr constraint = nullptr;
  };

  /// Wraps `policy` with a fresh AdamW (weight decay on the weight matrices only).
  explicit GrpoPolicy(TransformerPolicy<Scalar> policy, Options options = {})
      : policy_(std::move(policy)),
        options_(options),
        optimizer_(policy_.parameter_count(), options.adamw, decay_mask<Scalar>(policy_.layout())) {
    if (options_.backward_batch < 1)
      throw core::InvalidArgument("GrpoPolicy: backward_batch must be >= 1");
    if (options_.max_grad_norm < 0)
      throw core::InvalidArgument("GrpoPolicy: max_grad_norm must be >= 0");
    if (options_.constraint) check_constraint(*options_.constraint, policy_.config(), max_tokens());
    mask_ = teacher_forced_mask<Scalar>(options_.constraint, max_tokens());
  }

  /// Draws one completion at `temperature` from the stream `rng` (see sampler.hpp; logp as
  /// rl::Policy requires).
  void sample(const Prompt& prompt, double temperature, core::Rng& rng,
              rl::Completion& completion) const {
    const policy::Prompt<Scalar> view = prompt.view();
    auto drawn = policy::sample(policy_, std::span(&view, 1), sampling_options(temperature),
                                std::span<core::Rng>(&rng, 1), &cache_);
    completion.ids = std::move(drawn[0].ids);
    completion.logp.assign(drawn[0].logp.begin(), drawn[0].logp.end());
  }

  /// Draws `group` completions of each prompt, completion i of prompts[i / group] from the stream
  /// rngs[i] (rl::BatchPolicy), with the KV cache over `shards` shards in parallel.
  void sample_batch(std::span<const Prompt> prompts, std::size_t group, double temperature,
                    std::span<core::Rng> rngs, std::span<rl::Completion> completions) const {
    const std::size_t n = batch_size(prompts.size(), group, "sample_batch");
    if (rngs.size() != n || completions.size() != n) {
      throw core::InvalidArgument("GrpoPolicy::sample_batch: " + std::to_string(n) +
                                  " completions need as many "
                                  "generators and outputs, got " +
                                  std::to_string(rngs.size()) + " and " +
                                  std::to_string(completions.size()));
    }
    if (n == 0) return;
    std::vector<policy::Prompt<Scalar>> views;
    views.reserve(n);
    for (std::size_t i = 0; i < n; ++i) views.push_back(prompts[i / group].view());
    auto drawn =
        policy::sample_parallel(policy_, std::span<const policy::Prompt<Scalar>>(views),
                                sampling_options(temperature), rngs, caches_, options_.shards);
    for (std::size_t i = 0; i < n; ++i) {
      completions[i].ids = std::move(drawn[i].ids);
      completions[i].logp.assign(drawn[i].logp.begin(), drawn[i].logp.end());
    }
  }

  /// Teacher-forced log-probabilities of `ids` at `temperature` into `logp` (same size).
  void log_probs(const Prompt& prompt, core::TokenSpan ids, double temperature,
                 std::span<double> logp) const {
    if (logp.size() != ids.size()) {
      throw core::InvalidArgument("GrpoPolicy::log_probs: " + std::to_string(logp.size()) +
                                  " outputs for " + std::to_string(ids.size()) + " ids");
    }
    if (ids.empty()) return;
    const Sequence<Scalar> seq{prompt.view(), ids, {}};
    const auto values =
        policy_.log_probs(std::span(&seq, 1), static_cast<Scalar>(temperature), tape_, mask_);
    for (std::size_t t = 0; t < ids.size(); ++t)
      logp[t] = static_cast<double>(values(0, static_cast<Index>(t)));
  }

  /// Teacher-forced log-probabilities of the completions ids[i] of prompts[i / group] at
  /// `temperature` into logp[i] (rl::BatchPolicy): batched passes of `backward_batch` sequences
  /// over `shards` shards; empty completions are skipped.
  void log_probs_batch(std::span<const Prompt> prompts, std::size_t group,
                       std::span<const core::TokenIds> ids, double temperature,
                       std::span<const std::span<double>> logp) const {
    const std::size_t n = batch_size(prompts.size(), group, "log_probs_batch");
    if (ids.size() != n || logp.size() != n) {
      throw core::InvalidArgument("GrpoPolicy::log_probs_batch: " + std::to_string(n) +
                                  " completions need as "
                                  "many id lists and outputs, got " +
                                  std::to_string(ids.size()) + " and " +
                                  std::to_string(logp.size()));
    }
    std::vector<std::size_t> rows;
    for (std::size_t i = 0; i < n; ++i) {
      if (logp[i].size() != ids[i].size()) {
        throw core::InvalidArgument("GrpoPolicy::log_probs_batch: completion " + std::to_string(i) +
                                    ": " + std::to_string(logp[i].size()) + " outputs for " +
                                    std::to_string(ids[i].size()) + " ids");
      }
      if (!ids[i].empty()) rows.push_back(i);
    }
    const auto chunk = static_cast<std::size_t>(options_.backward_batch);
    retained_.valid = false;
    std::vector<Sequence<Scalar>> batch;
    for (std::size_t begin = 0; begin < rows.size(); begin += chunk) {
      const std::size_t end = std::min(rows.size(), begin + chunk);
      batch.clear();
      for (std::size_t r = begin; r < end; ++r)
        batch.push_back({prompts[rows[r] / group].view(), ids[rows[r]], {}});
      const auto values =
          data_parallel_log_probs<Scalar>(policy_, batch, static_cast<Scalar>(temperature),
                                          forward_shards_, options_.shards, mask_);
      for (std::size_t r = begin; r < end; ++r) {
        const std::span<double> out = logp[rows[r]];
        for (std::size_t t = 0; t < out.size(); ++t) {
          out[t] =
              static_cast<double>(values(static_cast<Index>(r - begin), static_cast<Index>(t)));
        }
      }
    }
    if (!rows.empty() && rows.size() <= chunk) {  // one pass: its tapes can serve step()
      retained_.sequences.clear();
      for (const std::size_t r : rows)
        retained_.sequences.push_back({prompts[r / group], ids[r], {}, temperature});
      retained_.valid = true;
    }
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
    retained_.valid = false;
    gradient_.setZero();
    has_gradient_ = false;
  }

  /// An independent copy (the frozen reference of GRPO).
  [[nodiscard]] GrpoPolicy snapshot() const {
    GrpoPolicy copy(*this);
    copy.pending_.clear();
    copy.gradient_.setZero();
    copy.has_gradient_ = false;
    copy.retained_ = {};
    return copy;
  }

  /// The wrapped transformer.
  [[nodiscard]] TransformerPolicy<Scalar>& model() noexcept {
    retained_.valid = false;  // the caller may change the parameters
    return policy_;
  }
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

  // The sampler's settings at `temperature`.
  [[nodiscard]] SamplingOptions<Scalar> sampling_options(double temperature) const {
    SamplingOptions<Scalar> options;
    options.temperature = temperature;
    options.max_tokens = options_.max_tokens;
    options.min_tokens = options_.min_tokens;
    options.constraint = options_.constraint;
    return options;
  }

  // The sampler's token limit (eos included).
  [[nodiscard]] Index max_tokens() const noexcept {
    return options_.max_tokens == 0 ? policy_.config().max_completion() : options_.max_tokens;
  }

  // prompts * group, refusing group 0.
  static std::size_t batch_size(std::size_t prompts, std::size_t group, const char* what) {
    if (group < 1)
      throw core::InvalidArgument(std::string("GrpoPolicy::") + what +
                                  ": group must be at least 1");
    return prompts * group;
  }

  // Batched backward over the recorded completions, added to gradient_.
  void flush() {
    if (pending_.empty()) return;
    if (gradient_.size() != policy_.parameter_count()) gradient_.setZero(policy_.parameter_count());
    const auto chunk = static_cast<std::size_t>(options_.backward_batch);
    if (forward_retained()) {
      // The last log_probs_batch ran exactly these sequences as one pass with these parameters:
      // backpropagate through its tapes (the same bits as recomputing them).
      Index longest = 0;
      for (const Pending& p : pending_)
        longest = std::max(longest, static_cast<Index>(p.ids.size()));
      typename TransformerPolicy<Scalar>::Matrix J =
          TransformerPolicy<Scalar>::Matrix::Zero(static_cast<Index>(pending_.size()), longest);
      for (std::size_t i = 0; i < pending_.size(); ++i) {
        for (std::size_t t = 0; t < pending_[i].J.size(); ++t) {
          J(static_cast<Index>(i), static_cast<Index>(t)) = static_cast<Scalar>(pending_[i].J[t]);
        }
      }
      data_parallel_backward_log_probs<Scalar>(policy_, forward_shards_, J, chunk_gradient_);
      gradient_ += chunk_gradient_;
      pending_.clear();
      retained_.valid = false;
      has_gradient_ = true;
      return;
    }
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
          J(static_cast<Index>(i - begin), static_cast<Index>(t)) =
              static_cast<Scalar>(pending_[i].J[t]);
        }
      }
      (void)data_parallel_log_prob_backward<Scalar>(policy_, batch, tau, J, chunk_gradient_,
                                                    shards_, options_.shards, mask_);
      gradient_ += chunk_gradient_;
    }
    pending_.clear();
    retained_.valid = false;
    has_gradient_ = true;
  }

  // Whether the tapes of the last log_probs_batch hold the forward pass of exactly the recorded
  // completions, in order, at their temperature, with the current parameters.
  [[nodiscard]] bool forward_retained() const {
    if (!retained_.valid || retained_.sequences.size() != pending_.size()) return false;
    for (std::size_t i = 0; i < pending_.size(); ++i) {
      const Pending& a = pending_[i];
      const Pending& b = retained_.sequences[i];
      if (a.temperature != b.temperature || a.ids != b.ids || a.prompt.state != b.prompt.state ||
          a.prompt.words != b.prompt.words) {
        return false;
      }
    }
    return true;
  }

  TransformerPolicy<Scalar> policy_;
  Options options_;
  LogitsMask<Scalar> mask_;  // the constraint's teacher-forced mask (empty without one)
  AdamW<Scalar> optimizer_;
  std::vector<Pending> pending_;
  Vector gradient_;
  Vector chunk_gradient_;
  bool has_gradient_ = false;
  double last_grad_norm_ = 0.0;
  mutable Tape<Scalar> tape_;
  ShardedTape<Scalar> shards_;
  mutable ShardedTape<Scalar> forward_shards_;
  // What the tapes of forward_shards_ hold (valid until the parameters change).
  struct Retained {
    bool valid = false;
    std::vector<Pending> sequences;
  };
  mutable Retained retained_;
  mutable KvCache<Scalar> cache_;
  mutable std::vector<KvCache<Scalar>> caches_;
};

static_assert(rl::BatchPolicy<GrpoPolicy<float>>, "GrpoPolicy must model lrft::rl::BatchPolicy");

}  // namespace lrft::examples::policy
