#pragma once
/// \file
/// Tokenizer directories in the Hugging Face layout that UniversalActionProcessor
/// (physical-intelligence/fast) saves and loads with AutoProcessor.from_pretrained:
///
///     tokenizer.json            the byte-level BPE tokenizer (BpeTokenizer::from_json / to_json)
///     processor_config.json     {"scale", "min_token", "vocab_size", "time_horizon", "action_dim",
///                                "processor_class": "UniversalActionProcessor"}
///     tokenizer_config.json     {"tokenizer_class": "PreTrainedTokenizerFast", ...}
///     special_tokens_map.json   {}
///
/// A scalar scale is written as a number, a per-dimension scale as a list (which only lrft
/// reads). Written directories carry no `auto_map`: they hold no processing_action_tokenizer.py
/// for AutoProcessor to run, so they claim none (docs/python.md says how to load them with it);
/// an `auto_map` in a directory being read is accepted. Malformed files throw core::FileError
/// naming the file and the field.

#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/bpe.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::tokenizer {

/// The fields of processor_config.json that FAST's processor is constructed from.
struct ProcessorConfig {
  std::vector<double> scale = {10.0};       ///< One scale, or one per dimension.
  std::int64_t min_token = 0;               ///< The smallest quantized coefficient (the shift).
  std::optional<std::int64_t> max_token;    ///< The largest coefficient, when the file says it.
  std::size_t vocab_size = 1024;            ///< The vocabulary size the processor was fit with.
  std::optional<core::Index> time_horizon;  ///< H, or null (FAST+ is shape-agnostic).
  std::optional<core::Index> action_dim;    ///< D, or null.
};

/// The fields of tokenizer_config.json that change what decoding returns.
struct TokenizerConfig {
  /// transformers' clean_up_tokenization_spaces: when true, PreTrainedTokenizerFast.decode
  /// rewrites " ." to "." and the like, which the reference decode mode reproduces.
  bool clean_up_tokenization_spaces = false;
};

/// Parses processor_config.json; `source` names the file in errors.
[[nodiscard]] inline ProcessorConfig parse_processor_config(const nlohmann::json& json,
                                                            const std::string& source) {
  core::JsonObjectReader r(json, source);
  ProcessorConfig config;
  const nlohmann::json& scale = r.at("scale");
  if (scale.is_array()) {
    config.scale = r.convert<std::vector<double>>(scale, "scale");
    if (config.scale.empty()) throw core::FileError(source, "scale", "empty list");
  } else {
    config.scale = {r.convert<double>(scale, "scale")};
  }
  for (std::size_t d = 0; d < config.scale.size(); ++d) {
    if (config.scale[d] == 0.0) {
      throw core::FileError(source, scale.is_array() ? "scale[" + std::to_string(d) + "]" : "scale",
                            "must be non-zero");
    }
  }
  config.min_token = r.get<std::int64_t>("min_token", 0);
  constexpr std::int64_t kLimit = std::int64_t{1} << 40;
  if (config.min_token < -kLimit || config.min_token > kLimit) {
    throw core::FileError(source, "min_token", "out of range: " + std::to_string(config.min_token));
  }
  config.max_token = r.maybe<std::int64_t>("max_token");
  if (config.max_token &&
      (*config.max_token < config.min_token || *config.max_token - config.min_token > 0x10FFFF)) {
    throw core::FileError(
        source, "max_token",
        "must lie in [min_token, min_token + 0x10FFFF], got " + std::to_string(*config.max_token));
  }
  const auto vocab = r.get<std::int64_t>("vocab_size", 1024);
  if (vocab <= 0)
    throw core::FileError(source, "vocab_size", "must be positive, got " + std::to_string(vocab));
  config.vocab_size = static_cast<std::size_t>(vocab);
  for (const char* key : {"time_horizon", "action_dim"}) {
    const auto v = r.maybe<std::int64_t>(key);
    if (v && *v <= 0)
      throw core::FileError(source, key, "must be positive or null, got " + std::to_string(*v));
    auto& field = std::string_view(key) == "time_horizon" ? config.time_horizon : config.action_dim;
    if (v) field = static_cast<core::Index>(*v);
  }
  if (r.contains("processor_class")) {
    const auto cls = r.required<std::string>("processor_class");
    if (cls != "UniversalActionProcessor") {
      throw core::FileError(source, "processor_class",
                            "expected \"UniversalActionProcessor\", got \"" + cls + "\"");
    }
  }
  if (scale.is_array() && config.action_dim && config.scale.size() != 1 &&
      static_cast<core::Index>(config.scale.size()) != *config.action_dim) {
    throw core::FileError(source, "scale",
                          "has " + std::to_string(config.scale.size()) +
                              " entries for action_dim " + std::to_string(*config.action_dim));
  }
  return config;
}

/// processor_config.json as UniversalActionProcessor.save_pretrained writes it, without the
/// `auto_map` that names code the directory does not hold.
[[nodiscard]] inline nlohmann::json processor_config_to_json(const ProcessorConfig& config) {
  nlohmann::json json = nlohmann::json::object();
  json["action_dim"] =
      config.action_dim ? nlohmann::json(*config.action_dim) : nlohmann::json(nullptr);
  json["min_token"] = config.min_token;
  json["processor_class"] = "UniversalActionProcessor";
  if (config.scale.size() == 1) {
    json["scale"] = config.scale[0];
  } else {
    json["scale"] = config.scale;
  }
  json["time_horizon"] =
      config.time_horizon ? nlohmann::json(*config.time_horizon) : nlohmann::json(nullptr);
  json["vocab_size"] = config.vocab_size;
  return json;
}

/// Parses tokenizer_config.json (every field optional); `source` names the file in errors.
[[nodiscard]] inline TokenizerConfig parse_tokenizer_config(const nlohmann::json& json,
                                                            const std::string& source) {
  core::JsonObjectReader r(json, source);
  TokenizerConfig config;
  config.clean_up_tokenization_spaces = r.get<bool>("clean_up_tokenization_spaces", false);
  return config;
}

/// tokenizer_config.json as PreTrainedTokenizerFast.save_pretrained writes it for FAST.
[[nodiscard]] inline nlohmann::json tokenizer_config_to_json(const TokenizerConfig& config) {
  return {{"added_tokens_decoder", nlohmann::json::object()},
          {"clean_up_tokenization_spaces", config.clean_up_tokenization_spaces},
          {"processor_class", "UniversalActionProcessor"},
          {"tokenizer_class", "PreTrainedTokenizerFast"}};
}

/// The contents of a FAST tokenizer directory.
struct HfDirectory {
  ProcessorConfig processor;         ///< processor_config.json.
  TokenizerConfig tokenizer_config;  ///< tokenizer_config.json (defaults when absent).
  BpeTokenizer tokenizer;            ///< tokenizer.json.
};

/// The texts of a FAST tokenizer directory's four files; std::nullopt for a file that is absent.
struct HfDirectoryTexts {
  std::optional<std::string_view> processor_config;    ///< processor_config.json (required).
  std::optional<std::string_view> tokenizer;           ///< tokenizer.json (required).
  std::optional<std::string_view> tokenizer_config;    ///< tokenizer_config.json.
  std::optional<std::string_view> special_tokens_map;  ///< special_tokens_map.json.
};

/// Parses the files of a FAST tokenizer directory from their texts, naming each as a file of
/// `directory` in its errors: what read_hf_directory does once it has read them. tokenizer.json
/// and processor_config.json are required; tokenizer_config.json and special_tokens_map.json are
/// parsed when present. Throws FileError.
[[nodiscard]] inline HfDirectory parse_hf_directory(const HfDirectoryTexts& texts,
                                                    const std::filesystem::path& directory) {
  const auto path_of = [&](const char* name) { return (directory / name).string(); };
  const auto required = [](const std::optional<std::string_view>& text, const std::string& path) {
    if (!text) throw core::FileError(path, "", "not found");
    return *text;
  };
  const auto parse = [&](const std::optional<std::string_view>& text, const std::string& path) {
    return core::parse_json(required(text, path), path);
  };
  const std::string processor_path = path_of("processor_config.json");
  ProcessorConfig processor =
      parse_processor_config(parse(texts.processor_config, processor_path), processor_path);
  TokenizerConfig tokenizer_config;
  if (texts.tokenizer_config) {
    const std::string config_path = path_of("tokenizer_config.json");
    tokenizer_config =
        parse_tokenizer_config(parse(texts.tokenizer_config, config_path), config_path);
  }
  if (texts.special_tokens_map) {
    const std::string special_path = path_of("special_tokens_map.json");
    if (!parse(texts.special_tokens_map, special_path).is_object())
      throw core::FileError(special_path, "", "expected a JSON object");
  }
  const std::string tokenizer_path = path_of("tokenizer.json");
  BpeTokenizer tokenizer =
      BpeTokenizer::from_json_text(required(texts.tokenizer, tokenizer_path), tokenizer_path);
  return HfDirectory{std::move(processor), tokenizer_config, std::move(tokenizer)};
}

/// Reads a FAST tokenizer directory: its files' texts, then parse_hf_directory. tokenizer.json
/// and processor_config.json are required; tokenizer_config.json and special_tokens_map.json are
/// read when present. Throws FileError.
[[nodiscard]] inline HfDirectory read_hf_directory(const std::filesystem::path& directory) {
  if (!std::filesystem::is_directory(directory)) {
    throw core::FileError(directory.string(), "", "not a directory");
  }
  // Every file is read before any is parsed: a missing or unreadable file is reported before a
  // malformed one.
  auto read = [&](const char* name, bool required) -> std::optional<std::string> {
    const auto path = directory / name;
    if (!required && !std::filesystem::exists(path)) return std::nullopt;
    return core::read_file(path);
  };
  const auto processor_config = read("processor_config.json", true);
  const auto tokenizer_config = read("tokenizer_config.json", false);
  const auto special_tokens_map = read("special_tokens_map.json", false);
  const auto tokenizer = read("tokenizer.json", true);
  auto view = [](const std::optional<std::string>& text) -> std::optional<std::string_view> {
    if (!text) return std::nullopt;
    return std::string_view(*text);
  };
  return parse_hf_directory(
      {view(processor_config), view(tokenizer), view(tokenizer_config), view(special_tokens_map)},
      directory);
}

/// Writes a FAST tokenizer directory (created if needed), each file atomically.
inline void write_hf_directory(const std::filesystem::path& directory,
                               const ProcessorConfig& processor,
                               const TokenizerConfig& tokenizer_config,
                               const BpeTokenizer& tokenizer) {
  std::error_code ec;
  std::filesystem::create_directories(directory, ec);
  if (ec)
    throw core::FileError(directory.string(), "", "cannot create the directory: " + ec.message());
  core::write_json_file(directory / "tokenizer.json", tokenizer.to_json());
  core::write_json_file(directory / "processor_config.json", processor_config_to_json(processor));
  core::write_json_file(directory / "tokenizer_config.json",
                        tokenizer_config_to_json(tokenizer_config));
  core::write_json_file(directory / "special_tokens_map.json", nlohmann::json::object());
}

}  // namespace lrft::tokenizer
