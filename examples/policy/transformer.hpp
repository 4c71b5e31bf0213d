#pragma once
/// \file
/// TransformerPolicy: a small decoder-only transformer over action tokens, conditioned on an
/// observation state and an instruction's words, written with Eigen and with its own backward
/// pass. Teacher-forced passes batch a minibatch's sequences into one (feature x B*T) matrix per
/// activation so that every dense layer is one large matrix product; attention runs per
/// (sequence, head) as T x T products. Sampling with a KV cache lives in sampler.hpp.
///
/// Architecture (GPT-2's pre-LayerNorm block, as nanoGPT writes it):
///
///     x_0   = embed(input_t) + pos_t        (state prefix: W_state s + b_state; words; tokens)
///     x'    = x + W_out Attn(LN_1(x)) + b_out
///     x_out = x' + W_proj GELU(W_fc LN_2(x') + b_fc) + b_proj
///     z     = W_head LN_f(x_L) + b_head     (over the action tokens and eos)
///
/// LN(x) = (x - mean) / sqrt(var + eps) * gain + bias (torch.nn.LayerNorm, biased variance);
/// Attn is causal multi-head softmax(K^T Q / sqrt(d_head)) attention; GELU is the tanh form
/// 0.5 x (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3))) (GPT-2, torch's approximate='tanh').

#include "policy/config.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/parallel.hpp>
#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <numbers>
#include <span>
#include <string>
#include <vector>

namespace lrft::examples::policy {

/// What the policy is conditioned on: the observation state and the instruction's word ids.
template <typename Scalar>
struct Prompt {
  std::span<const Scalar> state;        ///< state_dim finite values.
  std::span<const std::int32_t> words;  ///< At most max_words ids in [0, word_vocab).
};

/// A prompt and a completion to score by teacher forcing.
template <typename Scalar>
struct Sequence {
  Prompt<Scalar> prompt;       ///< What the completion is conditioned on.
  core::TokenSpan completion;  ///< 1 .. max_completion ids in [0, output_vocab) (eos included).
  /// Per-token weights of the cross-entropy (the mask); empty means 1 for every token.
  std::span<const Scalar> weights = {};
};

/// Edits the logits of a teacher-forced pass in place before log_probs takes their log-softmax:
/// called with the pass's batch and logits (output_vocab x B*L, column b*L + j scoring token j
/// of sequence b, L = `outputs` the longest completion), it sets the logit of every id the
/// policy may not emit at a position to -infinity, so that log_probs and backward_log_probs use
/// the distribution renormalized over the others. It must leave each completion's own id
/// finite and be safe to call from several threads (the data-parallel passes call it per shard).
template <typename Scalar>
using LogitsMask = std::function<void(std::span<const Sequence<Scalar>> batch,
                                      Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>& logits,
                                      Index outputs)>;

/// The activations a teacher-forced forward pass keeps for its backward pass. Reusing one tape
/// across calls reuses its memory.
template <typename Scalar>
struct Tape {
  /// A dynamic matrix of Scalar.
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  /// A dynamic column vector of Scalar.
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

  /// What one block keeps.
  struct Block {
    Matrix xhat1;  ///< Normalized input of LN_1 (d x N).
    Vector rstd1;  ///< 1 / sqrt(var + eps) of LN_1, per column.
    Matrix ln1;    ///< LN_1 output (d x N).
    Matrix qkv;    ///< Queries, keys, values (3d x N).
    Matrix probs;  ///< Attention probabilities, T x T per (sequence, head), side by side.
    Matrix attn;   ///< Attention output before W_out (d x N).
    Matrix xhat2;  ///< Normalized input of LN_2 (d x N).
    Vector rstd2;  ///< 1 / sqrt(var + eps) of LN_2.
    Matrix ln2;    ///< LN_2 output (d x N).
    Matrix pre;    ///< MLP pre-activation (d_ff x N).
    Matrix act;    ///< GELU output (d_ff x N).
  };

  Index batch = 0;    ///< B, sequences in the pass.
  Index steps = 0;    ///< T, positions per sequence (prefix + BOS + longest completion - 1).
  Index outputs = 0;  ///< L, predicted positions per sequence (the longest completion).
  std::vector<Index> lengths;          ///< Completion length of each sequence.
  std::vector<core::TokenId> targets;  ///< B*L target ids, -1 where a sequence has ended.
  std::vector<Scalar> weights;         ///< B*L cross-entropy weights (0 where ended).
  std::vector<std::int32_t> inputs;    ///< B*T ids read at each position (word or token).
  Matrix states;                       ///< The states (state_dim x B).
  Matrix x;                            ///< Residual stream (d x N), the final one after the pass.
  std::vector<Block> blocks;           ///< Per-block activations.
  Matrix xhatf;                        ///< Normalized input of LN_f at the predicted positions.
  Vector rstdf;                        ///< LN_f's 1 / sqrt(var + eps) there.
  Matrix head_in;                      ///< LN_f output at the predicted positions (d x B*L).
  Matrix logits;                       ///< Head output (output_vocab x B*L).
  Scalar temperature = 1;              ///< Temperature of the last log_probs call.
  Matrix d_logits;                     ///< Scratch: d loss / d logits.
  Matrix gathered;                     ///< Scratch: the last residual stream at the predictions.
  Matrix d_head_in, d_gathered;        ///< Scratch: gradients at the predicted positions.
  Matrix dx, dy, dh;                   ///< Scratch for the backward pass (d, d, d_ff x N).
  Matrix dqkv;                         ///< Scratch: d loss / d qkv.
  std::vector<Matrix> scratch;         ///< Per-worker T x T scratch for attention backward.
};

/// A decoder-only transformer policy over action tokens (see the file comment for the
/// architecture). Scalar is float for training; double for gradient checks.
///
/// Thread safety: const member functions may run concurrently with separate tapes.
template <typename Scalar>
class TransformerPolicy {
 public:
  /// A dynamic matrix of Scalar.
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  /// A dynamic column vector of Scalar.
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  /// A read-only view of one parameter tensor.
  using ConstTensor = Eigen::Map<const Matrix>;
  /// A writable view of one parameter (or gradient) tensor.
  using MutableTensor = Eigen::Map<Matrix>;

  /// A policy of shape `config` with GPT-2's initialization drawn from Rng(seed): weights and
  /// embeddings N(0, init_std^2), the residual projections W_out and W_proj scaled by
  /// 1 / sqrt(2 layers), biases 0, LayerNorm gains 1. Throws InvalidArgument for a bad config.
  explicit TransformerPolicy(const PolicyConfig& config, std::uint64_t seed = 0);

  /// The shape of the policy.
  [[nodiscard]] const PolicyConfig& config() const noexcept { return config_; }
  /// Where each tensor lives in parameters().
  [[nodiscard]] const ParameterLayout& layout() const noexcept { return layout_; }
  /// All parameters, flat (see layout()).
  [[nodiscard]] const Vector& parameters() const noexcept { return params_; }
  /// All parameters, flat, writable (the optimizer updates them in place).
  [[nodiscard]] Vector& parameters() noexcept { return params_; }
  /// Number of scalar parameters.
  [[nodiscard]] Index parameter_count() const noexcept { return layout_.size; }

  /// Worker threads for the element-wise and attention parts (0: all; Eigen's own products use
  /// Eigen::nbThreads()).
  void set_threads(int threads) noexcept { threads_ = threads; }
  /// The worker threads set by set_threads.
  [[nodiscard]] int threads() const noexcept { return threads_; }

  /// View of tensor `id` (an index into layout().tensors) of the flat vector at `base`.
  [[nodiscard]] MutableTensor tensor(Scalar* base, Index id) const {
    const TensorInfo& t = layout_.tensors[static_cast<std::size_t>(id)];
    return MutableTensor(base + t.offset, t.rows, t.cols);
  }
  /// Read-only view of parameter tensor `id`.
  [[nodiscard]] ConstTensor param(Index id) const {
    const TensorInfo& t = layout_.tensors[static_cast<std::size_t>(id)];
    return ConstTensor(params_.data() + t.offset, t.rows, t.cols);
  }

  /// Teacher-forced forward pass over `batch`; returns the logits (output_vocab x B*L, column
  /// b*L + j scoring token j of sequence b, L the longest completion) and keeps in `tape` what
  /// the backward pass needs. Throws InvalidArgument for a malformed batch, naming the sequence.
  const Matrix& forward(std::span<const Sequence<Scalar>> batch, Tape<Scalar>& tape) const;

  /// Mean token cross-entropy of the completions, weighted by each sequence's weights:
  /// sum_{b,j} w_bj (-log softmax(z_bj)[c_bj]) / sum_{b,j} w_bj. With `gradient` non-null, also
  /// its gradient with respect to every parameter (resized to parameter_count(), overwritten).
  /// Throws InvalidArgument for a malformed batch or weights that sum to zero.
  Scalar cross_entropy(std::span<const Sequence<Scalar>> batch, Vector* gradient,
                       Tape<Scalar>& tape) const;

  /// Per-token log-probabilities of the completions under the temperature-scaled distribution,
  /// logp_bj = log softmax(z_bj / temperature)[c_bj] (TRL's GRPOTrainer divides the logits by
  /// the sampling temperature before its log-softmax): a B x L matrix, 0 past each
  /// completion's end. Keeps the pass in `tape` for backward_log_probs. With `mask`, the
  /// logits are masked first (see LogitsMask) and the tape keeps the masked ones.
  Matrix log_probs(std::span<const Sequence<Scalar>> batch, Scalar temperature, Tape<Scalar>& tape,
                   const LogitsMask<Scalar>& mask = {}) const;

  /// Gradient of a loss with respect to every parameter, given J_loss_logp (B x L, the
  /// derivative of the loss with respect to each log-probability log_probs returned; entries
  /// past a completion's end are ignored), for the pass recorded in `tape` by log_probs:
  /// d loss / d z_bj = J_bj (onehot(c_bj) - softmax(z_bj / temperature)) / temperature.
  /// `gradient` is resized to parameter_count() and overwritten.
  void backward_log_probs(Tape<Scalar>& tape, const Eigen::Ref<const Matrix>& J_loss_logp,
                          Vector& gradient) const;

  /// Backpropagates tape.d_logits through the pass recorded in `tape` into `gradient`
  /// (resized to parameter_count(), overwritten).
  void backward(Tape<Scalar>& tape, Vector& gradient) const;

  /// Throws InvalidArgument (prefixed by `where`) unless `prompt` fits the config.
  void check_prompt(const Prompt<Scalar>& prompt, const std::string& where) const;

  /// The workers for a loop of about `work` flops: 1 below kParallelWork, where the cost of
  /// waking threads (high on a busy machine) would exceed the gain; else threads().
  [[nodiscard]] int workers_for(Index work) const noexcept {
    return work < kParallelWork ? 1 : threads_;
  }

  /// Column-block parallel loop: f(first_column, count) over [0, n) in blocks of 32 columns;
  /// `rows` (the column height) sizes the work.
  template <typename F>
  void for_columns(Index n, Index rows, F&& f) const {
    constexpr Index kBlock = 32;
    const Index blocks = (n + kBlock - 1) / kBlock;
    core::parallel_for(
        blocks, [&](Index i, int) { f(i * kBlock, std::min(kBlock, n - i * kBlock)); },
        blocks > 1 ? workers_for(n * rows * 8) : 1);
  }

  /// y = LN(x) per column with tensors gain/bias; keeps xhat and rstd.
  void layer_norm(const Matrix& x, Index gain_id, Index bias_id, Matrix& xhat, Vector& rstd,
                  Matrix& y) const;

  /// GELU, tanh form: 0.5 x (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3))).
  template <typename Array>
  static auto gelu(const Array& x) {
    const Scalar c = static_cast<Scalar>(std::sqrt(2.0 / std::numbers::pi));
    return Scalar(0.5) * x * (Scalar(1) + (c * (x + Scalar(0.044715) * x.cube())).tanh());
  }
  /// d GELU / dx = 0.5 (1 + t) + 0.5 x (1 - t^2) sqrt(2/pi) (1 + 3 * 0.044715 x^2), t = tanh(.).
  template <typename Array>
  static auto gelu_derivative(const Array& x) {
    const Scalar c = static_cast<Scalar>(std::sqrt(2.0 / std::numbers::pi));
    const auto t = (c * (x + Scalar(0.044715) * x.cube())).tanh();
    return Scalar(0.5) * (Scalar(1) + t) + Scalar(0.5) * x * (Scalar(1) - t.square()) * c *
                                               (Scalar(1) + Scalar(3 * 0.044715) * x.square());
  }

 private:
  // --- the input checks and the embedding -----------------------------------------------------

  /// Checks `batch` (throws InvalidArgument naming the sequence) and lays its prompts and
  /// completions out in `tape`: inputs, targets, weights, lengths and states.
  void prepare(std::span<const Sequence<Scalar>> batch, Tape<Scalar>& tape) const;
  /// x_0 = embed(input_t) + pos_t at every position of the pass, into tape.x.
  void embed(Tape<Scalar>& tape) const;
  /// From d loss / d x_0 (tape.dx) to the gradients of the embeddings (accumulated into g) and
  /// of W_state and b_state (written to g).
  void embed_backward(const Tape<Scalar>& tape, Scalar* g) const;

  // --- LayerNorm's backward and one block -----------------------------------------------------

  /// Adds d loss / d x of LN to dx given dy; accumulates the gain and bias gradients into g.
  /// dx = rstd (dxhat - mean(dxhat) - xhat mean(dxhat . xhat)), dxhat = dy . gain.
  void layer_norm_backward(const Matrix& dy, const Matrix& xhat, const Vector& rstd, Index gain_id,
                           Index bias_id, Scalar* g, Matrix& dx) const;
  /// One pre-LayerNorm block on tape.x in place (x' = x + attention, x_out = x' + MLP), keeping
  /// in `a` what backward_block needs.
  void forward_block(const BlockTensors& w, typename Tape<Scalar>::Block& a,
                     Tape<Scalar>& tape) const;
  /// Backward of forward_block: turns d x_out (tape.dx) into d x in place and stores the block's
  /// parameter gradients in g.
  void backward_block(const BlockTensors& w, typename Tape<Scalar>::Block& a, Tape<Scalar>& tape,
                      Scalar* g) const;
  /// Causal attention per (sequence, head): S = K^T Q / sqrt(d_head) (row i: key, column j:
  /// query), P = column-wise softmax over keys i <= j, out = V P.
  void attention_forward(typename Tape<Scalar>::Block& a, const Tape<Scalar>& tape) const;
  /// Backward of attention_forward: from d out (tape.dy) to d qkv (tape.dqkv).
  /// dV = dO P^T, dP = V^T dO, dS = P . (dP - colsum(P . dP)) / sqrt(d_head), dQ = K dS,
  /// dK = Q dS^T.
  void attention_backward(typename Tape<Scalar>::Block& a, Tape<Scalar>& tape) const;

  static constexpr Index kParallelWork = Index(1) << 18;

  PolicyConfig config_;
  ParameterLayout layout_;
  Vector params_;
  int threads_ = 0;
};

template <typename Scalar>
TransformerPolicy<Scalar>::TransformerPolicy(const PolicyConfig& config, std::uint64_t seed)
    : config_((config.validate(), config)), layout_(config_), params_(Vector::Zero(layout_.size)) {
  core::Rng rng(seed);
  const double residual_scale = 1.0 / std::sqrt(2.0 * static_cast<double>(config_.layers));
  for (const TensorInfo& t : layout_.tensors) {
    Scalar* p = params_.data() + t.offset;
    const bool gain = t.name.find("gain") != std::string::npos;
    const bool weight = t.cols > 1 || t.name.find("embedding") != std::string::npos;
    double stddev = config_.init_std;
    if (t.name.find("w_out") != std::string::npos || t.name.find("w_proj") != std::string::npos) {
      stddev *= residual_scale;
    }
    for (Index i = 0; i < t.size(); ++i) {
      p[i] = gain ? Scalar(1) : weight ? static_cast<Scalar>(rng.normal(0.0, stddev)) : Scalar(0);
    }
  }
}

template <typename Scalar>
auto TransformerPolicy<Scalar>::forward(std::span<const Sequence<Scalar>> batch,
                                        Tape<Scalar>& tape) const -> const Matrix& {
  prepare(batch, tape);
  const Index d = config_.d_model;
  embed(tape);
  for (std::size_t l = 0; l < layout_.blocks.size(); ++l) {
    forward_block(layout_.blocks[l], tape.blocks[l], tape);
  }
  // LN_f only at the predicted positions, gathered into head_in.
  const Index m = tape.batch * tape.outputs;
  tape.head_in.resize(d, m);
  tape.xhatf.resize(d, m);
  tape.rstdf.resize(m);
  Matrix& gathered = tape.gathered;
  gathered.resize(d, m);
  for (Index b = 0; b < tape.batch; ++b) {
    gathered.middleCols(b * tape.outputs, tape.outputs) =
        tape.x.middleCols(b * tape.steps + config_.prefix_length(), tape.outputs);
  }
  layer_norm(gathered, layout_.lnf_gain, layout_.lnf_bias, tape.xhatf, tape.rstdf, tape.head_in);
  tape.logits.resize(config_.output_vocab(), m);
  tape.logits.noalias() = param(layout_.w_head) * tape.head_in;
  tape.logits.colwise() += param(layout_.b_head).col(0);
  return tape.logits;
}

template <typename Scalar>
Scalar TransformerPolicy<Scalar>::cross_entropy(std::span<const Sequence<Scalar>> batch,
                                                Vector* gradient, Tape<Scalar>& tape) const {
  forward(batch, tape);
  Scalar total_weight = 0;
  for (Scalar w : tape.weights) total_weight += w;
  if (!(total_weight > 0)) {
    throw core::InvalidArgument("TransformerPolicy::cross_entropy: the weights sum to zero");
  }
  const Index m = tape.batch * tape.outputs;
  const Index v = config_.output_vocab();
  tape.d_logits.resize(v, m);
  Scalar loss = 0;
  for (Index c = 0; c < m; ++c) {
    const core::TokenId target = tape.targets[static_cast<std::size_t>(c)];
    const Scalar w = tape.weights[static_cast<std::size_t>(c)];
    if (target < 0 || w == 0) {
      tape.d_logits.col(c).setZero();
      continue;
    }
    const auto z = tape.logits.col(c);
    const Scalar zmax = z.maxCoeff();
    tape.d_logits.col(c) = (z.array() - zmax).exp().matrix();
    const Scalar sum = tape.d_logits.col(c).sum();
    loss += w * (std::log(sum) + zmax - z(target));
    tape.d_logits.col(c) *= w / (sum * total_weight);
    tape.d_logits(target, c) -= w / total_weight;
  }
  if (gradient != nullptr) backward(tape, *gradient);
  return loss / total_weight;
}

template <typename Scalar>
auto TransformerPolicy<Scalar>::log_probs(std::span<const Sequence<Scalar>> batch,
                                          Scalar temperature, Tape<Scalar>& tape,
                                          const LogitsMask<Scalar>& mask) const -> Matrix {
  if (!(temperature > 0) || !std::isfinite(static_cast<double>(temperature))) {
    throw core::InvalidArgument(
        "TransformerPolicy::log_probs: temperature must be positive and "
        "finite, got " +
        std::to_string(static_cast<double>(temperature)));
  }
  forward(batch, tape);
  if (mask) mask(batch, tape.logits, tape.outputs);
  tape.temperature = temperature;
  Matrix logp = Matrix::Zero(tape.batch, tape.outputs);
  for (Index b = 0; b < tape.batch; ++b) {
    for (Index j = 0; j < tape.lengths[static_cast<std::size_t>(b)]; ++j) {
      const Index c = b * tape.outputs + j;
      const auto z = tape.logits.col(c);
      const Scalar zmax = z.maxCoeff();
      const Scalar lse = std::log(((z.array() - zmax) / temperature).exp().sum());
      logp(b, j) = (z(tape.targets[static_cast<std::size_t>(c)]) - zmax) / temperature - lse;
    }
  }
  return logp;
}

template <typename Scalar>
void TransformerPolicy<Scalar>::backward_log_probs(Tape<Scalar>& tape,
                                                   const Eigen::Ref<const Matrix>& J_loss_logp,
                                                   Vector& gradient) const {
  if (J_loss_logp.rows() != tape.batch || J_loss_logp.cols() != tape.outputs) {
    throw core::InvalidArgument("TransformerPolicy::backward_log_probs: J_loss_logp is " +
                                std::to_string(J_loss_logp.rows()) + " x " +
                                std::to_string(J_loss_logp.cols()) + ", the pass has " +
                                std::to_string(tape.batch) + " x " + std::to_string(tape.outputs));
  }
  const Index v = config_.output_vocab();
  const Scalar tau = tape.temperature;
  tape.d_logits.resize(v, tape.batch * tape.outputs);
  for (Index b = 0; b < tape.batch; ++b) {
    for (Index j = 0; j < tape.outputs; ++j) {
      const Index c = b * tape.outputs + j;
      const Scalar g = J_loss_logp(b, j);
      if (j >= tape.lengths[static_cast<std::size_t>(b)] || g == 0) {
        tape.d_logits.col(c).setZero();
        continue;
      }
      if (!std::isfinite(static_cast<double>(g))) {
        throw core::InvalidArgument("TransformerPolicy::backward_log_probs: J_loss_logp(" +
                                    std::to_string(b) + ", " + std::to_string(j) +
                                    ") is not finite");
      }
      const auto z = tape.logits.col(c);
      const Scalar zmax = z.maxCoeff();
      auto p = tape.d_logits.col(c);
      p = ((z.array() - zmax) / tau).exp().matrix();
      p /= p.sum();
      p *= -g / tau;
      p(tape.targets[static_cast<std::size_t>(c)]) += g / tau;
    }
  }
  backward(tape, gradient);
}

template <typename Scalar>
void TransformerPolicy<Scalar>::backward(Tape<Scalar>& tape, Vector& gradient) const {
  gradient.setZero(layout_.size);
  Scalar* g = gradient.data();
  const Index d = config_.d_model;
  const Index n = tape.batch * tape.steps;
  const Index m = tape.batch * tape.outputs;
  // Head.
  tensor(g, layout_.w_head).noalias() = tape.d_logits * tape.head_in.transpose();
  tensor(g, layout_.b_head).col(0) = tape.d_logits.rowwise().sum();
  Matrix& d_head_in = tape.d_head_in;
  d_head_in.resize(d, m);
  d_head_in.noalias() = param(layout_.w_head).transpose() * tape.d_logits;
  // LN_f, scattered back to the predicted positions.
  Matrix& d_gathered = tape.d_gathered;
  d_gathered.resize(d, m);
  d_gathered.setZero();
  layer_norm_backward(d_head_in, tape.xhatf, tape.rstdf, layout_.lnf_gain, layout_.lnf_bias, g,
                      d_gathered);
  tape.dx.setZero(d, n);
  for (Index b = 0; b < tape.batch; ++b) {
    tape.dx.middleCols(b * tape.steps + config_.prefix_length(), tape.outputs) =
        d_gathered.middleCols(b * tape.outputs, tape.outputs);
  }
  for (std::size_t l = layout_.blocks.size(); l-- > 0;) {
    backward_block(layout_.blocks[l], tape.blocks[l], tape, g);
  }
  embed_backward(tape, g);
}

template <typename Scalar>
void TransformerPolicy<Scalar>::check_prompt(const Prompt<Scalar>& prompt,
                                             const std::string& where) const {
  if (static_cast<Index>(prompt.state.size()) != config_.state_dim) {
    throw core::InvalidArgument(where + "state has " + std::to_string(prompt.state.size()) +
                                " values; the policy expects " + std::to_string(config_.state_dim));
  }
  for (std::size_t k = 0; k < prompt.state.size(); ++k) {
    if (!std::isfinite(static_cast<double>(prompt.state[k]))) {
      throw core::InvalidArgument(where + "state value " + std::to_string(k) + " is not finite");
    }
  }
  if (static_cast<Index>(prompt.words.size()) > config_.max_words) {
    throw core::InvalidArgument(where + "instruction has " + std::to_string(prompt.words.size()) +
                                " words; the policy has " + std::to_string(config_.max_words) +
                                " word slots");
  }
  for (std::size_t w = 0; w < prompt.words.size(); ++w) {
    if (prompt.words[w] < 0 || prompt.words[w] >= config_.word_vocab) {
      throw core::InvalidArgument(where + "word " + std::to_string(w) + " has id " +
                                  std::to_string(prompt.words[w]) + ", outside [0, " +
                                  std::to_string(config_.word_vocab) + ")");
    }
  }
}

template <typename Scalar>
void TransformerPolicy<Scalar>::layer_norm(const Matrix& x, Index gain_id, Index bias_id,
                                           Matrix& xhat, Vector& rstd, Matrix& y) const {
  const Index d = x.rows();
  const auto gain = param(gain_id).col(0);
  const auto bias = param(bias_id).col(0);
  xhat.resize(d, x.cols());
  rstd.resize(x.cols());
  y.resize(d, x.cols());
  const Scalar eps = static_cast<Scalar>(config_.layer_norm_eps);
  for_columns(x.cols(), d, [&](Index c0, Index count) {
    for (Index c = c0; c < c0 + count; ++c) {
      const Scalar mean = x.col(c).mean();
      xhat.col(c) = x.col(c).array() - mean;
      const Scalar r = Scalar(1) / std::sqrt(xhat.col(c).squaredNorm() / Scalar(d) + eps);
      rstd(c) = r;
      xhat.col(c) *= r;
      y.col(c) = xhat.col(c).cwiseProduct(gain) + bias;
    }
  });
}

template <typename Scalar>
void TransformerPolicy<Scalar>::prepare(std::span<const Sequence<Scalar>> batch,
                                        Tape<Scalar>& tape) const {
  const std::string where = "TransformerPolicy: ";
  if (batch.empty()) throw core::InvalidArgument(where + "empty batch");
  const Index bsz = static_cast<Index>(batch.size());
  Index longest = 0;
  for (std::size_t b = 0; b < batch.size(); ++b) {
    const Sequence<Scalar>& s = batch[b];
    const std::string seq = where + "sequence " + std::to_string(b) + ": ";
    check_prompt(s.prompt, seq);
    const Index len = static_cast<Index>(s.completion.size());
    if (len < 1 || len > config_.max_completion()) {
      throw core::InvalidArgument(seq + "completion has " + std::to_string(len) +
                                  " tokens; expected 1 to " +
                                  std::to_string(config_.max_completion()));
    }
    for (std::size_t j = 0; j < s.completion.size(); ++j) {
      if (s.completion[j] < 0 || s.completion[j] >= config_.output_vocab()) {
        throw core::InvalidArgument(seq + "token " + std::to_string(j) + " is " +
                                    std::to_string(s.completion[j]) + ", outside [0, " +
                                    std::to_string(config_.output_vocab()) + ")");
      }
    }
    if (!s.weights.empty() && s.weights.size() != s.completion.size()) {
      throw core::InvalidArgument(seq + std::to_string(s.weights.size()) + " weights for " +
                                  std::to_string(len) + " tokens");
    }
    for (std::size_t j = 0; j < s.weights.size(); ++j) {
      if (!(s.weights[j] >= 0) || !std::isfinite(static_cast<double>(s.weights[j]))) {
        throw core::InvalidArgument(seq + "weight " + std::to_string(j) +
                                    " is negative or not finite");
      }
    }
    longest = std::max(longest, len);
  }
  const Index p = config_.prefix_length();
  tape.batch = bsz;
  tape.outputs = longest;
  tape.steps = p + longest;
  tape.lengths.assign(batch.size(), 0);
  tape.targets.assign(static_cast<std::size_t>(bsz * longest), -1);
  tape.weights.assign(static_cast<std::size_t>(bsz * longest), Scalar(0));
  tape.inputs.assign(static_cast<std::size_t>(bsz * tape.steps), 0);
  tape.states.resize(config_.state_dim, bsz);
  for (Index b = 0; b < bsz; ++b) {
    const Sequence<Scalar>& s = batch[static_cast<std::size_t>(b)];
    const Index len = static_cast<Index>(s.completion.size());
    tape.lengths[static_cast<std::size_t>(b)] = len;
    for (Index k = 0; k < config_.state_dim; ++k)
      tape.states(k, b) = s.prompt.state[static_cast<std::size_t>(k)];
    std::int32_t* in = tape.inputs.data() + b * tape.steps;
    for (std::size_t w = 0; w < s.prompt.words.size(); ++w)
      in[config_.state_tokens + static_cast<Index>(w)] = s.prompt.words[w];
    in[p] = static_cast<std::int32_t>(config_.bos_id());
    for (Index j = 1; j < longest; ++j) {
      in[p + j] = j - 1 < len ? s.completion[static_cast<std::size_t>(j - 1)]
                              : static_cast<std::int32_t>(config_.eos_id());
    }
    for (Index j = 0; j < len; ++j) {
      const auto c = static_cast<std::size_t>(b * longest + j);
      tape.targets[c] = s.completion[static_cast<std::size_t>(j)];
      tape.weights[c] = s.weights.empty() ? Scalar(1) : s.weights[static_cast<std::size_t>(j)];
    }
  }
  tape.blocks.resize(layout_.blocks.size());
}

template <typename Scalar>
void TransformerPolicy<Scalar>::layer_norm_backward(const Matrix& dy, const Matrix& xhat,
                                                    const Vector& rstd, Index gain_id,
                                                    Index bias_id, Scalar* g, Matrix& dx) const {
  tensor(g, gain_id).col(0) += dy.cwiseProduct(xhat).rowwise().sum();
  tensor(g, bias_id).col(0) += dy.rowwise().sum();
  const auto gain = param(gain_id).col(0);
  const Scalar inv_d = Scalar(1) / Scalar(dy.rows());
  for_columns(dy.cols(), dy.rows(), [&](Index c0, Index count) {
    for (Index c = c0; c < c0 + count; ++c) {
      const auto dxhat = dy.col(c).cwiseProduct(gain);
      const Scalar mean_dxhat = dxhat.sum() * inv_d;
      const Scalar mean_dot = dxhat.dot(xhat.col(c)) * inv_d;
      dx.col(c).array() += rstd(c) * (dxhat.array() - mean_dxhat - xhat.col(c).array() * mean_dot);
    }
  });
}

template <typename Scalar>
void TransformerPolicy<Scalar>::embed(Tape<Scalar>& tape) const {
  const Index d = config_.d_model;
  const Index st = config_.state_tokens;
  const Index p = config_.prefix_length();
  Matrix state_emb = param(layout_.w_state) * tape.states;
  state_emb.colwise() += param(layout_.b_state).col(0);
  const auto tokens = param(layout_.token_embedding);
  const auto words = param(layout_.word_embedding);
  const auto positions = param(layout_.position_embedding);
  tape.x.resize(d, tape.batch * tape.steps);
  for (Index b = 0; b < tape.batch; ++b) {
    for (Index t = 0; t < tape.steps; ++t) {
      const Index c = b * tape.steps + t;
      const std::int32_t id = tape.inputs[static_cast<std::size_t>(c)];
      if (t < st) {
        tape.x.col(c) = state_emb.col(b).segment(t * d, d);
      } else if (t < p) {
        tape.x.col(c) = words.col(id);
      } else {
        tape.x.col(c) = tokens.col(id);
      }
      tape.x.col(c) += positions.col(t);
    }
  }
}

template <typename Scalar>
void TransformerPolicy<Scalar>::embed_backward(const Tape<Scalar>& tape, Scalar* g) const {
  const Index d = config_.d_model;
  const Index st = config_.state_tokens;
  const Index p = config_.prefix_length();
  auto tokens = tensor(g, layout_.token_embedding);
  auto words = tensor(g, layout_.word_embedding);
  auto positions = tensor(g, layout_.position_embedding);
  Matrix d_state(d * st, tape.batch);
  for (Index b = 0; b < tape.batch; ++b) {
    for (Index t = 0; t < tape.steps; ++t) {
      const Index c = b * tape.steps + t;
      const std::int32_t id = tape.inputs[static_cast<std::size_t>(c)];
      positions.col(t) += tape.dx.col(c);
      if (t < st) {
        d_state.col(b).segment(t * d, d) = tape.dx.col(c);
      } else if (t < p) {
        words.col(id) += tape.dx.col(c);
      } else {
        tokens.col(id) += tape.dx.col(c);
      }
    }
  }
  tensor(g, layout_.w_state).noalias() = d_state * tape.states.transpose();
  tensor(g, layout_.b_state).col(0) = d_state.rowwise().sum();
}

template <typename Scalar>
void TransformerPolicy<Scalar>::forward_block(const BlockTensors& w,
                                              typename Tape<Scalar>::Block& a,
                                              Tape<Scalar>& tape) const {
  const Index d = config_.d_model;
  const Index n = tape.batch * tape.steps;
  layer_norm(tape.x, w.ln1_gain, w.ln1_bias, a.xhat1, a.rstd1, a.ln1);
  a.qkv.resize(3 * d, n);
  a.qkv.noalias() = param(w.w_qkv) * a.ln1;
  a.qkv.colwise() += param(w.b_qkv).col(0);
  attention_forward(a, tape);
  tape.x.noalias() += param(w.w_out) * a.attn;
  tape.x.colwise() += param(w.b_out).col(0);
  layer_norm(tape.x, w.ln2_gain, w.ln2_bias, a.xhat2, a.rstd2, a.ln2);
  a.pre.resize(config_.d_ff, n);
  a.pre.noalias() = param(w.w_fc) * a.ln2;
  a.act.resize(config_.d_ff, n);
  const auto b_fc = param(w.b_fc).col(0);
  for_columns(n, config_.d_ff, [&](Index c0, Index count) {
    auto pre = a.pre.middleCols(c0, count);
    pre.colwise() += b_fc;
    a.act.middleCols(c0, count) = gelu(pre.array()).matrix();
  });
  tape.x.noalias() += param(w.w_proj) * a.act;
  tape.x.colwise() += param(w.b_proj).col(0);
}

template <typename Scalar>
void TransformerPolicy<Scalar>::backward_block(const BlockTensors& w,
                                               typename Tape<Scalar>::Block& a, Tape<Scalar>& tape,
                                               Scalar* g) const {
  const Index d = config_.d_model;
  const Index n = tape.batch * tape.steps;
  // MLP: x_out = x' + W_proj act + b_proj, act = GELU(pre).
  tensor(g, w.w_proj).noalias() = tape.dx * a.act.transpose();
  tensor(g, w.b_proj).col(0) = tape.dx.rowwise().sum();
  tape.dh.resize(config_.d_ff, n);
  tape.dh.noalias() = param(w.w_proj).transpose() * tape.dx;
  for_columns(n, config_.d_ff, [&](Index c0, Index count) {
    tape.dh.middleCols(c0, count).array() *= gelu_derivative(a.pre.middleCols(c0, count).array());
  });
  tensor(g, w.w_fc).noalias() = tape.dh * a.ln2.transpose();
  tensor(g, w.b_fc).col(0) = tape.dh.rowwise().sum();
  tape.dy.resize(d, n);
  tape.dy.noalias() = param(w.w_fc).transpose() * tape.dh;
  layer_norm_backward(tape.dy, a.xhat2, a.rstd2, w.ln2_gain, w.ln2_bias, g, tape.dx);
  // Attention: x' = x + W_out attn + b_out.
  tensor(g, w.w_out).noalias() = tape.dx * a.attn.transpose();
  tensor(g, w.b_out).col(0) = tape.dx.rowwise().sum();
  tape.dy.noalias() = param(w.w_out).transpose() * tape.dx;  // d attn
  attention_backward(a, tape);
  tensor(g, w.w_qkv).noalias() = tape.dqkv * a.ln1.transpose();
  tensor(g, w.b_qkv).col(0) = tape.dqkv.rowwise().sum();
  tape.dy.noalias() = param(w.w_qkv).transpose() * tape.dqkv;
  layer_norm_backward(tape.dy, a.xhat1, a.rstd1, w.ln1_gain, w.ln1_bias, g, tape.dx);
}

template <typename Scalar>
void TransformerPolicy<Scalar>::attention_forward(typename Tape<Scalar>::Block& a,
                                                  const Tape<Scalar>& tape) const {
  const Index d = config_.d_model;
  const Index h_count = config_.heads;
  const Index dh = config_.head_dim();
  const Index t_len = tape.steps;
  const Scalar scale = Scalar(1) / std::sqrt(Scalar(dh));
  a.probs.resize(t_len, t_len * tape.batch * h_count);
  a.attn.resize(d, tape.batch * t_len);
  core::parallel_for(
      tape.batch * h_count,
      [&](Index bh, int) {
        const Index b = bh / h_count;
        const Index h = bh % h_count;
        const auto q = a.qkv.block(h * dh, b * t_len, dh, t_len);
        const auto k = a.qkv.block(d + h * dh, b * t_len, dh, t_len);
        const auto v = a.qkv.block(2 * d + h * dh, b * t_len, dh, t_len);
        auto p = a.probs.middleCols(bh * t_len, t_len);
        p.noalias() = k.transpose() * q;
        for (Index j = 0; j < t_len; ++j) {
          auto col = p.col(j).head(j + 1);
          const Scalar zmax = col.maxCoeff() * scale;
          col = (col.array() * scale - zmax).exp().matrix();
          col /= col.sum();
          p.col(j).tail(t_len - j - 1).setZero();
        }
        a.attn.block(h * dh, b * t_len, dh, t_len).noalias() = v * p;
      },
      workers_for(tape.batch * h_count * t_len * t_len * dh * 4));
}

template <typename Scalar>
void TransformerPolicy<Scalar>::attention_backward(typename Tape<Scalar>::Block& a,
                                                   Tape<Scalar>& tape) const {
  const Index d = config_.d_model;
  const Index h_count = config_.heads;
  const Index dh = config_.head_dim();
  const Index t_len = tape.steps;
  const Scalar scale = Scalar(1) / std::sqrt(Scalar(dh));
  tape.dqkv.resize(3 * d, tape.batch * t_len);
  int workers = workers_for(tape.batch * h_count * t_len * t_len * dh * 8);
  if (workers <= 0) workers = core::default_thread_count();
  tape.scratch.resize(static_cast<std::size_t>(workers));
  for (Matrix& s : tape.scratch) s.resize(t_len, t_len);
  core::parallel_for(
      tape.batch * h_count,
      [&](Index bh, int worker) {
        const Index b = bh / h_count;
        const Index h = bh % h_count;
        const auto q = a.qkv.block(h * dh, b * t_len, dh, t_len);
        const auto k = a.qkv.block(d + h * dh, b * t_len, dh, t_len);
        const auto v = a.qkv.block(2 * d + h * dh, b * t_len, dh, t_len);
        const auto p = a.probs.middleCols(bh * t_len, t_len);
        const auto d_out = tape.dy.block(h * dh, b * t_len, dh, t_len);
        Matrix& ds = tape.scratch[static_cast<std::size_t>(worker)];
        tape.dqkv.block(2 * d + h * dh, b * t_len, dh, t_len).noalias() = d_out * p.transpose();
        ds.noalias() = v.transpose() * d_out;  // dP
        for (Index j = 0; j < t_len; ++j) {
          const Scalar dot = p.col(j).head(j + 1).dot(ds.col(j).head(j + 1));
          ds.col(j).head(j + 1) =
              (p.col(j).head(j + 1).array() * (ds.col(j).head(j + 1).array() - dot) * scale)
                  .matrix();
          ds.col(j).tail(t_len - j - 1).setZero();
        }
        tape.dqkv.block(h * dh, b * t_len, dh, t_len).noalias() = k * ds;
        tape.dqkv.block(d + h * dh, b * t_len, dh, t_len).noalias() = q * ds.transpose();
      },
      workers);
}

}  // namespace lrft::examples::policy
