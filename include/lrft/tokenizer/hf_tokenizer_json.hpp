#pragma once
/// \file
/// Hugging Face's tokenizer.json, read into and written from a BpeTokenizer's tables
/// (BpeTokenizer::from_json, from_json_text, load, to_json and save in bpe.hpp call these;
/// hf_io.hpp reads and writes the other files of a Hugging Face tokenizer directory). A text is
/// read by a scan that builds no document for the vocabulary and the merges where it can
/// (scan_tokenizer_json), and parsed in full where it cannot, with the same result.
///
/// What is read: a "pre_tokenizer" that is ByteLevel (or a Sequence of exactly one ByteLevel),
/// a ByteLevel "decoder", a "post_processor" that is ByteLevel or null, a "model" of type BPE
/// (dropout null or 0, continuing_subword_prefix and end_of_word_suffix null or "", unk_token,
/// fuse_unk, byte_fallback, ignore_merges, a dense "vocab" object, "merges" as "left right"
/// strings or ["left", "right"] pairs, "#version" lines skipped); "truncation", "padding" and
/// "normalizer" null or absent, "added_tokens" empty or absent. A field that does not fit
/// throws core::FileError naming the file and the field. What is written reads back the same,
/// with the merges as ["left", "right"] pairs.

#include "lrft/core/detail/json_cursor.hpp"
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

// Reads everything of tokenizer.json content (`doc`) but the model's "vocab" and "merges" into
// t.options, and returns the model's reader for those two. Throws core::FileError(file, field,
// message) for a field that does not fit.
inline core::JsonObjectReader read_tokenizer_options(const nlohmann::json& doc,
                                                     const std::string& file, BpeTables& t) {
  core::JsonObjectReader top(doc, file);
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
  return model;
}

/// A BpeTokenizer's tables from tokenizer.json content (`doc`), finished; `file` names the
/// file in errors. Throws core::FileError(file, field, message) for anything malformed or
/// unsupported (see the file comment).
[[nodiscard]] inline BpeTables read_tokenizer_json(const nlohmann::json& doc,
                                                   const std::string& file) {
  BpeTables t;
  core::JsonObjectReader model = read_tokenizer_options(doc, file, t);
  const auto error = [&file](const std::string& field, const std::string& message) {
    throw core::FileError(file, field, message);
  };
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
      const std::string_view view(line);
      t.add_merge(view.substr(0, space), view.substr(space + 1), error, field);
    } else if (m.is_array() && m.size() == 2 && m[0].is_string() && m[1].is_string()) {
      t.add_merge(m[0].get_ref<const std::string&>(), m[1].get_ref<const std::string&>(), error,
                  field);
    } else {
      error(field,
            "expected \"left right\" or [\"left\", \"right\"], got " + core::describe_json(m));
    }
  }
  t.finish_options(error);
  t.finish();
  return t;
}

// Why scan_tokenizer_json leaves a text to the full reader (thrown by its error function).
struct ScanDeclined {};

// Scans the "vocab" object at `c` into t.tokens and indexes them: false unless every entry is a
// string (as JsonCursor::string reads it) and an integer id, the ids dense from 0, no token twice.
// Each token goes straight to its id; an id past the entries the text could hold
// (`"":0` takes 4 bytes) declines, so that the tokens take at most 8 bytes of memory for a byte
// of text (a JSON document of the same text takes more).
inline bool scan_vocab(core::detail::JsonCursor& c, std::size_t text_size, BpeTables& t,
                       const BpeTables::ErrorFn& error) {
  if (!c.eat('{')) return false;
  std::vector<bool> seen;
  std::size_t count = 0;
  t.tokens.clear();
  if (!c.eat('}')) {
    std::string token;
    do {
      std::int32_t id = 0;
      if (!c.string(token) || !c.eat(':') || !c.int32(id) || id < 0) return false;
      const auto i = static_cast<std::size_t>(id);
      if (i > text_size / 4) return false;
      if (i >= t.tokens.size()) {
        t.tokens.resize(i + 1);
        seen.resize(i + 1, false);
      }
      if (seen[i]) return false;  // an id twice
      seen[i] = true;
      t.tokens[i].assign(token);
      ++count;
    } while (c.eat(','));
    if (!c.eat('}')) return false;
  }
  if (count != t.tokens.size()) return false;  // a gap in the ids
  t.index_vocab(error, "");                    // a token twice declines
  return true;
}

// Scans the "merges" array at `c` into t (after scan_vocab): false unless every merge is a
// string "left right" (or a "#version" line) or a pair of strings whose parts and result are
// tokens.
inline bool scan_merges(core::detail::JsonCursor& c, BpeTables& t,
                        const BpeTables::ErrorFn& error) {
  if (!c.eat('[')) return false;
  if (c.eat(']')) return true;
  const std::string no_field;
  std::string left, right;
  do {
    if (c.eat('[')) {
      if (!c.string(left) || !c.eat(',') || !c.string(right) || !c.eat(']')) return false;
      t.add_merge(left, right, error, no_field);
      continue;
    }
    if (!c.string(left)) return false;
    if (left.rfind("#version", 0) == 0) continue;
    const auto space = left.find(' ');
    if (space == std::string::npos || left.find(' ', space + 1) != std::string::npos) return false;
    const std::string_view line(left);
    t.add_merge(line.substr(0, space), line.substr(space + 1), error, no_field);
  } while (c.eat(','));
  return c.eat(']');
}

// `text` with its parts `first` and `second` (views into it, in this order, apart) replaced by
// `first_with` and `second_with`.
inline std::string replace_parts(std::string_view text, std::string_view first,
                                 std::string_view first_with, std::string_view second,
                                 std::string_view second_with) {
  const char* begin = text.data();
  std::string out;
  out.reserve(text.size() - first.size() - second.size() + first_with.size() + second_with.size());
  out.append(begin, first.data()).append(first_with);
  out.append(first.data() + first.size(), second.data()).append(second_with);
  out.append(second.data() + second.size(), begin + text.size());
  return out;
}

/// The tables read_tokenizer_json builds from tokenizer.json's text, read without a JSON
/// document for the vocabulary and the merges (most of a load's time and memory), or
/// std::nullopt where this scan leaves the text to the full reader. It walks the top-level
/// object and the model's for "vocab" and "merges" (each once, in either order; keys without
/// escapes; every other value skipped), reads those two as read_tokenizer_json would
/// (JsonCursor's strings, ids as plain integers; merges met before the vocabulary, as lrft
/// writes them with sorted keys, are read after it), then parses the rest of the text, with an
/// empty object and an empty array in their place, into a small document for
/// read_tokenizer_options. It declines a text it cannot walk, any error (so that the message
/// is the full reader's), and a token twice (a JSON document keeps the last of equal keys).
[[nodiscard]] inline std::optional<BpeTables> scan_tokenizer_json(std::string_view text,
                                                                  const std::string& file) {
  using core::detail::JsonCursor;
  BpeTables t;
  const BpeTables::ErrorFn error = [](const std::string&, const std::string&) {
    throw ScanDeclined{};
  };
  // The text of each value, once found (its data() is null before).
  std::string_view vocab;
  std::string_view merges;
  const auto from = [](const char* begin, const JsonCursor& c) {
    return std::string_view(begin, static_cast<std::size_t>(c.position() - begin));
  };
  try {
    JsonCursor c(text);
    bool model_seen = false;
    if (!c.eat('{')) return std::nullopt;
    do {
      std::string_view key;
      if (!c.key(key)) return std::nullopt;
      if (key != "model") {
        if (!c.skip_value()) return std::nullopt;
        continue;
      }
      if (model_seen || !c.eat('{')) return std::nullopt;
      model_seen = true;
      do {
        if (!c.key(key)) return std::nullopt;
        c.skip_space();
        const char* begin = c.position();
        if (key == "vocab") {
          if (vocab.data() != nullptr || !scan_vocab(c, text.size(), t, error)) return std::nullopt;
          vocab = from(begin, c);
        } else if (key == "merges") {
          if (merges.data() != nullptr) return std::nullopt;
          if (!(vocab.data() != nullptr ? scan_merges(c, t, error) : c.skip_value()))
            return std::nullopt;
          merges = from(begin, c);
        } else if (!c.skip_value()) {
          return std::nullopt;
        }
      } while (c.eat(','));
      if (!c.eat('}')) return std::nullopt;
    } while (c.eat(','));
    if (!c.eat('}') || vocab.data() == nullptr || merges.data() == nullptr) return std::nullopt;
    const bool vocab_first = vocab.data() < merges.data();
    if (!vocab_first) {  // skipped above: read now that the vocabulary is indexed
      JsonCursor m(merges);
      if (!scan_merges(m, t, error) || !m.at_end()) return std::nullopt;
    }

    const std::string rest = vocab_first ? replace_parts(text, vocab, "{}", merges, "[]")
                                         : replace_parts(text, merges, "[]", vocab, "{}");
    const nlohmann::json doc = nlohmann::json::parse(rest, nullptr, /*allow_exceptions=*/false);
    if (doc.is_discarded()) return std::nullopt;
    core::JsonObjectReader model = read_tokenizer_options(doc, file, t);
    const auto& vocab_value = model.at("vocab");
    const auto& merges_value = model.at("merges");
    if (!vocab_value.is_object() || !vocab_value.empty() || !merges_value.is_array() ||
        !merges_value.empty())
      return std::nullopt;  // not the values scanned: the full reader decides
    t.finish_options(error);
  } catch (const ScanDeclined&) {
    return std::nullopt;
  } catch (const core::FileError&) {
    return std::nullopt;
  }
  t.finish();
  return t;
}

/// A BpeTokenizer's tables from tokenizer.json's text: scan_tokenizer_json's, or where it
/// declines, read_tokenizer_json's of the parsed document (which throws core::FileError naming
/// `file` and the field for anything malformed or unsupported).
[[nodiscard]] inline BpeTables read_tokenizer_json_text(std::string_view text,
                                                        const std::string& file) {
  if (auto tables = scan_tokenizer_json(text, file)) return std::move(*tables);
  return read_tokenizer_json(core::parse_json(text, file), file);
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
