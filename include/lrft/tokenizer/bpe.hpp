#pragma once
/// \file
/// A byte-level BPE tokenizer with Hugging Face tokenizers' semantics (as FAST runs it): no
/// normalizer, the ByteLevel pre-tokenizer, the BPE model, the ByteLevel decoder; loaded from
/// and saved to tokenizer.json.
///
/// Encoding reproduces tokenizers/src/models/bpe/{model,word}.rs (tokenizers 0.23): every
/// pre-token's byte-level characters become symbols (a character missing from the vocabulary
/// becomes the unk token when there is one, its "<0xXX>" tokens with byte_fallback, and is
/// dropped silently otherwise); then merges are applied lowest rank first from a priority
/// queue keyed (rank, position), so equal pairs merge left to right, and a queued merge is
/// applied only while the pair at its position still produces the same token.
///
/// Four shortcuts give exactly the same ids. A word seen before comes from a bounded word
/// cache in the Scratch (Hugging Face's BPE model has one too). With monotone merges, a
/// character whose bytes merge into one token in every context (see character_token; in FAST+
/// strings nearly every character, two UTF-8 bytes) starts as that token, which halves the
/// symbols of a word. A word without unknown or byte-fallback symbols keeps, instead of the
/// queue, a min-tree with one key per symbol, the (rank, position) of the pair that starts there
/// (detail/min_tree.hpp): with byte-level symbols a queued merge still produces its token exactly
/// when its pair is unchanged, so the queue's next valid entry is always the smallest current
/// pair, and the tree holds only current pairs. And with monotone merges (every merge's parts
/// come only from merges of lower rank, as in every trained vocabulary) a long word takes its
/// lowest ranks (in FAST strings, the runs of the zero coefficient and its pairs with small
/// ones: most of the merges) in whole-word passes over its packed ids (detail/merge_pass.hpp)
/// before the tree takes the rest.
///
/// The merge engine is in detail/bpe_merge.hpp, the tables it reads in detail/bpe_tables.hpp,
/// and the reading and writing of tokenizer.json in hf_tokenizer_json.hpp.

#include "lrft/core/assert.hpp"
#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/bpe_options.hpp"
#include "lrft/tokenizer/byte_level.hpp"
#include "lrft/tokenizer/detail/bpe_merge.hpp"
#include "lrft/tokenizer/detail/bpe_tables.hpp"
#include "lrft/tokenizer/detail/utf8.hpp"
#include "lrft/tokenizer/detail/word_cache.hpp"
#include "lrft/tokenizer/hf_tokenizer_json.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::tokenizer {

/// A byte-level BPE tokenizer as Hugging Face tokenizers runs it for FAST: (no normalizer),
/// ByteLevel pre-tokenizer, BPE model, ByteLevel decoder.
///
/// All const members are safe to call from many threads at once, each with its own Scratch.
class BpeTokenizer {
 public:
  /// One symbol of the word being merged (word.rs's Symbol).
  using Symbol = detail::MergeSymbol;
  /// One queued merge (word.rs's Merge): the queue pops the lowest (rank, pos) first.
  using QueuedMerge = detail::QueuedMerge;

  /// Reusable per-thread buffers, default-constructible; reuse one to encode without allocating.
  /// It may serve several tokenizers: its word cache empties itself when the tokenizer changes.
  /// The merge engine's buffers (symbols, queue, ...) come from detail::MergeBuffers.
  struct Scratch : detail::MergeBuffers {
    std::vector<char32_t> code_points;  ///< The decoded text.
    detail::WordCache cache;            ///< Recently encoded words and their ids.

    /// Forgets the cached words (the ids are the same with or without them).
    void clear_cache() noexcept { cache.clear(); }
  };

  /// An empty tokenizer (no vocabulary); every encode gives no ids.
  BpeTokenizer() { tables_.finish(); }

  /// Builds a tokenizer from tokenizer.json content; `source` names the file in errors.
  /// Throws core::FileError(source, field, message) for anything malformed or unsupported
  /// (what is supported: hf_tokenizer_json.hpp).
  [[nodiscard]] static BpeTokenizer from_json(const nlohmann::json& tokenizer_json,
                                              const std::string& source) {
    return BpeTokenizer(detail::read_tokenizer_json(tokenizer_json, source));
  }

  /// Builds a tokenizer from tokenizer.json's text: the tokenizer from_json builds from the
  /// parsed text, with the same errors, read without a JSON document for the vocabulary and the
  /// merges where the text allows (detail::scan_tokenizer_json).
  [[nodiscard]] static BpeTokenizer from_json_text(std::string_view text,
                                                   const std::string& source) {
    return BpeTokenizer(detail::read_tokenizer_json_text(text, source));
  }

  /// Loads a tokenizer.json file; throws core::FileError naming the file and field.
  [[nodiscard]] static BpeTokenizer load(const std::filesystem::path& tokenizer_json_file) {
    return from_json_text(core::read_file(tokenizer_json_file), tokenizer_json_file.string());
  }

  /// Builds a tokenizer from a vocabulary (token of id i at index i) and merges in rank order.
  /// Throws core::InvalidArgument when they disagree (as from_json would throw FileError).
  [[nodiscard]] static BpeTokenizer from_vocab_and_merges(
      std::vector<std::string> vocab, std::span<const std::pair<std::string, std::string>> merges,
      const BpeModelOptions& options = {}) {
    const auto error = [](const std::string& field, const std::string& message) {
      throw core::InvalidArgument("BpeTokenizer: " + field + ": " + message);
    };
    BpeTokenizer t;
    t.tables_.tokens = std::move(vocab);
    t.tables_.options = options;
    t.tables_.index_vocab(error, "vocab");
    for (std::size_t i = 0; i < merges.size(); ++i) {
      t.tables_.add_merge(merges[i].first, merges[i].second, error,
                          "merges[" + std::to_string(i) + "]");
    }
    t.tables_.finish_options(error);
    t.tables_.finish();
    return t;
  }

  /// The tokenizer as a Hugging Face tokenizer.json document, loadable by Hugging Face.
  [[nodiscard]] nlohmann::json to_json() const { return detail::write_tokenizer_json(tables_); }

  /// Writes to_json() to a file atomically.
  void save(const std::filesystem::path& tokenizer_json_file) const {
    core::write_json_file(tokenizer_json_file, to_json());
  }

  /// The number of tokens (ids are 0 .. vocab_size() - 1).
  [[nodiscard]] std::size_t vocab_size() const noexcept { return tables_.tokens.size(); }

  /// The id of a token, or nullopt.
  [[nodiscard]] std::optional<core::TokenId> token_to_id(std::string_view token) const {
    return tables_.token_to_id(token);
  }

  /// The token of an id; precondition: id < vocab_size().
  [[nodiscard]] const std::string& id_to_token(core::TokenId id) const {
    LRFT_ASSERT(id >= 0 && static_cast<std::size_t>(id) < tables_.tokens.size(),
                "id_to_token: id out of range");
    return tables_.tokens[static_cast<std::size_t>(id)];
  }

  /// Every token, index = id.
  [[nodiscard]] const std::vector<std::string>& vocab() const noexcept { return tables_.tokens; }

  /// The merges in rank order, as token pairs (a pair listed twice keeps its later rank).
  [[nodiscard]] std::vector<std::pair<std::string, std::string>> merges() const {
    std::vector<std::pair<std::string, std::string>> out;
    out.reserve(tables_.merges.size());
    for (const detail::MergeRule& m : tables_.merges)
      out.emplace_back(tables_.tokens[m.left], tables_.tokens[m.right]);
    return out;
  }

  /// The model and pipeline options.
  [[nodiscard]] const BpeModelOptions& options() const noexcept { return tables_.options; }

  /// Whether every merge's parts are produced only by merges of lower rank (true of every
  /// trained vocabulary); such tokenizers take a long word's lowest ranks in whole-word passes
  /// and start characters from their tokens (see character_token).
  [[nodiscard]] bool monotone_merges() const noexcept { return tables_.monotone; }

  /// The token that character `cp`'s bytes merge into in every word, when there is one and the
  /// encoder starts from it (monotone merges, cp in the basic multilingual plane, and no merge
  /// can join one of its bytes to a neighbour first); std::nullopt otherwise, where encoding
  /// starts from the character's bytes.
  [[nodiscard]] std::optional<core::TokenId> character_token(char32_t cp) const noexcept {
    if (cp >= tables_.char_ids.size() || tables_.char_ids[cp] < 0) return std::nullopt;
    return tables_.char_ids[cp];
  }

  /// Encodes UTF-8 text exactly as Hugging Face does (invalid UTF-8 reads as U+FFFD, as a
  /// JavaScript or Python string reaching Hugging Face would); clears `out` first; no
  /// allocation in the steady state when `scratch` is reused.
  void encode(std::string_view utf8_text, core::TokenIds& out, Scratch& scratch) const {
    out.clear();
    auto& cps = scratch.code_points;
    cps.clear();
    if (utf8_text.empty()) return;
    if (tables_.options.byte_level.add_prefix_space && utf8_text.front() != ' ')
      cps.push_back(U' ');
    detail::decode_utf8(utf8_text, cps);
    encode_pieces(cps, out, scratch);
  }

  /// Encodes a text given as code points: the same ids as encode() of their UTF-8 (a value that
  /// is not a Unicode scalar value takes that text path, where it reads as U+FFFD), without
  /// building the text. Clears `out` first; no allocation in the steady state.
  void encode_code_points(std::span<const char32_t> code_points, core::TokenIds& out,
                          Scratch& scratch) const {
    out.clear();
    if (code_points.empty()) return;
    // The largest code point first (a loop that vectorizes): below the surrogates, as FAST's
    // always are, there is nothing to check one by one.
    char32_t highest = 0;
    for (const char32_t c : code_points) highest = std::max(highest, c);
    const auto not_scalar = [](char32_t c) { return (c >= 0xD800 && c <= 0xDFFF) || c > 0x10FFFF; };
    if (highest >= 0xD800 && std::any_of(code_points.begin(), code_points.end(), not_scalar)) {
      std::string text;
      for (const char32_t v : code_points) detail::append_utf8(v, text);
      encode(text, out, scratch);
      return;
    }
    if (tables_.options.byte_level.add_prefix_space && code_points.front() != U' ') {
      auto& cps = scratch.code_points;
      cps.assign(1, U' ');
      cps.insert(cps.end(), code_points.begin(), code_points.end());
      encode_pieces(cps, out, scratch);
      return;
    }
    encode_pieces(code_points, out, scratch);
  }

  /// Encodes UTF-8 text with fresh buffers.
  [[nodiscard]] core::TokenIds encode(std::string_view utf8_text) const {
    core::TokenIds out;
    Scratch scratch;
    encode(utf8_text, out, scratch);
    return out;
  }

  /// The ByteLevel decoder's bytes BEFORE Hugging Face's from_utf8_lossy: each token's
  /// characters mapped back to bytes (a token with a character outside the byte alphabet
  /// contributes its own UTF-8 bytes, as HF does). Clears `bytes` first. Fails with
  /// Errc::id_out_of_range naming the position and id. No allocation in steady state.
  core::Result<void> decode_bytes(core::TokenSpan ids, std::string& bytes) const {
    bytes.clear();
    const auto size = static_cast<std::int64_t>(tables_.tokens.size());
    for (std::size_t k = 0; k < ids.size(); ++k) {
      const core::TokenId id = ids[k];
      if (id < 0 || id >= size) {
        return core::fail(core::Errc::id_out_of_range,
                          "token id " + std::to_string(id) + " at position " + std::to_string(k) +
                              " is outside the vocabulary [0, " + std::to_string(size) + ")");
      }
      const auto i = static_cast<std::size_t>(id);
      bytes.append(tables_.decoded, tables_.decoded_offsets[i],
                   tables_.decoded_offsets[i + 1] - tables_.decoded_offsets[i]);
    }
    return core::ok();
  }

  /// Decodes ids to text as Hugging Face's decode(ids) does: decode_bytes, then invalid UTF-8
  /// replaced by U+FFFD (from_utf8_lossy).
  [[nodiscard]] core::Result<std::string> decode(core::TokenSpan ids) const {
    std::string bytes;
    if (auto r = decode_bytes(ids, bytes); !r) return core::Failure{r.error()};
    std::string text;
    text.reserve(bytes.size());
    std::size_t pos = 0;
    while (pos < bytes.size()) detail::append_utf8(detail::decode_utf8_at(bytes, pos), text);
    return text;
  }

 private:
  explicit BpeTokenizer(detail::BpeTables tables) : tables_(std::move(tables)) {}

  void encode_pieces(std::span<const char32_t> all, core::TokenIds& out, Scratch& scratch) const {
    scratch.cache.bind(tables_.instance.value());
    split_gpt2(all, tables_.options.byte_level.use_regex, [&](std::size_t begin, std::size_t end) {
      encode_word(all.subspan(begin, end - begin), out, scratch);
    });
  }

  // One pre-token: from the word cache, or merged (detail/bpe_merge.hpp) and then cached.
  void encode_word(std::span<const char32_t> cps, core::TokenIds& out, Scratch& scratch) const {
    // A word of one character that is one token in every context (detail/bpe_tables.hpp,
    // char_ids; most of a FAST string's words are): that token, without the cache.
    if (cps.size() == 1 && cps[0] < tables_.char_ids.size() && tables_.char_ids[cps[0]] >= 0) {
      out.push_back(tables_.char_ids[cps[0]]);
      return;
    }
    if (cps.size() > detail::WordCache::kMaxWordLength) {
      detail::merge_word(tables_, cps, out, scratch);
      return;
    }
    const std::uint64_t hash = detail::WordCache::hash(cps);
    if (std::span<const core::TokenId> hit; scratch.cache.find(cps, hash, hit)) {
      out.insert(out.end(), hit.begin(), hit.end());
      return;
    }
    const std::size_t start = out.size();
    detail::merge_word(tables_, cps, out, scratch);
    scratch.cache.insert(cps, hash, std::span<const core::TokenId>(out).subspan(start));
  }

  detail::BpeTables tables_;
};

}  // namespace lrft::tokenizer
