#pragma once
/// \file
/// PolicyConfig: the shape of the example policy (a small decoder-only transformer over action
/// tokens), and ParameterLayout: where each named parameter tensor lives in the one flat
/// parameter vector that the optimizer, the gradient clipping and the checkpoints share.

#include <lrft/core/errors.hpp>
#include <lrft/core/types.hpp>

#include <limits>
#include <string>
#include <vector>

namespace lrft::examples::policy {

using core::Index;

/// The shape of the policy. The sequence the model reads is
///
///     [state_tokens x state prefix] [max_words x instruction words] [BOS] c_1 ... c_{L-1}
///
/// and the output at the BOS position and after it predicts c_1 ... c_L over the action
/// tokens plus end-of-sequence. Token ids: 0 .. action_vocab-1 are action tokens,
/// eos_id() = action_vocab ends a completion, bos_id() = action_vocab + 1 is input only.
struct PolicyConfig {
  Index action_vocab = 256;  ///< Number of action tokens (the tokenizer's vocabulary size).
  Index word_vocab = 64;     ///< Number of instruction words, including <pad> (0) and <unk> (1).
  Index state_dim = 8;       ///< Length of the observation state vector.
  Index state_tokens = 1;    ///< Prefix embeddings the state is projected to.
  Index max_words = 16;      ///< Instruction word slots (shorter instructions are padded).
  Index context = 96;        ///< Maximum sequence length (prefix + BOS + completion - 1).
  Index d_model = 128;       ///< Width of the residual stream.
  Index layers = 2;          ///< Number of transformer blocks.
  Index heads = 4;           ///< Attention heads per block; must divide d_model.
  Index d_ff = 512;          ///< Hidden width of the MLP (4 x d_model by default).
  double init_std = 0.02;    ///< Standard deviation of the initial weights (GPT-2's 0.02).
  double layer_norm_eps = 1e-5;  ///< LayerNorm's epsilon (torch.nn.LayerNorm's default).

  /// The id that ends a completion (an output of the head).
  [[nodiscard]] Index eos_id() const noexcept { return action_vocab; }
  /// The id that starts a completion (input only).
  [[nodiscard]] Index bos_id() const noexcept { return action_vocab + 1; }
  /// Rows of the output head: the action tokens and eos.
  [[nodiscard]] Index output_vocab() const noexcept { return action_vocab + 1; }
  /// Rows of the token embedding: the action tokens, eos and bos.
  [[nodiscard]] Index input_vocab() const noexcept { return action_vocab + 2; }
  /// Positions before BOS: the state prefix and the word slots.
  [[nodiscard]] Index prefix_length() const noexcept { return state_tokens + max_words; }
  /// The most tokens a completion may have (eos included).
  [[nodiscard]] Index max_completion() const noexcept { return context - prefix_length(); }
  /// Width of one attention head.
  [[nodiscard]] Index head_dim() const noexcept { return heads > 0 ? d_model / heads : 0; }

  /// The largest value of a size field (2^24): the sizes of the layout's tensors (products of
  /// two fields, or a field and a product of two) are computed without overflow.
  static constexpr Index kMaxSize = Index{1} << 24;

  /// Throws core::InvalidArgument naming the first field that is out of range.
  void validate() const {
    auto positive = [](Index v, const char* name) {
      if (v <= 0 || v > kMaxSize) {
        throw core::InvalidArgument(std::string("PolicyConfig: ") + name + " must be in [1, " +
                                    std::to_string(kMaxSize) + "], got " + std::to_string(v));
      }
    };
    positive(action_vocab, "action_vocab");
    positive(word_vocab, "word_vocab");
    positive(state_dim, "state_dim");
    positive(state_tokens, "state_tokens");
    positive(context, "context");
    positive(d_model, "d_model");
    positive(layers, "layers");
    positive(heads, "heads");
    positive(d_ff, "d_ff");
    if (max_words < 0 || max_words > kMaxSize) {
      throw core::InvalidArgument("PolicyConfig: max_words must be in [0, " +
                                  std::to_string(kMaxSize) + "], got " + std::to_string(max_words));
    }
    if (word_vocab < 2) {
      throw core::InvalidArgument("PolicyConfig: word_vocab must hold <pad> and <unk> (>= 2)");
    }
    if (d_model % heads != 0) {
      throw core::InvalidArgument("PolicyConfig: heads (" + std::to_string(heads) +
                                  ") must divide d_model (" + std::to_string(d_model) + ")");
    }
    if (max_completion() < 1) {
      throw core::InvalidArgument("PolicyConfig: context (" + std::to_string(context) +
                                  ") leaves no room for a completion after the prefix of " +
                                  std::to_string(prefix_length()) + " positions and BOS");
    }
    if (!(init_std > 0.0) || !(layer_norm_eps > 0.0)) {
      throw core::InvalidArgument("PolicyConfig: init_std and layer_norm_eps must be positive");
    }
  }

  friend bool operator==(const PolicyConfig&, const PolicyConfig&) = default;
};

/// One named parameter tensor: rows x cols, column-major, at `offset` in the flat vector.
struct TensorInfo {
  std::string name;    ///< For example "layers.0.w_qkv".
  Index rows = 0;      ///< Rows of the tensor.
  Index cols = 0;      ///< Columns (1 for vectors).
  Index offset = 0;    ///< First element in the flat parameter vector.
  bool decay = false;  ///< Whether AdamW's weight decay applies (weight matrices only).
  /// rows * cols.
  [[nodiscard]] Index size() const noexcept { return rows * cols; }
};

/// Indices into ParameterLayout::tensors of one transformer block's tensors.
struct BlockTensors {
  Index ln1_gain = 0;  ///< LayerNorm before attention: gain (d).
  Index ln1_bias = 0;  ///< LayerNorm before attention: bias (d).
  Index w_qkv = 0;     ///< Query, key and value projection (3d x d), rows q | k | v.
  Index b_qkv = 0;     ///< Its bias (3d).
  Index w_out = 0;     ///< Attention output projection (d x d).
  Index b_out = 0;     ///< Its bias (d).
  Index ln2_gain = 0;  ///< LayerNorm before the MLP: gain (d).
  Index ln2_bias = 0;  ///< LayerNorm before the MLP: bias (d).
  Index w_fc = 0;      ///< MLP input projection (d_ff x d).
  Index b_fc = 0;      ///< Its bias (d_ff).
  Index w_proj = 0;    ///< MLP output projection (d x d_ff).
  Index b_proj = 0;    ///< Its bias (d).
};

/// Where every parameter tensor of a PolicyConfig lives in the flat parameter vector.
struct ParameterLayout {
  std::vector<TensorInfo> tensors;   ///< All tensors, in storage order.
  Index size = 0;                    ///< Total number of scalars.
  Index token_embedding = 0;         ///< d x input_vocab, one column per token id.
  Index position_embedding = 0;      ///< d x context, one column per position.
  Index word_embedding = 0;          ///< d x word_vocab, one column per word id.
  Index w_state = 0;                 ///< (d * state_tokens) x state_dim projection of the state.
  Index b_state = 0;                 ///< Its bias (d * state_tokens).
  std::vector<BlockTensors> blocks;  ///< The transformer blocks.
  Index lnf_gain = 0;                ///< Final LayerNorm gain (d).
  Index lnf_bias = 0;                ///< Final LayerNorm bias (d).
  Index w_head = 0;                  ///< Output head (output_vocab x d).
  Index b_head = 0;                  ///< Its bias (output_vocab).

  /// The layout of `config` (which must be valid), of at most `max_size` scalars: a config that
  /// needs more throws core::InvalidArgument as soon as its tensors pass that (a checkpoint
  /// passes the count its payload holds, so that a header naming 10^10 layers costs nothing).
  explicit ParameterLayout(const PolicyConfig& config,
                           Index max_size = std::numeric_limits<Index>::max())
      : max_size_(max_size) {
    const Index d = config.d_model;
    token_embedding = add("token_embedding", d, config.input_vocab(), false);
    position_embedding = add("position_embedding", d, config.context, false);
    word_embedding = add("word_embedding", d, config.word_vocab, false);
    w_state = add("w_state", d * config.state_tokens, config.state_dim, true);
    b_state = add("b_state", d * config.state_tokens, 1, false);
    for (Index l = 0; l < config.layers; ++l) {
      const std::string p = "blocks." + std::to_string(l) + ".";
      BlockTensors b;
      b.ln1_gain = add(p + "ln1_gain", d, 1, false);
      b.ln1_bias = add(p + "ln1_bias", d, 1, false);
      b.w_qkv = add(p + "w_qkv", 3 * d, d, true);
      b.b_qkv = add(p + "b_qkv", 3 * d, 1, false);
      b.w_out = add(p + "w_out", d, d, true);
      b.b_out = add(p + "b_out", d, 1, false);
      b.ln2_gain = add(p + "ln2_gain", d, 1, false);
      b.ln2_bias = add(p + "ln2_bias", d, 1, false);
      b.w_fc = add(p + "w_fc", config.d_ff, d, true);
      b.b_fc = add(p + "b_fc", config.d_ff, 1, false);
      b.w_proj = add(p + "w_proj", d, config.d_ff, true);
      b.b_proj = add(p + "b_proj", d, 1, false);
      blocks.push_back(b);
    }
    lnf_gain = add("lnf_gain", d, 1, false);
    lnf_bias = add("lnf_bias", d, 1, false);
    w_head = add("w_head", config.output_vocab(), d, true);
    b_head = add("b_head", config.output_vocab(), 1, false);
  }

 private:
  // rows > 0 (a valid config's); the test divides, so that no product of sizes can overflow.
  Index add(std::string name, Index rows, Index cols, bool decay) {
    if (cols > (max_size_ - size) / rows) {
      throw core::InvalidArgument("ParameterLayout: the config needs more than " +
                                  std::to_string(max_size_) + " parameters");
    }
    tensors.push_back(TensorInfo{std::move(name), rows, cols, size, decay});
    size += rows * cols;
    return static_cast<Index>(tensors.size()) - 1;
  }

  Index max_size_;
};

}  // namespace lrft::examples::policy
