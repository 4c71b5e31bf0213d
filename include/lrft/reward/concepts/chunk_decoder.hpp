#pragma once
/// \file
/// ChunkDecoder: what the process reward needs from an action tokenizer (FastTokenizer models it).

#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"

#include <concepts>
#include <cstddef>

namespace lrft::reward {

/// A tokenizer that turns action-token ids back into an H x D action chunk.
///
/// Contract:
///  - `T::Scratch` is default-constructible; one per thread; decode_into may grow it and must
///    not allocate once it has seen inputs of a size before.
///  - `d.decode_into(ids, shape, out, scratch)` is const and safe to call from many threads,
///    each with its own scratch. On entry `ids` are action-token ids (any values) and `shape`
///    is valid (H, D > 0). It returns ok() exactly when the ids decode to shape.size()
///    coefficients, leaving `out` H x D with finite values; otherwise it fails with a code
///    (Errc::id_out_of_range, wrong_count, invalid_utf8, ...) and `out` is unspecified.
///    This success is the format check: FCR = 1 iff it succeeds.
///  - `d.vocab_size()` is the number of action-token ids: valid ids are [0, vocab_size).
template <class T>
concept ChunkDecoder = requires(const T& d, core::TokenSpan ids, core::ChunkShape s, core::ActionChunk& out,
                                typename T::Scratch& scratch) {
  typename T::Scratch;
  requires std::default_initializable<typename T::Scratch>;
  { d.decode_into(ids, s, out, scratch) } -> std::same_as<core::Result<void>>;
  { d.vocab_size() } -> std::convertible_to<std::size_t>;
};

/// How the process reward calls a decoder; specialize it for a decoder whose decode takes
/// options (the FastTokenizer specialization maps `strict_utf8` to its DecodeMode).
template <class Decoder>
struct ChunkDecoderTraits {
  /// Decodes `ids` into `out` (the ChunkDecoder contract); `strict_utf8` is ignored by default.
  static core::Result<void> decode(const Decoder& decoder, core::TokenSpan ids, core::ChunkShape shape,
                                   core::ActionChunk& out, typename Decoder::Scratch& scratch,
                                   bool /*strict_utf8*/) {
    return decoder.decode_into(ids, shape, out, scratch);
  }
};

}  // namespace lrft::reward
