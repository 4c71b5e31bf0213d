#pragma once
// Test support: the tokenizer.json of a byte-level BPE in Hugging Face's layout, for the tests
// that build a tokenizer from a hand-written vocabulary.

#include <nlohmann/json.hpp>

namespace lrft::testing_support {

/// A tokenizer.json: the byte-level pre-tokenizer and decoder (no prefix space, trimmed offsets,
/// the GPT-2 regex), no normalizer, post-processor or added tokens, and a BPE model (no unknown
/// token, dropout, prefixes, suffixes or byte fallback) with `vocab` (token -> id) and `merges`.
inline nlohmann::json byte_level_bpe_json(const nlohmann::json& vocab,
                                          const nlohmann::json& merges = nlohmann::json::array()) {
  const nlohmann::json byte_level = {{"type", "ByteLevel"},
                                     {"add_prefix_space", false},
                                     {"trim_offsets", true},
                                     {"use_regex", true}};
  return {{"version", "1.0"},
          {"truncation", nullptr},
          {"padding", nullptr},
          {"added_tokens", nlohmann::json::array()},
          {"normalizer", nullptr},
          {"pre_tokenizer", byte_level},
          {"post_processor", nullptr},
          {"decoder", byte_level},
          {"model",
           {{"type", "BPE"},
            {"dropout", nullptr},
            {"unk_token", nullptr},
            {"continuing_subword_prefix", nullptr},
            {"end_of_word_suffix", nullptr},
            {"fuse_unk", false},
            {"byte_fallback", false},
            {"ignore_merges", false},
            {"vocab", vocab},
            {"merges", merges}}}};
}

}  // namespace lrft::testing_support
