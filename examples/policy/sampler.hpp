#pragma once
/// \file
/// Sampling completions from a TransformerPolicy with a KV cache: the prompt (state prefix,
/// words, BOS) runs once as one batched pass, then each new token of every unfinished sequence
/// runs through the blocks together (one d x B product per layer), attending over the cached
/// keys and values of its sequence.
///
/// Log-probabilities: each returned logp is log softmax(z / temperature)[id] of the policy's
/// *unconstrained* logits z at the sampling temperature (1 when greedy), the quantity
/// TransformerPolicy::log_probs recomputes by teacher forcing and the one TRL's GRPOTrainer
/// uses (it scales logits by the sampling temperature). Constraints (min_tokens, a logits
/// processor) change which token is drawn, not the reported logp. A format constraint
/// (SamplingOptions::constraint, see format_mask.hpp) is part of the policy instead: the logits it
/// forbids are -infinity before everything else, and logp is that of the masked, renormalized
/// softmax, which log_probs recomputes when given the same constraint.

#include "policy/format_mask.hpp"
#include "policy/transformer.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <span>
#include <string>
#include <vector>

namespace lrft::examples::policy {

/// How to sample.
template <typename Scalar>
struct SamplingOptions {
  double temperature = 1.0;  ///< Softmax temperature; 0 means greedy (argmax, first on ties).
  Index max_tokens = 0;      ///< Most tokens per completion, eos included (0: max_completion()).
  Index min_tokens = 0;      ///< eos is not drawn before this many tokens.
  /// Optional hook run on each step's logits before drawing: (sequence index, tokens drawn so
  /// far, logits over output_vocab) -> logits edited in place; set an entry to -infinity to
  /// forbid a token. It must leave at least one token allowed.
  std::function<void(Index, core::TokenSpan, std::span<Scalar>)> logits_processor = {};
  /// Optional format constraint (format_mask.hpp): each sequence keeps its own FormatState, only
  /// ids that keep a valid chunk (and its eos) reachable within max_tokens are drawn, and logp is
  /// that of the masked distribution. Must be built for the policy's ids (check_constraint).
  FormatConstraintPtr constraint = nullptr;
};

/// One sampled completion.
template <typename Scalar>
struct Completion {
  core::TokenIds ids;        ///< The drawn ids, ending with eos when `ended`.
  std::vector<Scalar> logp;  ///< Per-token log-probability (see the file comment).
  bool ended = false;        ///< Whether the completion ended with eos (else it hit max_tokens).
};

/// Keys and values of every cached position: per block, d x (B * context), column
/// b * context + t for sequence b at position t.
template <typename Scalar>
struct KvCache {
  /// A dynamic matrix of Scalar.
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  std::vector<Matrix> keys;    ///< One matrix per block.
  std::vector<Matrix> values;  ///< One matrix per block.
  Tape<Scalar> tape;           ///< The prompt's pass.
};

namespace detail {

// Samples prompts[i] with the generator streams[i], reporting it to the logits processor as
// sequence first + i.
template <typename Scalar>
std::vector<Completion<Scalar>> sample_shard(const TransformerPolicy<Scalar>& policy,
                                             std::span<const Prompt<Scalar>> prompts,
                                             const SamplingOptions<Scalar>& options,
                                             std::span<core::Rng> streams, Index first,
                                             KvCache<Scalar>& kv) {
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  const PolicyConfig& config = policy.config();
  const ParameterLayout& layout = policy.layout();
  if (!(options.temperature >= 0.0) || !std::isfinite(options.temperature)) {
    throw core::InvalidArgument("sample: temperature must be finite and >= 0");
  }
  const Index max_tokens = options.max_tokens == 0 ? config.max_completion() : options.max_tokens;
  if (max_tokens < 1 || max_tokens > config.max_completion()) {
    throw core::InvalidArgument("sample: max_tokens " + std::to_string(options.max_tokens) +
                                " outside [1, " + std::to_string(config.max_completion()) + "]");
  }
  if (options.min_tokens < 0 || options.min_tokens > max_tokens) {
    throw core::InvalidArgument("sample: min_tokens " + std::to_string(options.min_tokens) +
                                " outside [0, max_tokens]");
  }
  if (streams.size() != prompts.size()) {
    throw core::InvalidArgument("sample: " + std::to_string(streams.size()) + " generators for " +
                                std::to_string(prompts.size()) + " prompts");
  }
  if (prompts.empty()) return {};

  // The prompt pass: teacher forcing with a one-token dummy completion reads positions 0..P.
  const core::TokenId eos = static_cast<core::TokenId>(config.eos_id());
  const Index bsz = static_cast<Index>(prompts.size());
  std::vector<Sequence<Scalar>> batch;
  batch.reserve(prompts.size());
  for (const Prompt<Scalar>& p : prompts) batch.push_back({p, core::TokenSpan(&eos, 1), {}});
  const Matrix first_logits = policy.forward(batch, kv.tape);
  const Index d = config.d_model;
  const Index ctx = config.context;
  const Index p_len = config.prefix_length() + 1;
  kv.keys.resize(layout.blocks.size());
  kv.values.resize(layout.blocks.size());
  for (std::size_t l = 0; l < layout.blocks.size(); ++l) {
    kv.keys[l].resize(d, bsz * ctx);
    kv.values[l].resize(d, bsz * ctx);
    for (Index b = 0; b < bsz; ++b) {
      kv.keys[l].middleCols(b * ctx, p_len) = kv.tape.blocks[l].qkv.block(d, b * p_len, d, p_len);
      kv.values[l].middleCols(b * ctx, p_len) =
          kv.tape.blocks[l].qkv.block(2 * d, b * p_len, d, p_len);
    }
  }

  std::vector<Completion<Scalar>> out(prompts.size());
  std::vector<Index> active(prompts.size());
  for (Index b = 0; b < bsz; ++b) active[static_cast<std::size_t>(b)] = b;
  const Index v = config.output_vocab();
  const bool greedy = options.temperature == 0.0;
  const double tau = greedy ? 1.0 : options.temperature;
  std::vector<Scalar> edited(static_cast<std::size_t>(v));
  std::vector<double> weights(static_cast<std::size_t>(v));
  // The format constraint's state of each sequence and the masked logits of the current one.
  const tokenizer::FormatConstraint* constraint = options.constraint.get();
  std::vector<tokenizer::FormatState> states;
  typename TransformerPolicy<Scalar>::Vector masked;
  if (constraint != nullptr) {
    check_constraint(*constraint, config, max_tokens);
    states.assign(prompts.size(), constraint->start(max_tokens));
    masked.resize(v);
  }
  Matrix logits = first_logits;  // column i: the i-th active sequence
  Matrix x, xhat, ln, qkv, attn, pre, act, f;
  typename TransformerPolicy<Scalar>::Vector rstd;
  const Index h_count = config.heads;
  const Index dh = config.head_dim();
  const Scalar scale = Scalar(1) / std::sqrt(Scalar(dh));

  for (Index step = 0; step < max_tokens && !active.empty(); ++step) {
    // Draw one token for every active sequence, in order.
    std::vector<Index> still;
    std::vector<core::TokenId> last;
    for (std::size_t i = 0; i < active.size(); ++i) {
      const Index b = active[i];
      Completion<Scalar>& c = out[static_cast<std::size_t>(b)];
      const auto z = logits.col(static_cast<Index>(i));
      if (constraint != nullptr) {
        masked = z;
        constraint->mask_logits(states[static_cast<std::size_t>(b)],
                                std::span<Scalar>(masked.data(), masked.size()));
        for (Index k = 0; k < v; ++k) edited[static_cast<std::size_t>(k)] = masked(k);
      } else {
        for (Index k = 0; k < v; ++k) edited[static_cast<std::size_t>(k)] = z(k);
      }
      if (options.logits_processor) options.logits_processor(first + b, c.ids, edited);
      if (step < options.min_tokens)
        edited[static_cast<std::size_t>(eos)] = -std::numeric_limits<Scalar>::infinity();
      Index id = -1;
      if (greedy) {
        for (Index k = 0; k < v; ++k) {
          const Scalar e = edited[static_cast<std::size_t>(k)];
          if (e > -std::numeric_limits<Scalar>::infinity() &&
              (id < 0 || e > edited[static_cast<std::size_t>(id)])) {
            id = k;
          }
        }
      } else {
        Scalar top = -std::numeric_limits<Scalar>::infinity();
        for (Scalar e : edited) top = std::max(top, e);
        if (top > -std::numeric_limits<Scalar>::infinity()) {
          for (Index k = 0; k < v; ++k) {
            const double e = static_cast<double>(edited[static_cast<std::size_t>(k)]);
            weights[static_cast<std::size_t>(k)] =
                std::isfinite(e) ? std::exp((e - static_cast<double>(top)) / tau) : 0.0;
          }
          id = static_cast<Index>(streams[static_cast<std::size_t>(b)].categorical(weights));
        }
      }
      if (id < 0) {
        throw core::InvalidArgument("sample: sequence " + std::to_string(first + b) + ", step " +
                                    std::to_string(step) + ": every token is forbidden");
      }
      if (constraint != nullptr) {
        if (auto r = constraint->advance(states[static_cast<std::size_t>(b)],
                                         static_cast<core::TokenId>(id));
            !r) {
          throw core::InvalidArgument("sample: sequence " + std::to_string(first + b) + ", step " +
                                      std::to_string(step) + ": the logits processor allowed id " +
                                      std::to_string(id) +
                                      " that the format constraint forbids: " + r.error().message);
        }
        const Scalar zmax = masked.maxCoeff();
        const double lse =
            std::log(((masked.array() - zmax) / static_cast<Scalar>(tau)).exp().sum());
        c.logp.push_back(static_cast<Scalar>((masked(id) - zmax) / static_cast<Scalar>(tau) - lse));
      } else {
        const Scalar zmax = z.maxCoeff();
        const double lse = std::log(((z.array() - zmax) / static_cast<Scalar>(tau)).exp().sum());
        c.logp.push_back(static_cast<Scalar>((z(id) - zmax) / static_cast<Scalar>(tau) - lse));
      }
      c.ids.push_back(static_cast<core::TokenId>(id));
      if (id == eos) {
        c.ended = true;
      } else {
        still.push_back(b);
        last.push_back(static_cast<core::TokenId>(id));
      }
    }
    active = std::move(still);
    if (active.empty() || step + 1 == max_tokens) break;

    // One cached step for the active sequences: token `last[i]` at position p_len + step.
    const Index n = static_cast<Index>(active.size());
    const Index pos = p_len + step;
    x.resize(d, n);
    for (Index i = 0; i < n; ++i) {
      x.col(i) = policy.param(layout.token_embedding).col(last[static_cast<std::size_t>(i)]) +
                 policy.param(layout.position_embedding).col(pos);
    }
    for (std::size_t l = 0; l < layout.blocks.size(); ++l) {
      const BlockTensors& w = layout.blocks[l];
      policy.layer_norm(x, w.ln1_gain, w.ln1_bias, xhat, rstd, ln);
      qkv.resize(3 * d, n);
      qkv.noalias() = policy.param(w.w_qkv) * ln;
      qkv.colwise() += policy.param(w.b_qkv).col(0);
      attn.resize(d, n);
      Matrix& keys = kv.keys[l];
      Matrix& values = kv.values[l];
      for (Index i = 0; i < n; ++i) {
        const Index col = active[static_cast<std::size_t>(i)] * ctx + pos;
        keys.col(col) = qkv.col(i).segment(d, d);
        values.col(col) = qkv.col(i).segment(2 * d, d);
      }
      core::parallel_for(
          n * h_count,
          [&](Index ih, int) {
            const Index i = ih / h_count;
            const Index h = ih % h_count;
            const Index base = active[static_cast<std::size_t>(i)] * ctx;
            const auto k = keys.block(h * dh, base, dh, pos + 1);
            const auto vv = values.block(h * dh, base, dh, pos + 1);
            Eigen::Matrix<Scalar, Eigen::Dynamic, 1> s =
                (k.transpose() * qkv.col(i).segment(h * dh, dh)) * scale;
            s = (s.array() - s.maxCoeff()).exp().matrix();
            s /= s.sum();
            attn.col(i).segment(h * dh, dh).noalias() = vv * s;
          },
          policy.workers_for(n * h_count * (pos + 1) * dh * 4));
      x.noalias() += policy.param(w.w_out) * attn;
      x.colwise() += policy.param(w.b_out).col(0);
      policy.layer_norm(x, w.ln2_gain, w.ln2_bias, xhat, rstd, ln);
      pre.resize(config.d_ff, n);
      pre.noalias() = policy.param(w.w_fc) * ln;
      pre.colwise() += policy.param(w.b_fc).col(0);
      act = TransformerPolicy<Scalar>::gelu(pre.array()).matrix();
      x.noalias() += policy.param(w.w_proj) * act;
      x.colwise() += policy.param(w.b_proj).col(0);
    }
    policy.layer_norm(x, layout.lnf_gain, layout.lnf_bias, xhat, rstd, f);
    logits.resize(v, n);
    logits.noalias() = policy.param(layout.w_head) * f;
    logits.colwise() += policy.param(layout.b_head).col(0);
  }
  return out;
}

// The streams Rng(seed).split(i), i < n.
inline std::vector<core::Rng> split_streams(std::uint64_t seed, std::size_t n) {
  std::vector<core::Rng> streams;
  streams.reserve(n);
  const core::Rng base(seed);
  for (std::size_t i = 0; i < n; ++i) streams.push_back(base.split(static_cast<std::uint64_t>(i)));
  return streams;
}

}  // namespace detail

/// Samples one completion per prompt, prompts[b] drawing only from `streams[b]` (one generator
/// per prompt; their states on exit are unspecified): completion b is a function of the
/// parameters, prompts[b] and the state of streams[b], whichever other prompts share the call,
/// up to the rounding of the batched arithmetic. Throws InvalidArgument for a malformed prompt
/// (naming it), options out of range or a generator count other than the prompt count.
template <typename Scalar>
std::vector<Completion<Scalar>> sample(const TransformerPolicy<Scalar>& policy,
                                       std::span<const Prompt<Scalar>> prompts,
                                       const SamplingOptions<Scalar>& options,
                                       std::span<core::Rng> streams,
                                       KvCache<Scalar>* cache = nullptr) {
  KvCache<Scalar> local;
  return detail::sample_shard(policy, prompts, options, streams, 0,
                              cache != nullptr ? *cache : local);
}

/// Samples one completion per prompt. Sequence b draws from its own stream
/// Rng(s).split(b), s being one draw from `rng`, so the result is a function of the seed and
/// the inputs alone, the same as sample_parallel's with any number of shards. Throws
/// InvalidArgument for a malformed prompt (naming it) or options out of range.
template <typename Scalar>
std::vector<Completion<Scalar>> sample(const TransformerPolicy<Scalar>& policy,
                                       std::span<const Prompt<Scalar>> prompts,
                                       const SamplingOptions<Scalar>& options, core::Rng& rng,
                                       KvCache<Scalar>* cache = nullptr) {
  std::vector<core::Rng> streams = detail::split_streams(rng(), prompts.size());
  return sample(policy, prompts, options, std::span<core::Rng>(streams), cache);
}

/// sample() with one generator per prompt (see above), the prompts split into `shards` shards
/// (0: one per hardware thread) sampled in parallel, each single-threaded with its own cache
/// from `caches`; the logits processor, if any, must be thread-safe. The shard count changes
/// the batched arithmetic, so a fixed count gives the same result on any machine.
template <typename Scalar>
std::vector<Completion<Scalar>> sample_parallel(const TransformerPolicy<Scalar>& policy,
                                                std::span<const Prompt<Scalar>> prompts,
                                                const SamplingOptions<Scalar>& options,
                                                std::span<core::Rng> streams,
                                                std::vector<KvCache<Scalar>>& caches,
                                                int shards = 0) {
  if (streams.size() != prompts.size()) {
    throw core::InvalidArgument("sample_parallel: " + std::to_string(streams.size()) +
                                " generators for " + std::to_string(prompts.size()) + " prompts");
  }
  if (prompts.empty()) return {};
  const std::size_t k = std::min<std::size_t>(
      prompts.size(), static_cast<std::size_t>(shards > 0 ? shards : core::default_thread_count()));
  caches.resize(k);
  std::vector<std::vector<Completion<Scalar>>> parts(k);
  core::parallel_for(static_cast<Index>(k), [&](Index s, int) {
    const std::size_t b0 = prompts.size() * static_cast<std::size_t>(s) / k;
    const std::size_t b1 = prompts.size() * static_cast<std::size_t>(s + 1) / k;
    parts[static_cast<std::size_t>(s)] = detail::sample_shard(
        policy, prompts.subspan(b0, b1 - b0), options, streams.subspan(b0, b1 - b0),
        static_cast<Index>(b0), caches[static_cast<std::size_t>(s)]);
  });
  std::vector<Completion<Scalar>> out;
  out.reserve(prompts.size());
  for (auto& part : parts) {
    for (auto& c : part) out.push_back(std::move(c));
  }
  return out;
}

/// sample() with the prompts split into `shards` shards (0: one per hardware thread) sampled in
/// parallel, each single-threaded with its own cache from `caches`; the same draws as
/// sample() for the same `rng` state. The logits processor, if any, must be thread-safe.
template <typename Scalar>
std::vector<Completion<Scalar>> sample_parallel(const TransformerPolicy<Scalar>& policy,
                                                std::span<const Prompt<Scalar>> prompts,
                                                const SamplingOptions<Scalar>& options,
                                                core::Rng& rng,
                                                std::vector<KvCache<Scalar>>& caches,
                                                int shards = 0) {
  std::vector<core::Rng> streams = detail::split_streams(rng(), prompts.size());
  return sample_parallel(policy, prompts, options, std::span<core::Rng>(streams), caches, shards);
}

}  // namespace lrft::examples::policy
