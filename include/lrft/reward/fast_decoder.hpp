#pragma once
/// \file
/// The process reward over lrft's FastTokenizer: ChunkDecoderTraits maps the reward's
/// `strict_utf8` option to FastTokenizer's decode mode (true: DecodeMode::strict, every
/// deviation invalid; false: DecodeMode::reference, the Python processor's lossy UTF-8 and no
/// alphabet check, while a wrong coefficient count still fails).

#include "lrft/reward/concepts/chunk_decoder.hpp"
#include "lrft/tokenizer/fast.hpp"

namespace lrft::reward {

static_assert(ChunkDecoder<tokenizer::FastTokenizer>, "FastTokenizer must model ChunkDecoder");

/// FastTokenizer decodes in strict mode, or in the reference mode when strict_utf8 is false.
template <>
struct ChunkDecoderTraits<tokenizer::FastTokenizer> {
  /// Decodes `ids` into `out` with the mode `strict_utf8` selects.
  static core::Result<void> decode(const tokenizer::FastTokenizer& decoder, core::TokenSpan ids,
                                   core::ChunkShape shape, core::ActionChunk& out,
                                   tokenizer::FastTokenizer::Scratch& scratch, bool strict_utf8) {
    tokenizer::DecodeOptions options;
    options.mode = strict_utf8 ? tokenizer::DecodeMode::strict : tokenizer::DecodeMode::reference;
    return decoder.decode_into(ids, shape, out, scratch, options);
  }
};

}  // namespace lrft::reward
