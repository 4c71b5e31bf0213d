#pragma once
/// \file
/// One merge rule applied to a whole word at once: every occurrence of the pair (left, right)
/// in an array of token ids, taken left to right without overlap, becomes `result`, and the
/// array is packed in place. Within a run of `left` = `right` the pairs are taken from the
/// run's start ("aaaaa" -> "AA a" for the rule a a -> A), as Hugging Face merges equal pairs.
///
/// The BPE encoder runs its lowest ranks on long words this way (bpe.hpp, merge_lowest_ranks):
/// 64 ids at a time, the pairs that match become one bit each; the pairs that merge are the
/// matches at an even distance from the start of their run of matches (runs only occur for
/// left = right), found with one addition per parity; then the ids are packed, with AVX-512
/// (compress) where the compiler targets it and with a branch-free loop otherwise.

#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>

#if defined(__AVX512F__) || defined(__SSE2__)
#include <immintrin.h>
#endif

namespace lrft::tokenizer::detail {

/// The pairs that merge among the matches `match` (bit k: the pair at k, k + 1 matches): in
/// each run of consecutive matches, the first, third, fifth ... (pairing left to right).
[[nodiscard]] constexpr std::uint64_t leftmost_pairs(std::uint64_t match) noexcept {
  const std::uint64_t starts = match & ~(match << 1);
  constexpr std::uint64_t kEven = 0x5555555555555555ull;
  // Adding a run's start bit clears the run (and carries past its end); XOR keeps the run.
  const std::uint64_t from_even = ((match + (starts & kEven)) ^ match) & match;
  const std::uint64_t from_odd = ((match + (starts & ~kEven)) ^ match) & match;
  return (from_even & kEven) | (from_odd & ~kEven);
}

/// Merges every occurrence of (left, right) in ids[0, n) into `result`, left to right, and
/// packs the ids; returns the new length. ids[n] must be readable and match neither part (a
/// sentinel); ids[new length, n) are left unspecified.
inline std::size_t merge_pass(std::uint32_t left, std::uint32_t right, std::uint32_t result, std::uint32_t* ids,
                              std::size_t n) noexcept {
#if defined(__AVX512F__)
  const __m512i l = _mm512_set1_epi32(static_cast<int>(left));
  const __m512i r = _mm512_set1_epi32(static_cast<int>(right));
  const __m512i x = _mm512_set1_epi32(static_cast<int>(result));
#elif defined(__SSE2__)
  const __m128i l = _mm_set1_epi32(static_cast<int>(left));
  const __m128i r = _mm_set1_epi32(static_cast<int>(right));
#endif
  std::size_t w = 0;
  std::uint64_t carry = 0;  // 1 when the last pair of the previous block merged
  for (std::size_t i = 0; i < n; i += 64) {
    const std::size_t m = n - i < 64 ? n - i : 64;
    std::uint64_t match = 0;
    std::size_t k = 0;
#if defined(__AVX512F__)
    for (; k + 16 <= m; k += 16) {
      const __m512i a = _mm512_loadu_si512(ids + i + k);
      const __m512i b = _mm512_loadu_si512(ids + i + k + 1);
      match |= static_cast<std::uint64_t>(_mm512_cmpeq_epi32_mask(a, l) & _mm512_cmpeq_epi32_mask(b, r)) << k;
    }
#elif defined(__SSE2__)
    for (; k + 4 <= m; k += 4) {
      const __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(ids + i + k));
      const __m128i b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(ids + i + k + 1));
      const __m128i both = _mm_and_si128(_mm_cmpeq_epi32(a, l), _mm_cmpeq_epi32(b, r));
      match |= static_cast<std::uint64_t>(_mm_movemask_ps(_mm_castsi128_ps(both))) << k;
    }
#endif
    for (; k < m; ++k) {
      match |= static_cast<std::uint64_t>(ids[i + k] == left && ids[i + k + 1] == right) << k;
    }
    match &= ~carry;  // the first id is the right part of the previous block's last merge
    const std::uint64_t merge = leftmost_pairs(match);
    const std::uint64_t drop = (merge << 1) | carry;  // the right part of each merge
    carry = merge >> 63;
    if (drop == 0 && merge == 0) {
      if (w != i) std::memmove(ids + w, ids + i, m * sizeof(std::uint32_t));
      w += m;
      continue;
    }
    k = 0;
#if defined(__AVX512F__)
    // Packed in a register, then one full store: the lanes past the packed ones land on ids
    // already read (w + packed <= i + k + 16).
    for (; k + 16 <= m; k += 16) {
      const auto merged = static_cast<__mmask16>(merge >> k);
      const auto keep = static_cast<__mmask16>(~(drop >> k));
      const __m512i v = _mm512_mask_mov_epi32(_mm512_loadu_si512(ids + i + k), merged, x);
      _mm512_storeu_si512(ids + w, _mm512_maskz_compress_epi32(keep, v));
      w += static_cast<std::size_t>(std::popcount(static_cast<unsigned>(keep)));
    }
#endif
    for (; k < m; ++k) {
      ids[w] = (merge >> k & 1) != 0 ? result : ids[i + k];
      w += (drop >> k & 1) != 0 ? 0 : 1;
    }
  }
  return w;
}

}  // namespace lrft::tokenizer::detail
