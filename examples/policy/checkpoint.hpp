#pragma once
/// \file
/// Checkpoints of the example policy: parameters, AdamW state, config, the word vocabulary and
/// a fingerprint of the action tokenizer, in one versioned file written atomically
/// (core::write_file_atomic) and checked on load by a checksum over everything after the
/// checksum line. The file is
///
///     lrft-policy-checkpoint 1\n
///     fnv1a64 <16 hex digits>\n
///     <header: one line of JSON>\n
///     <payload: parameters, then AdamW's m and v when present, little-endian float32/float64>
///
/// Loading throws core::FileError naming the file (and the field) for a missing, truncated,
/// corrupted or mismatched checkpoint.

#include "policy/adamw.hpp"
#include "policy/config.hpp"
#include "policy/transformer.hpp"
#include "policy/word_vocabulary.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>

#include <nlohmann/json.hpp>

#include <bit>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>

namespace lrft::examples::policy {

/// The checkpoint format version this code writes and reads.
inline constexpr int kCheckpointVersion = 1;

/// FNV-1a, 64 bits, of `bytes` (offset basis 14695981039346656037, prime 1099511628211).
[[nodiscard]] inline std::uint64_t fnv1a64(std::string_view bytes) noexcept {
  std::uint64_t h = 14695981039346656037ULL;
  for (char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ULL;
  }
  return h;
}

/// A fingerprint of a tokenizer (or any file): FNV-1a 64 of its bytes as 16 hex digits.
/// Pass the tokenizer.json text to tie a checkpoint to the tokenizer it was trained with.
[[nodiscard]] inline std::string fingerprint(std::string_view bytes) {
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(fnv1a64(bytes)));
  return text;
}

/// What a checkpoint holds.
template <typename Scalar>
struct Checkpoint {
  /// A dynamic column vector of Scalar.
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  PolicyConfig config;                            ///< The policy's shape.
  Vector parameters;                              ///< Flat parameters (ParameterLayout(config)).
  std::string tokenizer_fingerprint;              ///< The fingerprint of the action tokenizer.
  WordVocabulary words;                           ///< The instruction word vocabulary.
  std::optional<AdamWOptions> optimizer_options;  ///< AdamW's options, when saved.
  std::int64_t optimizer_step = 0;                ///< AdamW's step count.
  Vector first_moment;                            ///< AdamW's m (empty without an optimizer).
  Vector second_moment;                           ///< AdamW's v (empty without an optimizer).
  nlohmann::json metadata = nlohmann::json::object();  ///< The caller's own fields (trainer state).

  /// A policy with these parameters.
  [[nodiscard]] TransformerPolicy<Scalar> policy() const {
    TransformerPolicy<Scalar> p(config);
    p.parameters() = parameters;
    return p;
  }
  /// An optimizer with this state; throws InvalidArgument when none was saved.
  [[nodiscard]] AdamW<Scalar> optimizer() const {
    if (!optimizer_options) throw core::InvalidArgument("Checkpoint: no optimizer state saved");
    AdamW<Scalar> opt(parameters.size(), *optimizer_options,
                      decay_mask<Scalar>(ParameterLayout(config)));
    opt.restore(optimizer_step, first_moment, second_moment);
    return opt;
  }
};

namespace detail {

static_assert(std::endian::native == std::endian::little,
              "policy checkpoints are written little-endian by a little-endian host");

inline nlohmann::json config_to_json(const PolicyConfig& c) {
  return {{"action_vocab", c.action_vocab},
          {"word_vocab", c.word_vocab},
          {"state_dim", c.state_dim},
          {"state_tokens", c.state_tokens},
          {"max_words", c.max_words},
          {"context", c.context},
          {"d_model", c.d_model},
          {"layers", c.layers},
          {"heads", c.heads},
          {"d_ff", c.d_ff},
          {"init_std", c.init_std},
          {"layer_norm_eps", c.layer_norm_eps}};
}

inline PolicyConfig config_from_json(const nlohmann::json& j, const std::string& file) {
  core::JsonObjectReader r(j, file, "config");
  PolicyConfig c;
  c.action_vocab = r.required<Index>("action_vocab");
  c.word_vocab = r.required<Index>("word_vocab");
  c.state_dim = r.required<Index>("state_dim");
  c.state_tokens = r.required<Index>("state_tokens");
  c.max_words = r.required<Index>("max_words");
  c.context = r.required<Index>("context");
  c.d_model = r.required<Index>("d_model");
  c.layers = r.required<Index>("layers");
  c.heads = r.required<Index>("heads");
  c.d_ff = r.required<Index>("d_ff");
  c.init_std = r.required<double>("init_std");
  c.layer_norm_eps = r.required<double>("layer_norm_eps");
  r.reject_unknown();
  try {
    c.validate();
  } catch (const core::InvalidArgument& e) {
    throw core::FileError(file, "config", e.what());
  }
  return c;
}

template <typename Scalar, typename Vector>
void append(std::string& out, const Vector& v) {
  const std::size_t at = out.size();
  out.resize(at + static_cast<std::size_t>(v.size()) * sizeof(Scalar));
  if (v.size() > 0)
    std::memcpy(out.data() + at, v.data(), static_cast<std::size_t>(v.size()) * sizeof(Scalar));
}

template <typename Stored, typename Scalar>
Eigen::Matrix<Scalar, Eigen::Dynamic, 1> read_vector(std::string_view bytes, std::size_t& at,
                                                     Index n) {
  Eigen::Matrix<Stored, Eigen::Dynamic, 1> stored(n);
  if (n > 0)
    std::memcpy(stored.data(), bytes.data() + at, static_cast<std::size_t>(n) * sizeof(Stored));
  at += static_cast<std::size_t>(n) * sizeof(Stored);
  return stored.template cast<Scalar>();
}

}  // namespace detail

/// The bytes of a checkpoint of `policy` (and `optimizer`'s state when non-null) with the
/// tokenizer fingerprint, the word vocabulary and the caller's `metadata`: what save_checkpoint
/// writes. Throws InvalidArgument when the vocabulary does not fit the config or the parameters
/// are not finite.
template <typename Scalar>
[[nodiscard]] std::string format_checkpoint(
    const TransformerPolicy<Scalar>& policy, const AdamW<Scalar>* optimizer,
    std::string_view tokenizer_fingerprint, const WordVocabulary& words,
    const nlohmann::json& metadata = nlohmann::json::object()) {
  static_assert(std::is_same_v<Scalar, float> || std::is_same_v<Scalar, double>);
  if (words.size() != policy.config().word_vocab) {
    throw core::InvalidArgument("save_checkpoint: the word vocabulary has " +
                                std::to_string(words.size()) + " words, the policy " +
                                std::to_string(policy.config().word_vocab));
  }
  if (!policy.parameters().allFinite()) {
    throw core::InvalidArgument("save_checkpoint: the parameters are not all finite");
  }
  nlohmann::json header = {
      {"format", "lrft-policy-checkpoint"},
      {"version", kCheckpointVersion},
      {"dtype", std::is_same_v<Scalar, float> ? "float32" : "float64"},
      {"config", detail::config_to_json(policy.config())},
      {"parameter_count", policy.parameter_count()},
      {"tokenizer_fingerprint", std::string(tokenizer_fingerprint)},
      {"words", words.words()},
      {"metadata", metadata},
  };
  if (optimizer != nullptr) {
    const AdamWOptions& o = optimizer->options();
    header["optimizer"] = {{"step", optimizer->step()}, {"learning_rate", o.learning_rate},
                           {"beta1", o.beta1},          {"beta2", o.beta2},
                           {"epsilon", o.epsilon},      {"weight_decay", o.weight_decay}};
  } else {
    header["optimizer"] = nullptr;
  }
  std::string body = header.dump() + "\n";
  detail::append<Scalar>(body, policy.parameters());
  if (optimizer != nullptr) {
    detail::append<Scalar>(body, optimizer->first_moment());
    detail::append<Scalar>(body, optimizer->second_moment());
  }
  std::string file = "lrft-policy-checkpoint " + std::to_string(kCheckpointVersion) + "\n";
  file += "fnv1a64 " + fingerprint(body) + "\n";
  file += body;
  return file;
}

/// Saves what format_checkpoint makes of its arguments to `path`, atomically: a reader sees the
/// old file or the new one. Throws FileError when the file cannot be written, InvalidArgument
/// when the vocabulary does not fit the config or the parameters are not finite.
template <typename Scalar>
void save_checkpoint(const std::filesystem::path& path, const TransformerPolicy<Scalar>& policy,
                     const AdamW<Scalar>* optimizer, std::string_view tokenizer_fingerprint,
                     const WordVocabulary& words,
                     const nlohmann::json& metadata = nlohmann::json::object()) {
  core::write_file_atomic(
      path, format_checkpoint(policy, optimizer, tokenizer_fingerprint, words, metadata));
}

/// Reads the bytes of a checkpoint (`text`, as format_checkpoint makes them; of either dtype,
/// converted to Scalar), naming `file` in its errors. With `expected_tokenizer_fingerprint`
/// non-empty, a checkpoint made with another tokenizer is refused. Throws FileError naming
/// `file` and the field for a truncated, corrupted, unsupported or mismatched checkpoint.
template <typename Scalar>
Checkpoint<Scalar> parse_checkpoint(std::string_view text, const std::string& file,
                                    std::string_view expected_tokenizer_fingerprint = {}) {
  const std::string_view magic = "lrft-policy-checkpoint ";
  if (text.compare(0, magic.size(), magic) != 0) {
    throw core::FileError(file, "", "not an lrft policy checkpoint (bad magic line)");
  }
  const std::size_t line1 = text.find('\n');
  if (line1 == std::string::npos) throw core::FileError(file, "", "truncated (no version line)");
  const std::string version(text.substr(magic.size(), line1 - magic.size()));
  if (version != std::to_string(kCheckpointVersion)) {
    throw core::FileError(file, "version",
                          "unsupported checkpoint version '" + version +
                              "' (this build reads version " + std::to_string(kCheckpointVersion) +
                              ")");
  }
  const std::size_t line2 = text.find('\n', line1 + 1);
  const std::string sum_prefix = "fnv1a64 ";
  if (line2 == std::string::npos || line2 - line1 - 1 != sum_prefix.size() + 16 ||
      text.compare(line1 + 1, sum_prefix.size(), sum_prefix) != 0) {
    throw core::FileError(file, "checksum", "truncated or malformed checksum line");
  }
  const std::string_view stored_sum = text.substr(line1 + 1 + sum_prefix.size(), 16);
  const std::string_view body = text.substr(line2 + 1);
  if (fingerprint(body) != stored_sum) {
    throw core::FileError(file, "checksum",
                          "checksum mismatch: the file is truncated or corrupted");
  }
  const std::size_t header_end = body.find('\n');
  if (header_end == std::string_view::npos) throw core::FileError(file, "", "truncated header");
  const nlohmann::json header = core::parse_json(body.substr(0, header_end), file);
  core::JsonObjectReader r(header, file);
  if (r.required<std::string>("format") != "lrft-policy-checkpoint") {
    throw core::FileError(file, "format", "expected \"lrft-policy-checkpoint\"");
  }
  if (r.required<int>("version") != kCheckpointVersion) {
    throw core::FileError(file, "version", "does not match the version line");
  }
  const std::string dtype = r.required<std::string>("dtype");
  if (dtype != "float32" && dtype != "float64") {
    throw core::FileError(file, "dtype", "expected float32 or float64, got '" + dtype + "'");
  }
  const std::size_t elem = dtype == "float32" ? 4 : 8;
  Checkpoint<Scalar> out;
  out.config = detail::config_from_json(r.at("config"), file);
  // The payload first: it bounds the layout that the config may ask for.
  const auto count = r.required<Index>("parameter_count");
  const nlohmann::json& opt = r.at("optimizer");
  const std::size_t vectors = opt.is_null() ? 1 : 3;
  const std::size_t payload = body.size() - header_end - 1;
  if (count < 0 || static_cast<std::size_t>(count) > payload / (vectors * elem) ||
      payload != vectors * static_cast<std::size_t>(count) * elem) {
    throw core::FileError(file, "",
                          "truncated or padded payload: " + std::to_string(payload) +
                              " bytes for parameter_count " + std::to_string(count) + " (" +
                              std::to_string(vectors) + " vector" + (vectors == 1 ? "" : "s") +
                              " of " + std::to_string(elem) + "-byte values)");
  }
  const auto layout = [&] {
    try {
      return ParameterLayout(out.config, count);
    } catch (const core::InvalidArgument&) {
      throw core::FileError(file, "parameter_count",
                            std::to_string(count) + " is fewer than the config needs");
    }
  }();
  if (count != layout.size) {
    throw core::FileError(file, "parameter_count",
                          std::to_string(count) + " does not match the " +
                              std::to_string(layout.size) + " of the config");
  }
  out.tokenizer_fingerprint = r.required<std::string>("tokenizer_fingerprint");
  if (!expected_tokenizer_fingerprint.empty() &&
      out.tokenizer_fingerprint != expected_tokenizer_fingerprint) {
    throw core::FileError(file, "tokenizer_fingerprint",
                          "the checkpoint was trained with tokenizer " + out.tokenizer_fingerprint +
                              ", not with the given tokenizer " +
                              std::string(expected_tokenizer_fingerprint));
  }
  try {
    out.words = WordVocabulary::from_words(r.required<std::vector<std::string>>("words"));
  } catch (const core::InvalidArgument& e) {
    throw core::FileError(file, "words", e.what());
  }
  if (out.words.size() != out.config.word_vocab) {
    throw core::FileError(file, "words",
                          std::to_string(out.words.size()) + " words for config.word_vocab " +
                              std::to_string(out.config.word_vocab));
  }
  out.metadata = r.at("metadata");
  std::size_t at = header_end + 1;
  auto read = [&]() {
    return elem == 4 ? detail::read_vector<float, Scalar>(body, at, count)
                     : detail::read_vector<double, Scalar>(body, at, count);
  };
  out.parameters = read();
  if (!opt.is_null()) {
    core::JsonObjectReader o(opt, file, "optimizer");
    AdamWOptions options;
    out.optimizer_step = o.required<std::int64_t>("step");
    options.learning_rate = o.required<double>("learning_rate");
    options.beta1 = o.required<double>("beta1");
    options.beta2 = o.required<double>("beta2");
    options.epsilon = o.required<double>("epsilon");
    options.weight_decay = o.required<double>("weight_decay");
    o.reject_unknown();
    try {
      options.validate();
    } catch (const core::InvalidArgument& e) {
      throw core::FileError(file, "optimizer", e.what());
    }
    if (out.optimizer_step < 0) throw core::FileError(file, "optimizer.step", "negative");
    out.optimizer_options = options;
    out.first_moment = read();
    out.second_moment = read();
  }
  r.reject_unknown();
  if (!out.parameters.allFinite()) throw core::FileError(file, "", "non-finite parameters");
  return out;
}

/// Loads a checkpoint saved by save_checkpoint (parse_checkpoint of the file's bytes). Throws
/// FileError naming `path` and the field for a missing, truncated, corrupted, unsupported or
/// mismatched file.
template <typename Scalar>
Checkpoint<Scalar> load_checkpoint(const std::filesystem::path& path,
                                   std::string_view expected_tokenizer_fingerprint = {}) {
  return parse_checkpoint<Scalar>(core::read_file(path), path.string(),
                                  expected_tokenizer_fingerprint);
}

}  // namespace lrft::examples::policy
