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

#include "lrft/core/assert.hpp"
#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/byte_level.hpp"
#include "lrft/tokenizer/detail/merge_pass.hpp"
#include "lrft/tokenizer/detail/min_tree.hpp"
#include "lrft/tokenizer/detail/pair_map.hpp"
#include "lrft/tokenizer/detail/utf8.hpp"
#include "lrft/tokenizer/detail/word_cache.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

namespace lrft::tokenizer {

/// Options of the BPE model and the pipeline around it, as tokenizer.json spells them.
struct BpeModelOptions {
  ByteLevelOptions byte_level = {};         ///< The ByteLevel pre-tokenizer's options.
  std::optional<std::string> unk_token;     ///< model.unk_token (must be in the vocabulary).
  bool fuse_unk = false;                    ///< model.fuse_unk: consecutive unknowns give one unk.
  bool byte_fallback = false;               ///< model.byte_fallback: unknowns as "<0xXX>" tokens.
  bool ignore_merges = false;               ///< model.ignore_merges: a word in the vocabulary is one token.
  bool byte_level_post_processor = false;   ///< post_processor ByteLevel (offsets only) rather than null.
};

/// A byte-level BPE tokenizer as Hugging Face tokenizers runs it for FAST: (no normalizer),
/// ByteLevel pre-tokenizer, BPE model, ByteLevel decoder.
///
/// All const members are safe to call from many threads at once, each with its own Scratch.
class BpeTokenizer {
 public:
  /// One symbol of the word being merged (word.rs's Symbol).
  struct Symbol {
    std::uint32_t id;    ///< Token id.
    std::int32_t prev;   ///< Index of the previous live symbol, -1 at the start.
    std::int32_t next;   ///< Index of the next live symbol, -1 at the end.
    std::uint32_t len;   ///< Initial symbols covered; 0 marks a symbol merged into its left neighbour.
  };
  /// One queued merge (word.rs's Merge): the queue pops the lowest (rank, pos) first.
  struct QueuedMerge {
    std::uint32_t rank;    ///< The merge's rank.
    std::uint32_t pos;     ///< Index of the left symbol.
    std::uint32_t new_id;  ///< The token the merge produces.
  };

  /// Reusable per-thread buffers, default-constructible; reuse one to encode without allocating.
  /// It may serve several tokenizers: its word cache empties itself when the tokenizer changes.
  struct Scratch {
    std::vector<char32_t> code_points;  ///< The decoded text.
    std::vector<Symbol> symbols;        ///< The word being merged.
    std::vector<QueuedMerge> queue;     ///< The merge priority queue (a binary heap).
    std::string word;                   ///< A pre-token in byte-level characters (ignore_merges).
    std::vector<std::uint32_t> ids;     ///< The word's initial symbols, then its passes' result.
    std::vector<std::uint16_t> narrow_ids;  ///< The passes' ids in 16 bits, where they fit.
    std::vector<std::uint32_t> results; ///< Per symbol: the token its pair with the next makes.
    detail::MinTree pair_tree;          ///< Per symbol: (rank << 32 | position) of that pair.
    detail::WordCache cache;            ///< Recently encoded words and their ids.

    /// Forgets the cached words (the ids are the same with or without them).
    void clear_cache() noexcept { cache.clear(); }
  };

  /// An empty tokenizer (no vocabulary); every encode gives no ids.
  BpeTokenizer() { finish(); }

  /// Builds a tokenizer from tokenizer.json content; `source` names the file in errors.
  /// Throws core::FileError(source, field, message) for anything malformed or unsupported.
  [[nodiscard]] static BpeTokenizer from_json(const nlohmann::json& tokenizer_json, const std::string& source) {
    return parse(tokenizer_json, source);
  }

  /// Loads a tokenizer.json file; throws core::FileError naming the file and field.
  [[nodiscard]] static BpeTokenizer load(const std::filesystem::path& tokenizer_json_file) {
    return from_json(core::read_json_file(tokenizer_json_file), tokenizer_json_file.string());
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
    t.tokens_ = std::move(vocab);
    t.options_ = options;
    t.index_vocab(error, "vocab");
    for (std::size_t i = 0; i < merges.size(); ++i) {
      t.add_merge(merges[i].first, merges[i].second, error, "merges[" + std::to_string(i) + "]");
    }
    t.finish_options(error);
    t.finish();
    return t;
  }

  /// The tokenizer as a Hugging Face tokenizer.json document, loadable by Hugging Face.
  [[nodiscard]] nlohmann::json to_json() const {
    using nlohmann::json;
    const auto byte_level = [&] {
      return json{{"type", "ByteLevel"},
                  {"add_prefix_space", options_.byte_level.add_prefix_space},
                  {"trim_offsets", options_.byte_level.trim_offsets},
                  {"use_regex", options_.byte_level.use_regex}};
    };
    json vocab = json::object();
    for (std::size_t i = 0; i < tokens_.size(); ++i) vocab[tokens_[i]] = i;
    json merges = json::array();
    for (const MergeRule& m : merges_) merges.push_back(json::array({tokens_[m.left], tokens_[m.right]}));
    json model{{"type", "BPE"},
               {"dropout", nullptr},
               {"unk_token", options_.unk_token ? json(*options_.unk_token) : json(nullptr)},
               {"continuing_subword_prefix", nullptr},
               {"end_of_word_suffix", nullptr},
               {"fuse_unk", options_.fuse_unk},
               {"byte_fallback", options_.byte_fallback},
               {"ignore_merges", options_.ignore_merges},
               {"vocab", std::move(vocab)},
               {"merges", std::move(merges)}};
    return json{{"version", "1.0"},
                {"truncation", nullptr},
                {"padding", nullptr},
                {"added_tokens", json::array()},
                {"normalizer", nullptr},
                {"pre_tokenizer", byte_level()},
                {"post_processor", options_.byte_level_post_processor ? byte_level() : json(nullptr)},
                {"decoder", byte_level()},
                {"model", std::move(model)}};
  }

  /// Writes to_json() to a file atomically.
  void save(const std::filesystem::path& tokenizer_json_file) const {
    core::write_json_file(tokenizer_json_file, to_json());
  }

  /// The number of tokens (ids are 0 .. vocab_size() - 1).
  [[nodiscard]] std::size_t vocab_size() const noexcept { return tokens_.size(); }

  /// The id of a token, or nullopt.
  [[nodiscard]] std::optional<core::TokenId> token_to_id(std::string_view token) const {
    const auto it = vocab_.find(token);
    if (it == vocab_.end()) return std::nullopt;
    return it->second;
  }

  /// The token of an id; precondition: id < vocab_size().
  [[nodiscard]] const std::string& id_to_token(core::TokenId id) const {
    LRFT_ASSERT(id >= 0 && static_cast<std::size_t>(id) < tokens_.size(), "id_to_token: id out of range");
    return tokens_[static_cast<std::size_t>(id)];
  }

  /// Every token, index = id.
  [[nodiscard]] const std::vector<std::string>& vocab() const noexcept { return tokens_; }

  /// The merges in rank order, as token pairs (a pair listed twice keeps its later rank).
  [[nodiscard]] std::vector<std::pair<std::string, std::string>> merges() const {
    std::vector<std::pair<std::string, std::string>> out;
    out.reserve(merges_.size());
    for (const MergeRule& m : merges_) out.emplace_back(tokens_[m.left], tokens_[m.right]);
    return out;
  }

  /// The model and pipeline options.
  [[nodiscard]] const BpeModelOptions& options() const noexcept { return options_; }

  /// Whether every merge's parts are produced only by merges of lower rank (true of every
  /// trained vocabulary); such tokenizers take a long word's lowest ranks in whole-word passes
  /// and start characters from their tokens (see character_token).
  [[nodiscard]] bool monotone_merges() const noexcept { return monotone_; }

  /// The token that character `cp`'s bytes merge into in every word, when there is one and the
  /// encoder starts from it (monotone merges, cp in the basic multilingual plane, and no merge
  /// can join one of its bytes to a neighbour first); std::nullopt otherwise, where encoding
  /// starts from the character's bytes.
  [[nodiscard]] std::optional<core::TokenId> character_token(char32_t cp) const noexcept {
    if (cp >= char_ids_.size() || char_ids_[cp] < 0) return std::nullopt;
    return char_ids_[cp];
  }

  /// Encodes UTF-8 text exactly as Hugging Face does (invalid UTF-8 reads as U+FFFD, as a
  /// JavaScript or Python string reaching Hugging Face would); clears `out` first; no
  /// allocation in the steady state when `scratch` is reused.
  void encode(std::string_view utf8_text, core::TokenIds& out, Scratch& scratch) const {
    out.clear();
    auto& cps = scratch.code_points;
    cps.clear();
    if (utf8_text.empty()) return;
    if (options_.byte_level.add_prefix_space && utf8_text.front() != ' ') cps.push_back(U' ');
    detail::decode_utf8(utf8_text, cps);
    encode_pieces(cps, out, scratch);
  }

  /// Encodes a text given as code points: the same ids as encode() of their UTF-8 (a value that
  /// is not a Unicode scalar value takes that text path, where it reads as U+FFFD), without
  /// building the text. Clears `out` first; no allocation in the steady state.
  void encode_code_points(std::span<const char32_t> code_points, core::TokenIds& out, Scratch& scratch) const {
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
    if (options_.byte_level.add_prefix_space && code_points.front() != U' ') {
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
    const auto size = static_cast<std::int64_t>(tokens_.size());
    for (std::size_t k = 0; k < ids.size(); ++k) {
      const core::TokenId id = ids[k];
      if (id < 0 || id >= size) {
        return core::fail(core::Errc::id_out_of_range,
                          "token id " + std::to_string(id) + " at position " + std::to_string(k) +
                              " is outside the vocabulary [0, " + std::to_string(size) + ")");
      }
      const auto i = static_cast<std::size_t>(id);
      bytes.append(decoded_, decoded_offsets_[i], decoded_offsets_[i + 1] - decoded_offsets_[i]);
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
  struct MergeRule {
    std::uint32_t left;
    std::uint32_t right;
    std::uint32_t result;
  };
  struct StringHash {
    using is_transparent = void;
    std::size_t operator()(std::string_view s) const noexcept { return std::hash<std::string_view>{}(s); }
  };
  using ErrorFn = std::function<void(const std::string& field, const std::string& message)>;

  // --- encoding -------------------------------------------------------------------------

  void encode_pieces(std::span<const char32_t> all, core::TokenIds& out, Scratch& scratch) const {
    scratch.cache.bind(instance_.value());
    split_gpt2(all, options_.byte_level.use_regex, [&](std::size_t begin, std::size_t end) {
      encode_word(all.subspan(begin, end - begin), out, scratch);
    });
  }

  // One pre-token: from the word cache, or merged and then cached.
  void encode_word(std::span<const char32_t> cps, core::TokenIds& out, Scratch& scratch) const {
    if (cps.size() > detail::WordCache::kMaxWordLength) {
      merge_word(cps, out, scratch);
      return;
    }
    const std::uint64_t hash = detail::WordCache::hash(cps);
    if (std::span<const core::TokenId> hit; scratch.cache.find(cps, hash, hit)) {
      out.insert(out.end(), hit.begin(), hit.end());
      return;
    }
    const std::size_t start = out.size();
    merge_word(cps, out, scratch);
    scratch.cache.insert(cps, hash, std::span<const core::TokenId>(out).subspan(start));
  }

  void merge_word(std::span<const char32_t> cps, core::TokenIds& out, Scratch& scratch) const {
    if (options_.ignore_merges) {
      scratch.word.clear();
      append_byte_level(cps, scratch.word);
      if (const auto it = vocab_.find(std::string_view(scratch.word)); it != vocab_.end()) {
        out.push_back(it->second);
        return;
      }
    }
    // The word's initial symbols, as ids: one per byte-level character (or its token, see
    // starting_token), unknowns and byte fallbacks.
    auto& ids = scratch.ids;
    // First the leading characters that start as one token whatever their neighbours (all of a
    // FAST string's, as a rule): one table read each.
    ids.resize(cps.size());
    std::size_t i = 0;
    for (const std::size_t known = char_ids_.size(); i < cps.size(); ++i) {
      const char32_t cp = cps[i];
      if (cp >= known || char_ids_[cp] < 0) break;
      ids[i] = static_cast<std::uint32_t>(char_ids_[cp]);
    }
    ids.resize(i);
    // A pending unknown (model.rs's `unk`), flushed before the next known character or at the
    // end; with fuse_unk, consecutive unknowns stay one.
    bool pending = false;
    bool all_bytes = true;  // every symbol is a byte-level character's token (no unk, no fallback)
    bool lone_lead = false;  // a symbol is the lead byte of a two-byte character on its own
    char buf[4];
    // The last byte of the previous character while it is a known byte (kNoByte at the start,
    // kUnknownByte after a character whose last byte is not in the vocabulary).
    std::int32_t last_byte = kNoByte;
    if (i > 0) last_byte = detail::last_utf8_byte(cps[i - 1]);
    for (; i < cps.size(); ++i) {
      const char32_t cp = cps[i];
      // A character whose bytes merge into one token here starts as that token (see
      // build_char_ids): the merges it skips are the ones its bytes would take anyway.
      if (const auto id = starting_token(cp, last_byte, i + 1 < cps.size() ? cps[i + 1] : kNoNext); id >= 0) {
        if (pending) ids.push_back(static_cast<std::uint32_t>(*unk_id_));
        pending = false;
        ids.push_back(static_cast<std::uint32_t>(id));
        last_byte = detail::last_utf8_byte(cp);
        continue;
      }
      const std::size_t n = detail::encode_utf8(cp, buf);
      const auto final_byte = static_cast<std::uint8_t>(buf[n - 1]);
      last_byte = byte_ids_[final_byte] >= 0 ? static_cast<std::int32_t>(final_byte) : kUnknownByte;
      for (std::size_t k = 0; k < n; ++k) {
        const auto b = static_cast<std::uint8_t>(buf[k]);
        const core::TokenId id = byte_ids_[b];
        if (id >= 0) {
          if (pending) ids.push_back(static_cast<std::uint32_t>(*unk_id_));
          pending = false;
          ids.push_back(static_cast<std::uint32_t>(id));
          lone_lead |= detail::is_two_byte_lead(b);
          continue;
        }
        if (options_.byte_fallback && fallback_count_[b] > 0) {
          all_bytes = false;
          for (std::uint8_t f = 0; f < fallback_count_[b]; ++f) {
            ids.push_back(static_cast<std::uint32_t>(fallback_ids_[b][f]));
          }
          continue;
        }
        if (!unk_id_) continue;  // no unk token: the character is dropped silently
        all_bytes = false;
        if (!(pending && options_.fuse_unk)) {
          if (pending) ids.push_back(static_cast<std::uint32_t>(*unk_id_));
          pending = true;
        }
      }
    }
    if (pending) ids.push_back(static_cast<std::uint32_t>(*unk_id_));
    if (ids.size() >= 2 && all_bytes) {
      merge_bytes(scratch, lone_lead);
    } else {
      to_symbols(ids, scratch.symbols);
      if (ids.size() >= 2) merge_all(scratch.symbols, scratch.queue);
    }
    for (const Symbol& s : scratch.symbols) {
      if (s.len != 0) out.push_back(static_cast<core::TokenId>(s.id));
    }
  }

  // The linked symbols of a word's ids, each covering one initial symbol.
  static void to_symbols(std::span<const std::uint32_t> ids, std::vector<Symbol>& symbols) {
    symbols.resize(ids.size());
    const auto n = static_cast<std::int32_t>(ids.size());
    for (std::int32_t i = 0; i < n; ++i) {
      symbols[static_cast<std::size_t>(i)] = Symbol{ids[static_cast<std::size_t>(i)], i - 1, i + 1 < n ? i + 1 : -1, 1};
    }
  }

  // word.rs merge_all without dropout: a min-queue on (rank, pos).
  void merge_all(std::vector<Symbol>& symbols, std::vector<QueuedMerge>& queue) const {
    const auto later = [](const QueuedMerge& a, const QueuedMerge& b) {
      return a.rank != b.rank ? a.rank > b.rank : a.pos > b.pos;
    };
    queue.clear();
    for (std::size_t i = 0; i + 1 < symbols.size(); ++i) {
      if (const auto* m = pairs_.find(symbols[i].id, symbols[i + 1].id)) {
        queue.push_back(QueuedMerge{m->rank, static_cast<std::uint32_t>(i), m->id});
      }
    }
    std::make_heap(queue.begin(), queue.end(), later);
    const auto push = [&](QueuedMerge m) {
      queue.push_back(m);
      std::push_heap(queue.begin(), queue.end(), later);
    };
    while (!queue.empty()) {
      std::pop_heap(queue.begin(), queue.end(), later);
      const QueuedMerge top = queue.back();
      queue.pop_back();
      Symbol& left = symbols[top.pos];
      if (left.len == 0 || left.next == -1) continue;
      const auto right_pos = static_cast<std::size_t>(left.next);
      const Symbol right = symbols[right_pos];
      const auto* current = pairs_.find(left.id, right.id);
      if (current == nullptr || current->id != top.new_id) continue;  // an expired entry
      left.id = top.new_id;
      left.len += right.len;
      left.next = right.next;
      symbols[right_pos].len = 0;
      if (right.next >= 0) symbols[static_cast<std::size_t>(right.next)].prev = static_cast<std::int32_t>(top.pos);
      const Symbol merged = symbols[top.pos];
      if (merged.prev >= 0) {
        const auto prev = static_cast<std::size_t>(merged.prev);
        if (const auto* m = pairs_.find(symbols[prev].id, merged.id)) {
          push(QueuedMerge{m->rank, static_cast<std::uint32_t>(prev), m->id});
        }
      }
      if (merged.next >= 0) {
        if (const auto* m = pairs_.find(merged.id, symbols[static_cast<std::size_t>(merged.next)].id)) {
          push(QueuedMerge{m->rank, top.pos, m->id});
        }
      }
    }
  }

  // The first ranks of a long word by plain passes over its ids, for monotone merges: rank by
  // rank from 0, every occurrence of the rank's pair left to right. A merge of rank r then only
  // creates pairs of higher rank, so this is the order in which merge_all would merge them. In
  // FAST strings the lowest ranks are the pairs of the most common coefficients (runs of zeros
  // first), which make up most of a long word's merges, and a pass over a compact array costs
  // far less per merge than the min-tree. Stops once the passes merge too few pairs on average;
  // leaves `ids` as the merged word.
  void merge_lowest_ranks(std::vector<std::uint32_t>& ids, std::vector<std::uint16_t>& narrow, bool lone_lead) const {
    if (ids.size() < kPassWordLength) return;
#if defined(LRFT_DETAIL_MERGE_PASS16)
    // Ids below 0xFFFF fit 16 bits, with 0xFFFF left for the sentinel: twice as many per
    // instruction.
    if (tokens_.size() < 0xFFFF) {
      narrow.resize(ids.size() + 1);
      std::transform(ids.begin(), ids.end(), narrow.begin(), [](std::uint32_t id) { return static_cast<std::uint16_t>(id); });
      const std::size_t n = run_passes(narrow, ids.size(), lone_lead);
      std::copy(narrow.begin(), narrow.begin() + static_cast<std::ptrdiff_t>(n), ids.begin());
      ids.resize(n);
      return;
    }
#else
    (void)narrow;
#endif
    ids.push_back(0);
    ids.resize(run_passes(ids, ids.size() - 1, lone_lead));
  }

  // The passes of merge_lowest_ranks on ids[0, n) (ids[n] is there for the sentinel); returns
  // the merged length.
  template <typename Id>
  std::size_t run_passes(std::vector<Id>& ids, std::size_t n, bool lone_lead) const {
    constexpr auto kSentinel = std::numeric_limits<Id>::max();  // no pair ends past the word
    ids[n] = kSentinel;
    std::uint32_t rank = 0;
    // Merges of about the last kPassWindow passes (a decaying sum), starting at the threshold:
    // the passes go on from the first while they merge at least kPassYield pairs on average.
    // (With 3 times that in credit, which FAST+ strings needed before the passes skipped the
    // characters' own byte merges, the 10 x 7 encode took 10 % longer.)
    std::size_t recent = kPassWindow * kPassYield;
    while (rank < merges_.size() && n >= 2) {
      // Without a lone lead byte in the word, the merges that need one find nothing (in FAST+
      // strings the lowest ranks are characters' own byte merges, done by starting_token).
      if (!lone_lead && needs_lead_byte_[rank]) {
        ++rank;
        continue;
      }
      const MergeRule& rule = merges_[rank++];
      const std::size_t w = detail::merge_pass(static_cast<Id>(rule.left), static_cast<Id>(rule.right),
                                               static_cast<Id>(rule.result), ids.data(), n);
      ids[w] = kSentinel;
      const std::size_t merged = n - w;
      n = w;
      recent = recent - recent / kPassWindow + merged;
      if (recent < kPassWindow * kPassYield) break;
    }
    return n;
  }

  // The same merges as merge_all for a word whose symbols are all byte-level characters'
  // tokens: each such token is the text of the bytes it covers, and symbols only grow, so a
  // queued merge of merge_all that still produces its token is one whose pair is unchanged, and
  // merge_all applies, each time, the current pair of lowest (rank, position). Here that pair is
  // the smallest key of a min-tree with one key per symbol, (rank << 32 | position) of the pair
  // starting there or none, kept current as each merge changes the pairs beside it: no expired
  // entries, O(log n) per merge. (Positions fit the low 32 bits: a word of 2^32 symbols would
  // need 64 GiB of them.) With monotone merges, a long word's lowest ranks go first in
  // whole-word passes (merge_lowest_ranks).
  void merge_bytes(Scratch& scratch, bool lone_lead) const {
    if (monotone_) merge_lowest_ranks(scratch.ids, scratch.narrow_ids, lone_lead);
    const auto& ids = scratch.ids;
    auto& symbols = scratch.symbols;
    to_symbols(ids, symbols);
    auto& results = scratch.results;
    results.resize(ids.size());
    detail::MinTree& tree = scratch.pair_tree;
    const auto key = [&](std::uint32_t left, std::uint32_t right, std::size_t pos) {
      const auto* m = pairs_.find(left, right);
      if (m == nullptr) return detail::MinTree::kEmpty;
      results[pos] = m->id;
      return std::uint64_t{m->rank} << 32 | pos;
    };
    const std::span<std::uint64_t> keys = tree.assign(ids.size());
    for (std::size_t i = 0; i + 1 < ids.size(); ++i) keys[i] = key(ids[i], ids[i + 1], i);
    tree.build();
    for (std::uint64_t top = tree.min(); top != detail::MinTree::kEmpty; top = tree.min()) {
      const auto pos = static_cast<std::size_t>(top & 0xFFFFFFFFu);
      Symbol& left = symbols[pos];
      const auto right_pos = static_cast<std::size_t>(left.next);
      const Symbol right = symbols[right_pos];
      left.id = results[pos];
      left.len += right.len;
      left.next = right.next;
      symbols[right_pos].len = 0;
      tree.set(right_pos, detail::MinTree::kEmpty);
      if (right.next >= 0) {
        const auto next = static_cast<std::size_t>(right.next);
        symbols[next].prev = static_cast<std::int32_t>(pos);
        tree.set(pos, key(left.id, symbols[next].id, pos));
      } else {
        tree.set(pos, detail::MinTree::kEmpty);
      }
      if (left.prev >= 0) {
        const auto prev = static_cast<std::size_t>(left.prev);
        tree.set(prev, key(symbols[prev].id, left.id, prev));
      }
    }
  }

  // --- building -------------------------------------------------------------------------

  // Indexes tokens_ into vocab_; duplicate tokens are an error.
  void index_vocab(const ErrorFn& error, const std::string& field) {
    if (tokens_.size() > static_cast<std::size_t>(std::numeric_limits<core::TokenId>::max())) {
      error(field, "too many tokens");
    }
    vocab_.clear();
    vocab_.reserve(tokens_.size());
    for (std::size_t i = 0; i < tokens_.size(); ++i) {
      if (!vocab_.emplace(tokens_[i], static_cast<core::TokenId>(i)).second) {
        error(field, "token \"" + tokens_[i] + "\" appears twice");
      }
    }
  }

  // Adds one merge (rank = number of merges so far, as model.rs enumerates them).
  void add_merge(const std::string& left, const std::string& right, const ErrorFn& error,
                 const std::string& field) {
    const auto a = token_to_id(left);
    if (!a) error(field, "merge part \"" + left + "\" is not in the vocabulary");
    const auto b = token_to_id(right);
    if (!b) error(field, "merge part \"" + right + "\" is not in the vocabulary");
    const auto c = token_to_id(left + right);
    if (!c) error(field, "merge result \"" + left + right + "\" is not in the vocabulary");
    raw_merges_.push_back(MergeRule{static_cast<std::uint32_t>(*a), static_cast<std::uint32_t>(*b),
                                    static_cast<std::uint32_t>(*c)});
  }

  void finish_options(const ErrorFn& error) {
    unk_id_.reset();
    if (options_.unk_token) {
      unk_id_ = token_to_id(*options_.unk_token);
      if (!unk_id_) error("model.unk_token", "\"" + *options_.unk_token + "\" is not in the vocabulary");
    }
  }

  // Builds the merge map (a pair listed twice keeps its later rank and result, as collecting
  // into model.rs's HashMap does), the byte tables and the decoder's bytes.
  void finish() {
    pairs_.reset(raw_merges_.size());
    for (std::size_t i = 0; i < raw_merges_.size(); ++i) {
      const MergeRule& m = raw_merges_[i];
      pairs_.insert_or_assign(m.left, m.right, detail::MergeValue{static_cast<std::uint32_t>(i), m.result});
    }
    merges_.clear();
    for (std::size_t i = 0; i < raw_merges_.size(); ++i) {
      const MergeRule& m = raw_merges_[i];
      if (pairs_.find(m.left, m.right)->rank == i) merges_.push_back(m);
    }
    // Renumber so that ranks are the positions in merges_ (same relative order).
    pairs_.reset(merges_.size());
    for (std::size_t i = 0; i < merges_.size(); ++i) {
      pairs_.insert_or_assign(merges_[i].left, merges_[i].right,
                              detail::MergeValue{static_cast<std::uint32_t>(i), merges_[i].result});
    }
    raw_merges_ = merges_;
    // Monotone: every merge's parts are produced only by merges of lower rank (or by none).
    std::vector<std::int64_t> made_by(tokens_.size(), -1);
    for (std::size_t i = 0; i < merges_.size(); ++i) {
      made_by[merges_[i].result] = std::max(made_by[merges_[i].result], static_cast<std::int64_t>(i));
    }
    monotone_ = true;
    for (std::size_t i = 0; i < merges_.size(); ++i) {
      const auto rank = static_cast<std::int64_t>(i);
      if (made_by[merges_[i].left] >= rank || made_by[merges_[i].right] >= rank) monotone_ = false;
    }
    instance_.renew();
    std::string text;
    for (int b = 0; b < 256; ++b) {
      text.clear();
      detail::append_utf8(byte_to_char(static_cast<std::uint8_t>(b)), text);
      const auto id = token_to_id(text);
      byte_ids_[static_cast<std::size_t>(b)] = id ? *id : -1;
      fallback_count_[static_cast<std::size_t>(b)] = 0;
      std::array<core::TokenId, 2> ids{};
      bool all = true;
      for (std::size_t k = 0; k < text.size(); ++k) {
        static constexpr char kHex[] = "0123456789ABCDEF";
        const auto v = static_cast<std::uint8_t>(text[k]);
        const std::string code = std::string("<0x") + kHex[v >> 4] + kHex[v & 15] + ">";
        const auto f = token_to_id(code);
        if (!f) {
          all = false;
          break;
        }
        ids[k] = *f;
      }
      if (all) {
        fallback_ids_[static_cast<std::size_t>(b)] = ids;
        fallback_count_[static_cast<std::size_t>(b)] = static_cast<std::uint8_t>(text.size());
      }
    }
    std::vector<std::uint8_t> lead_token(tokens_.size(), 0);
    for (std::size_t b = 0; b < 256; ++b) {
      if (detail::is_two_byte_lead(static_cast<std::uint8_t>(b)) && byte_ids_[b] >= 0) {
        lead_token[static_cast<std::size_t>(byte_ids_[b])] = 1;
      }
    }
    needs_lead_byte_.resize(merges_.size());
    for (std::size_t r = 0; r < merges_.size(); ++r) {
      needs_lead_byte_[r] = lead_token[merges_[r].left] | lead_token[merges_[r].right];
    }
    decoded_.clear();
    decoded_offsets_.assign(1, 0);
    for (const std::string& token : tokens_) {
      append_byte_level_decoded(token, decoded_);
      decoded_offsets_.push_back(decoded_.size());
    }
    build_char_ids();
  }

  static constexpr std::size_t kPassWordLength = 16;   // words from here start with passes
  static constexpr std::size_t kPassYield = 2;         // passes go on while they merge this many pairs
  static constexpr std::size_t kPassWindow = 16;       // on average over about this many passes
  static constexpr std::int32_t kNoByte = -1;
  static constexpr std::int32_t kUnknownByte = -2;
  static constexpr char32_t kNoNext = 0x110000;  // past the last code point: no next character

  // The token character `cp` starts as, or -1 for its bytes: its context-free token
  // (char_ids_), or for a two-byte character whose bytes merge directly (pair_chars_) the
  // result of that merge when neither neighbour can take one of its bytes at a lower rank:
  // no merge below the pair's rank joins a left part ending in the previous character's last
  // byte to the lead byte, or the trailing byte to a right part starting with the next
  // character's first byte (outward_left_, outward_right_; an unknown neighbouring byte counts
  // as a possible taker, the start or end of the word as none).
  [[nodiscard]] core::TokenId starting_token(char32_t cp, std::int32_t last_byte, char32_t next) const noexcept {
    if (cp < char_ids_.size() && char_ids_[cp] >= 0) return char_ids_[cp];
    if (cp < 0x80 || cp >= pair_chars_.size()) return -1;
    const PairChar& pc = pair_chars_[cp];
    if (pc.id < 0 || last_byte == kUnknownByte) return -1;
    const auto lead = static_cast<std::uint32_t>(0xC0 | (cp >> 6));
    const auto trail = static_cast<std::uint32_t>(0x80 | (cp & 0x3F));
    if (last_byte != kNoByte) {
      if (const auto* m = outward_left_.find(lead, static_cast<std::uint32_t>(last_byte)); m && m->rank <= pc.rank) return -1;
    }
    if (next != kNoNext) {
      char buf[4];
      (void)detail::encode_utf8(next, buf);
      const auto first = static_cast<std::uint8_t>(buf[0]);
      if (byte_ids_[first] < 0) return -1;
      if (const auto* m = outward_right_.find(trail, first); m && m->rank <= pc.rank) return -1;
    }
    return pc.id;
  }

  // Fills char_ids_: for each code point below kCharTableEnd, the token its UTF-8 bytes become
  // in every context, or -1. With monotone merges that is the token the character alone merges
  // into, provided its boundary symbols cannot merge outward first: while the character is
  // being merged, no merge of rank at or below the next internal merge's rank may take its
  // first symbol as a right part or its last symbol as a left part. Then, in any word, the
  // character's bytes are merged by exactly the internal merges, at their ranks (no other merge
  // touches them before), and every merge that involves the resulting token has a higher rank
  // (monotone), so starting from that token changes nothing else. The table ends after the
  // last code point that has an entry.
  void build_char_ids() {
    char_ids_.clear();
    if (!monotone_) return;
    constexpr std::uint32_t kNever = std::numeric_limits<std::uint32_t>::max();
    std::vector<std::uint32_t> first_as_left(tokens_.size(), kNever);
    std::vector<std::uint32_t> first_as_right(tokens_.size(), kNever);
    for (std::size_t i = merges_.size(); i-- > 0;) {
      first_as_left[merges_[i].left] = static_cast<std::uint32_t>(i);
      first_as_right[merges_[i].right] = static_cast<std::uint32_t>(i);
    }
    std::vector<core::TokenId> ids(kCharTableEnd, -1);
    std::size_t end = 0;
    char buf[4];
    for (char32_t cp = 0; cp < kCharTableEnd; ++cp) {
      if (cp >= 0xD800 && cp <= 0xDFFF) continue;
      std::array<std::uint32_t, 4> sym{};
      std::size_t count = 0;
      const std::size_t n = detail::encode_utf8(cp, buf);
      for (std::size_t k = 0; k < n; ++k) {
        const core::TokenId id = byte_ids_[static_cast<std::uint8_t>(buf[k])];
        if (id < 0) break;
        sym[count++] = static_cast<std::uint32_t>(id);
      }
      if (count != n) continue;
      bool context_free = true;
      while (count > 1 && context_free) {
        std::size_t at = count;
        detail::MergeValue best{kNever, 0};
        for (std::size_t j = 0; j + 1 < count; ++j) {
          if (const auto* m = pairs_.find(sym[j], sym[j + 1]); m && m->rank < best.rank) {
            best = *m;
            at = j;
          }
        }
        if (at == count || first_as_right[sym[0]] <= best.rank || first_as_left[sym[count - 1]] <= best.rank) {
          context_free = false;
          break;
        }
        sym[at] = best.id;
        std::copy(sym.begin() + static_cast<std::ptrdiff_t>(at) + 2, sym.begin() + static_cast<std::ptrdiff_t>(count),
                  sym.begin() + static_cast<std::ptrdiff_t>(at) + 1);
        --count;
      }
      if (!context_free) continue;
      ids[cp] = static_cast<core::TokenId>(sym[0]);
      end = static_cast<std::size_t>(cp) + 1;
    }
    ids.resize(end);
    char_ids_ = std::move(ids);
    build_pair_chars();
  }

  // Fills pair_chars_ (two-byte characters without a context-free token whose two byte tokens
  // merge directly: the merge's result and rank) and the outward tables that starting_token
  // consults, keyed (byte of the character, byte of the neighbour) -> the lowest rank of a merge
  // that takes the character's byte token with a neighbour's token ending (left) or starting
  // (right) with that byte.
  void build_pair_chars() {
    pair_chars_.clear();
    std::vector<std::int32_t> byte_of_token(tokens_.size(), -1);
    for (int b = 0; b < 256; ++b) {
      if (byte_ids_[static_cast<std::size_t>(b)] >= 0) byte_of_token[static_cast<std::size_t>(byte_ids_[static_cast<std::size_t>(b)])] = b;
    }
    std::vector<PairChar> table(0x800);
    bool any = false;
    for (char32_t cp = 0x80; cp < 0x800; ++cp) {
      if (cp < char_ids_.size() && char_ids_[cp] >= 0) continue;
      const core::TokenId lead = byte_ids_[0xC0 | (cp >> 6)];
      const core::TokenId trail = byte_ids_[0x80 | (cp & 0x3F)];
      if (lead < 0 || trail < 0) continue;
      if (const auto* m = pairs_.find(static_cast<std::uint32_t>(lead), static_cast<std::uint32_t>(trail))) {
        // Only the neighbours can stop it: nothing inside the character merges first.
        table[cp] = PairChar{static_cast<core::TokenId>(m->id), m->rank};
        any = true;
      }
    }
    if (!any) return;
    pair_chars_ = std::move(table);
    const auto token_bytes = [&](std::uint32_t id) {
      return std::string_view(decoded_).substr(decoded_offsets_[id], decoded_offsets_[id + 1] - decoded_offsets_[id]);
    };
    const auto lower = [](detail::PairMap& map, std::uint32_t a, std::uint32_t b, std::uint32_t rank) {
      if (const auto* m = map.find(a, b); m && m->rank <= rank) return;
      map.insert_or_assign(a, b, detail::MergeValue{rank, 0});
    };
    outward_left_.reset(merges_.size());
    outward_right_.reset(merges_.size());
    for (std::size_t i = 0; i < merges_.size(); ++i) {
      const MergeRule& m = merges_[i];
      const auto rank = static_cast<std::uint32_t>(i);
      if (const std::int32_t b = byte_of_token[m.right]; b >= 0) {
        const std::string_view left = token_bytes(m.left);
        if (!left.empty()) lower(outward_left_, static_cast<std::uint32_t>(b), static_cast<std::uint8_t>(left.back()), rank);
      }
      if (const std::int32_t b = byte_of_token[m.left]; b >= 0) {
        const std::string_view right = token_bytes(m.right);
        if (!right.empty()) lower(outward_right_, static_cast<std::uint32_t>(b), static_cast<std::uint8_t>(right.front()), rank);
      }
    }
  }

  // --- tokenizer.json -------------------------------------------------------------------

  static void expect_null_or_absent(core::JsonObjectReader& r, std::string_view key, std::string_view what) {
    if (r.contains(key) && !r.at(key).is_null()) {
      throw core::FileError(r.file(), r.field_path(key), std::string(what) + " is not supported (expected null)");
    }
    r.ignore({key});
  }

  static std::string type_of(core::JsonObjectReader& r) { return r.required<std::string>("type"); }

  static ByteLevelOptions parse_byte_level(core::JsonObjectReader& r) {
    ByteLevelOptions o;
    o.add_prefix_space = r.required<bool>("add_prefix_space");
    o.trim_offsets = r.required<bool>("trim_offsets");
    o.use_regex = r.get<bool>("use_regex", true);
    return o;
  }

  static ByteLevelOptions parse_pre_tokenizer(const nlohmann::json& value, const std::string& file) {
    if (value.is_null()) throw core::FileError(file, "pre_tokenizer", "missing: a ByteLevel pre-tokenizer is required");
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
    throw core::FileError(file, "pre_tokenizer.type", "unsupported pre-tokenizer \"" + type + "\" (only ByteLevel)");
  }

  static BpeTokenizer parse(const nlohmann::json& doc, const std::string& file) {
    core::JsonObjectReader top(doc, file);
    BpeTokenizer t;
    const auto error = [&file](const std::string& field, const std::string& message) {
      throw core::FileError(file, field, message);
    };
    if (top.contains("version")) (void)top.required<std::string>("version");
    expect_null_or_absent(top, "truncation", "truncation");
    expect_null_or_absent(top, "padding", "padding");
    expect_null_or_absent(top, "normalizer", "a normalizer");
    if (top.contains("added_tokens")) {
      const auto& added = top.at("added_tokens");
      if (!added.is_array()) error("added_tokens", "expected an array, got " + core::describe_json(added));
      if (!added.empty()) error("added_tokens", "added tokens are not supported (expected [])");
    }
    if (!top.contains("pre_tokenizer")) error("pre_tokenizer", "missing");
    t.options_.byte_level = parse_pre_tokenizer(top.at("pre_tokenizer"), file);
    if (top.contains("post_processor") && !top.at("post_processor").is_null()) {
      core::JsonObjectReader post(top.at("post_processor"), file, "post_processor");
      const std::string type = type_of(post);
      if (type != "ByteLevel") error("post_processor.type", "unsupported post-processor \"" + type + "\" (only ByteLevel or null)");
      t.options_.byte_level_post_processor = true;
    }
    if (!top.contains("decoder") || top.at("decoder").is_null()) error("decoder", "missing: a ByteLevel decoder is required");
    {
      core::JsonObjectReader dec(top.at("decoder"), file, "decoder");
      const std::string type = type_of(dec);
      if (type != "ByteLevel") error("decoder.type", "unsupported decoder \"" + type + "\" (only ByteLevel)");
    }
    core::JsonObjectReader model(top.at("model"), file, "model");
    const std::string type = type_of(model);
    if (type != "BPE") error("model.type", "unsupported model \"" + type + "\" (only BPE)");
    if (const auto dropout = model.maybe<double>("dropout"); dropout && *dropout != 0.0) {
      error("model.dropout", "dropout " + std::to_string(*dropout) + " makes encoding random; only null or 0 is supported");
    }
    t.options_.unk_token = model.maybe<std::string>("unk_token");
    for (const char* key : {"continuing_subword_prefix", "end_of_word_suffix"}) {
      if (const auto v = model.maybe<std::string>(key); v && !v->empty()) {
        error(std::string("model.") + key, "\"" + *v + "\" is not supported (only null or \"\")");
      }
    }
    t.options_.fuse_unk = model.get<bool>("fuse_unk", false);
    t.options_.byte_fallback = model.get<bool>("byte_fallback", false);
    t.options_.ignore_merges = model.get<bool>("ignore_merges", false);

    const auto& vocab = model.at("vocab");
    if (!vocab.is_object()) error("model.vocab", "expected an object, got " + core::describe_json(vocab));
    t.tokens_.assign(vocab.size(), std::string());
    std::vector<bool> seen(vocab.size(), false);
    for (const auto& item : vocab.items()) {
      const std::string field = "model.vocab[\"" + item.key() + "\"]";
      const auto id = model.convert<std::int64_t>(item.value(), field);
      if (id < 0 || static_cast<std::uint64_t>(id) >= vocab.size()) {
        error(field, "id " + std::to_string(id) + " is outside [0, " + std::to_string(vocab.size()) +
                         "): ids must be dense");
      }
      const auto i = static_cast<std::size_t>(id);
      if (seen[i]) error(field, "id " + std::to_string(id) + " is used twice (by \"" + t.tokens_[i] + "\")");
      seen[i] = true;
      t.tokens_[i] = item.key();
    }
    t.index_vocab(error, "model.vocab");

    const auto& merges = model.at("merges");
    if (!merges.is_array()) error("model.merges", "expected an array, got " + core::describe_json(merges));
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
        error(field, "expected \"left right\" or [\"left\", \"right\"], got " + core::describe_json(m));
      }
    }
    t.finish_options(error);
    t.finish();
    return t;
  }

  std::vector<std::string> tokens_;
  std::unordered_map<std::string, core::TokenId, StringHash, std::equal_to<>> vocab_;
  std::vector<MergeRule> raw_merges_;
  std::vector<MergeRule> merges_;
  detail::PairMap pairs_;
  BpeModelOptions options_;
  std::optional<core::TokenId> unk_id_;
  std::array<core::TokenId, 256> byte_ids_{};
  std::array<std::array<core::TokenId, 2>, 256> fallback_ids_{};
  std::array<std::uint8_t, 256> fallback_count_{};
  std::string decoded_;
  std::vector<std::size_t> decoded_offsets_;
  static constexpr char32_t kCharTableEnd = 0x10000;  // the basic multilingual plane
  std::vector<core::TokenId> char_ids_;  // per code point: its context-free token or -1 (build_char_ids)
  struct PairChar {
    core::TokenId id = -1;   // the token of the merge of the character's two bytes, or -1
    std::uint32_t rank = 0;  // that merge's rank
  };
  std::vector<PairChar> pair_chars_;  // per two-byte code point (build_pair_chars), or empty
  detail::PairMap outward_left_;      // (lead byte, previous byte) -> lowest rank taking the lead
  detail::PairMap outward_right_;     // (trailing byte, next byte) -> lowest rank taking the trail
  bool monotone_ = true;
  std::vector<std::uint8_t> needs_lead_byte_;  // per rank: a part is a two-byte character's lead byte alone
  detail::InstanceId instance_;
};

}  // namespace lrft::tokenizer
