#pragma once
/// \file
/// ChunkDecoder: what the process reward needs from an action tokenizer (FastTokenizer models it).

#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"

#include <concepts>
#include <cstddef>
#include <cstdint>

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
concept ChunkDecoder = requires(const T& d, core::TokenSpan ids, core::ChunkShape s,
                                core::ActionChunk& out, typename T::Scratch& scratch) {
  typename T::Scratch;
  requires std::default_initializable<typename T::Scratch>;
  { d.decode_into(ids, s, out, scratch) } -> std::same_as<core::Result<void>>;
  { d.vocab_size() } -> std::convertible_to<std::size_t>;
};

/// A ChunkDecoder that also honours a core::ChunkDecodeRequest and reports the coefficient
/// count it found: `d.decode_chunk(ids, shape, out, scratch, request, &count)` decodes as
/// decode_into but per `request` (lenient UTF-8, a repaired count), and sets `count` to the
/// number of coefficients the ids held before any repair, or -1 when it stopped before knowing.
/// FastTokenizer models it; the process reward needs it for `strict_utf8 = false` and for
/// `decode = pad_or_truncate`.
template <class T>
concept RequestChunkDecoder = ChunkDecoder<T> &&
    requires(const T& d, core::TokenSpan ids, core::ChunkShape s, core::ActionChunk& out,
             typename T::Scratch& scratch, const core::ChunkDecodeRequest& request,
             std::int64_t* count) {
  { d.decode_chunk(ids, s, out, scratch, request, count) } -> std::same_as<core::Result<void>>;
};

/// How the process reward calls a decoder. The primary template calls decode_chunk where the
/// decoder models RequestChunkDecoder and decode_into otherwise; an outside type whose decode
/// is spelled differently joins by specializing it with the same two members.
template <class Decoder>
struct ChunkDecoderTraits {
  /// Whether decode() honours `request` (otherwise only the default request is accepted).
  static constexpr bool takes_requests = RequestChunkDecoder<Decoder>;

  /// Decodes `ids` into `out` (the ChunkDecoder contract) per `request`; `coefficients`, when
  /// given, receives the count of coefficients found before any repair (-1: unknown).
  static core::Result<void> decode(const Decoder& decoder, core::TokenSpan ids,
                                   core::ChunkShape shape, core::ActionChunk& out,
                                   typename Decoder::Scratch& scratch,
                                   const core::ChunkDecodeRequest& request,
                                   std::int64_t* coefficients) {
    if constexpr (takes_requests) {
      return decoder.decode_chunk(ids, shape, out, scratch, request, coefficients);
    } else {
      if (coefficients != nullptr) *coefficients = -1;
      return decoder.decode_into(ids, shape, out, scratch);
    }
  }
};

}  // namespace lrft::reward
