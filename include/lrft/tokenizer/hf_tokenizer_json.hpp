#pragma once
/// \file
/// Hugging Face's tokenizer.json, read into and written from a BpeTokenizer's tables
/// (BpeTokenizer::from_json, load, to_json and save in bpe.hpp call these; hf_io.hpp reads and
/// writes the other files of a Hugging Face tokenizer directory).
///
/// What is read: a "pre_tokenizer" that is ByteLevel (or a Sequence of exactly one ByteLevel),
/// a ByteLevel "decoder", a "post_processor" that is ByteLevel or null, a "model" of type BPE
/// (dropout null or 0, continuing_subword_prefix and end_of_word_suffix null or "", unk_token,
/// fuse_unk, byte_fallback, ignore_merges, a dense "vocab" object, "merges" as "left right"
/// strings or ["left", "right"] pairs, "#version" lines skipped); "truncation", "padding" and
/// "normalizer" null or absent, "added_tokens" empty or absent. A field that does not fit
/// throws core::FileError naming the file and the field. What is written reads back the same,
/// with the merges as ["left", "right"] pairs.

#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"
#include "lrft/tokenizer/byte_level.hpp"
#include "lrft/tokenizer/detail/bpe_tables.hpp"

#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::tokenizer::detail {

// Throws unless `key` is absent or null (`what` names it in the message).
inline void expect_null_or_absent(core::JsonObjectReader& r, std::string_view key,
                                  std::string_view what) {
  if (r.contains(key) && !r.at(key).is_null()) {
    throw core::FileError(r.file(), r.field_path(key),
                          std::string(what) + " is not supported (expected null)");
  }
  r.ignore({key});
}

// The object's "type".
inline std::string type_of(core::JsonObjectReader& r) {
  return r.required<std::string>("type");
}

// A ByteLevel pre-tokenizer's options.
inline ByteLevelOptions parse_byte_level(core::JsonObjectReader& r) {
  ByteLevelOptions o;
  o.add_prefix_space = r.required<bool>("add_prefix_space");
  o.trim_offsets = r.required<bool>("trim_offsets");
  o.use_regex = r.get<bool>("use_regex", true);
  return o;
}

// The "pre_tokenizer": ByteLevel, or a Sequence of exactly one ByteLevel.
inline ByteLevelOptions parse_pre_tokenizer(const nlohmann::json& value, const std::string& file) {
  if (value.is_null())
    throw core::FileError(file, "pre_tokenizer", "missing: a ByteLevel pre-tokenizer is required");
  core::JsonObjectReader r(value, file, "pre_tokenizer");
  const std::string type = type_of(r);
  if (type == "ByteLevel") return parse_byte_level(r);
  if (type == "Sequence") {
    const auto& list = r.at("pretokenizers");
    if (!list.is_array() || list.size() != 1) {
      throw core::FileError(file, "pre_tokenizer.pretokenizers",
                            "only a Sequence of exactly one ByteLevel pre-tokenizer is supported");
    }
    core::JsonObjectReader inner(list[0], file, "pre_tokenizer.pretokenizers[0]");
    const std::string inner_type = type_of(inner);
    if (inner_type != "ByteLevel") {
      throw core::FileError(file, "pre_tokenizer.pretokenizers[0].type",
                            "unsupported pre-tokenizer \"" + inner_type + "\" (only ByteLevel)");
    }
    return parse_byte_level(inner);
  }
  throw core::FileError(file, "pre_tokenizer.type",
                        "unsupported pre-tokenizer \"" + type + "\" (only ByteLevel)");
}

/// A BpeTokenizer's tables from tokenizer.json content (`doc`), finished; `file` names the
/// file in errors. Throws core::FileError(file, field, message) for anything malformed or
/// unsupported (see the file comment).
[[nodiscard]] inline BpeTables read_tokenizer_json(const nlohmann::json& doc,
                                                   const std::string& file) {
  core::JsonObjectReader top(doc, file);
  BpeTables t;
  const auto error = [&file](const std::string& field, const std::string& message) {
    throw core::FileError(file, field, message);
  };
  if (top.contains("version")) (void)top.required<std::string>("version");
  expect_null_or_absent(top, "truncation", "truncation");
  expect_null_or_absent(top, "padding", "padding");
  expect_null_or_absent(top, "normalizer", "a normalizer");
  if (top.contains("added_tokens")) {
    const auto& added = top.at("added_tokens");
    if (!added.is_array())
      error("added_tokens", "expected an array, got " + core::describe_json(added));
    if (!added.empty()) error("added_tokens", "added tokens are not supported (expected [])");
  }
  if (!top.contains("pre_tokenizer")) error("pre_tokenizer", "missing");
  t.options.byte_level = parse_pre_tokenizer(top.at("pre_tokenizer"), file);
  if (top.contains("post_processor") && !top.at("post_processor").is_null()) {
    core::JsonObjectReader post(top.at("post_processor"), file, "post_processor");
    const std::string type = type_of(post);
    if (type != "ByteLevel")
      error("post_processor.type",
            "unsupported post-processor \"" + type + "\" (only ByteLevel or null)");
    t.options.byte_level_post_processor = true;
  }
  if (!top.contains("decoder") || top.at("decoder").is_null())
    error("decoder", "missing: a ByteLevel decoder is required");
  {
    core::JsonObjectReader dec(top.at("decoder"), file, "decoder");
    const std::string type = type_of(dec);
    if (type != "ByteLevel")
      error("decoder.type", "unsupported decoder \"" + type + "\" (only ByteLevel)");
  }
  core::JsonObjectReader model(top.at("model"), file, "model");
  const std::string type = type_of(model);
  if (type != "BPE") error("model.type", "unsupported model \"" + type + "\" (only BPE)");
  if (const auto dropout = model.maybe<double>("dropout"); dropout && *dropout != 0.0) {
    error("model.dropout", "dropout " + std::to_string(*dropout) +
                               " makes encoding random; only null or 0 is supported");
  }
  t.options.unk_token = model.maybe<std::string>("unk_token");
  for (const char* key : {"continuing_subword_prefix", "end_of_word_suffix"}) {
    if (const auto v = model.maybe<std::string>(key); v && !v->empty()) {
      error(std::string("model.") + key, "\"" + *v + "\" is not supported (only null or \"\")");
    }
  }
  t.options.fuse_unk = model.get<bool>("fuse_unk", false);
  t.options.byte_fallback = model.get<bool>("byte_fallback", false);
  t.options.ignore_merges = model.get<bool>("ignore_merges", false);

  const auto& vocab = model.at("vocab");
  if (!vocab.is_object())
    error("model.vocab", "expected an object, got " + core::describe_json(vocab));
  t.tokens.assign(vocab.size(), std::string());
  std::vector<bool> seen(vocab.size(), false);
  for (const auto& item : vocab.items()) {
    const std::string field = "model.vocab[\"" + item.key() + "\"]";
    const auto id = model.convert<std::int64_t>(item.value(), field);
    if (id < 0 || static_cast<std::uint64_t>(id) >= vocab.size()) {
      error(field, "id " + std::to_string(id) + " is outside [0, " + std::to_string(vocab.size()) +
                       "): ids must be dense");
    }
    const auto i = static_cast<std::size_t>(id);
    if (seen[i])
      error(field, "id " + std::to_string(id) + " is used twice (by \"" + t.tokens[i] + "\")");
    seen[i] = true;
    t.tokens[i] = item.key();
  }
  t.index_vocab(error, "model.vocab");

  const auto& merges = model.at("merges");
  if (!merges.is_array())
    error("model.merges", "expected an array, got " + core::describe_json(merges));
  for (std::size_t i = 0; i < merges.size(); ++i) {
    const std::string field = "model.merges[" + std::to_string(i) + "]";
    const auto& m = merges[i];
    if (m.is_string()) {
      const auto& line = m.get_ref<const std::string&>();
      if (line.rfind("#version", 0) == 0) continue;
      const auto space = line.find(' ');
      if (space == std::string::npos || line.find(' ', space + 1) != std::string::npos) {
        error(field, "expected \"left right\" with exactly one space, got \"" + line + "\"");
      }
      t.add_merge(line.substr(0, space), line.substr(space + 1), error, field);
    } else if (m.is_array() && m.size() == 2 && m[0].is_string() && m[1].is_string()) {
      t.add_merge(m[0].get<std::string>(), m[1].get<std::string>(), error, field);
    } else {
      error(field,
            "expected \"left right\" or [\"left\", \"right\"], got " + core::describe_json(m));
    }
  }
  t.finish_options(error);
  t.finish();
  return t;
}

/// The tokenizer.json document of finished tables: Hugging Face loads it, and
/// read_tokenizer_json reads back the same tables.
[[nodiscard]] inline nlohmann::json write_tokenizer_json(const BpeTables& t) {
  using nlohmann::json;
  const auto byte_level = [&] {
    return json{{"type", "ByteLevel"},
                {"add_prefix_space", t.options.byte_level.add_prefix_space},
                {"trim_offsets", t.options.byte_level.trim_offsets},
                {"use_regex", t.options.byte_level.use_regex}};
  };
  json vocab = json::object();
  for (std::size_t i = 0; i < t.tokens.size(); ++i) vocab[t.tokens[i]] = i;
  json merges = json::array();
  for (const MergeRule& m : t.merges)
    merges.push_back(json::array({t.tokens[m.left], t.tokens[m.right]}));
  json model{{"type", "BPE"},
             {"dropout", nullptr},
             {"unk_token", t.options.unk_token ? json(*t.options.unk_token) : json(nullptr)},
             {"continuing_subword_prefix", nullptr},
             {"end_of_word_suffix", nullptr},
             {"fuse_unk", t.options.fuse_unk},
             {"byte_fallback", t.options.byte_fallback},
             {"ignore_merges", t.options.ignore_merges},
             {"vocab", std::move(vocab)},
             {"merges", std::move(merges)}};
  return json{
      {"version", "1.0"},
      {"truncation", nullptr},
      {"padding", nullptr},
      {"added_tokens", json::array()},
      {"normalizer", nullptr},
      {"pre_tokenizer", byte_level()},
      {"post_processor", t.options.byte_level_post_processor ? byte_level() : json(nullptr)},
      {"decoder", byte_level()},
      {"model", std::move(model)}};
}

}  // namespace lrft::tokenizer::detail
