#pragma once
/// \file
/// The options of a byte-level BPE tokenizer (BpeTokenizer, bpe.hpp): its BPE model and the
/// pipeline around it, as Hugging Face's tokenizer.json spells them.

#include "lrft/tokenizer/byte_level.hpp"

#include <optional>
#include <string>

namespace lrft::tokenizer {

/// Options of the BPE model and the pipeline around it, as tokenizer.json spells them.
struct BpeModelOptions {
  ByteLevelOptions byte_level = {};      ///< The ByteLevel pre-tokenizer's options.
  std::optional<std::string> unk_token;  ///< model.unk_token (must be in the vocabulary).
  bool fuse_unk = false;                 ///< model.fuse_unk: consecutive unknowns give one unk.
  bool byte_fallback = false;            ///< model.byte_fallback: unknowns as "<0xXX>" tokens.
  bool ignore_merges = false;  ///< model.ignore_merges: a word in the vocabulary is one token.
  bool byte_level_post_processor =
      false;  ///< post_processor ByteLevel (offsets only) rather than null.
};

}  // namespace lrft::tokenizer
