// Types that must and must not model lrft::reward::ChunkDecoder.
#include <lrft/reward/concepts/chunk_decoder.hpp>
#include <lrft/tokenizer/bpe.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <cstddef>

namespace {

using lrft::core::ActionChunk;
using lrft::core::ChunkShape;
using lrft::core::Result;
using lrft::core::TokenSpan;

struct Good {
  struct Scratch {};
  Result<void> decode_into(TokenSpan, ChunkShape, ActionChunk&, Scratch&) const {
    return lrft::core::ok();
  }
  [[nodiscard]] std::size_t vocab_size() const { return 1; }
};

struct NoScratch {
  Result<void> decode_into(TokenSpan, ChunkShape, ActionChunk&, int&) const {
    return lrft::core::ok();
  }
  [[nodiscard]] std::size_t vocab_size() const { return 1; }
};

struct ReturnsBool {
  struct Scratch {};
  bool decode_into(TokenSpan, ChunkShape, ActionChunk&, Scratch&) const { return true; }
  [[nodiscard]] std::size_t vocab_size() const { return 1; }
};

struct NonConstDecode {
  struct Scratch {};
  Result<void> decode_into(TokenSpan, ChunkShape, ActionChunk&, Scratch&) {
    return lrft::core::ok();
  }
  [[nodiscard]] std::size_t vocab_size() const { return 1; }
};

struct NoVocabSize {
  struct Scratch {};
  Result<void> decode_into(TokenSpan, ChunkShape, ActionChunk&, Scratch&) const {
    return lrft::core::ok();
  }
};

static_assert(lrft::reward::ChunkDecoder<Good>);
static_assert(lrft::reward::ChunkDecoder<lrft::tokenizer::FastTokenizer>);
static_assert(
    !lrft::reward::ChunkDecoder<lrft::tokenizer::BpeTokenizer>);  // decodes bytes, not chunks
static_assert(!lrft::reward::ChunkDecoder<NoScratch>);
static_assert(!lrft::reward::ChunkDecoder<ReturnsBool>);
static_assert(!lrft::reward::ChunkDecoder<NonConstDecode>);
static_assert(!lrft::reward::ChunkDecoder<NoVocabSize>);
static_assert(!lrft::reward::ChunkDecoder<int>);

}  // namespace
