#pragma once
/// \file
/// One merge rule applied to a whole word at once: every occurrence of the pair (left, right)
/// in an array of token ids, taken left to right without overlap, becomes `result`, and the
/// array is packed in place. Within a run of `left` = `right` the pairs are taken from the
/// run's start ("aaaaa" -> "AA a" for the rule a a -> A), as Hugging Face merges equal pairs.
///
/// The BPE encoder runs its lowest ranks on long words this way (detail/bpe_merge.hpp,
/// merge_lowest_ranks): 64 ids at a time, the pairs that match become one bit each; the pairs
/// that merge are the matches at an even distance from the start of their run of matches (runs
/// only occur for left = right), found with one addition per parity; then the ids are packed,
/// with AVX-512 (compress) where the compiler targets it and with a branch-free loop otherwise.
///
/// The AVX-512 pass takes no branch that depends on the ids: every block, the last one too, is
/// compared and packed through masks, whether or not anything in it merges, so that the data
/// cannot cause mispredictions (docs/tokenizer.md). With AVX512BW and VBMI2 (16-bit compress)
/// there is also a pass over 16-bit ids, twice as many per instruction, which the encoder uses
/// for vocabularies below 65535 tokens (LRFT_DETAIL_MERGE_PASS16).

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

#if defined(__AVX512F__)
namespace merge_pass_simd {

// The AVX-512 operations of a pass over 32-bit ids (16 to a register) ...
struct Lanes32 {
  using Id = std::uint32_t;
  using Mask = __mmask16;
  static constexpr std::size_t kLanes = 16;
  static __m512i set1(Id v) noexcept { return _mm512_set1_epi32(static_cast<int>(v)); }
  static __m512i load(Mask m, const Id* p) noexcept { return _mm512_maskz_loadu_epi32(m, p); }
  static Mask equal(Mask m, __m512i a, __m512i b) noexcept {
    return _mm512_mask_cmpeq_epi32_mask(m, a, b);
  }
  static __m512i put(__m512i v, Mask m, __m512i x) noexcept {
    return _mm512_mask_mov_epi32(v, m, x);
  }
  static __m512i compress(Mask m, __m512i v) noexcept { return _mm512_maskz_compress_epi32(m, v); }
  static void store(Id* p, Mask m, __m512i v) noexcept { _mm512_mask_storeu_epi32(p, m, v); }
};

#if defined(__AVX512BW__) && defined(__AVX512VBMI2__)
// ... and over 16-bit ids (32 to a register; compress needs VBMI2).
struct Lanes16 {
  using Id = std::uint16_t;
  using Mask = __mmask32;
  static constexpr std::size_t kLanes = 32;
  static __m512i set1(Id v) noexcept { return _mm512_set1_epi16(static_cast<short>(v)); }
  static __m512i load(Mask m, const Id* p) noexcept { return _mm512_maskz_loadu_epi16(m, p); }
  static Mask equal(Mask m, __m512i a, __m512i b) noexcept {
    return _mm512_mask_cmpeq_epi16_mask(m, a, b);
  }
  static __m512i put(__m512i v, Mask m, __m512i x) noexcept {
    return _mm512_mask_mov_epi16(v, m, x);
  }
  static __m512i compress(Mask m, __m512i v) noexcept { return _mm512_maskz_compress_epi16(m, v); }
  static void store(Id* p, Mask m, __m512i v) noexcept { _mm512_mask_storeu_epi16(p, m, v); }
};
#endif

// The pass of merge_pass on ids of L::Id: per block of 64 ids, the match bits from masked
// compares (lanes past the word are off, so the last block needs no scalar tail), then each
// register's kept ids compressed and stored under a mask of exactly their count.
template <class L>
std::size_t merge_pass(typename L::Id left, typename L::Id right, typename L::Id result,
                       typename L::Id* ids, std::size_t n) noexcept {
  using Mask = typename L::Mask;
  const __m512i l = L::set1(left);
  const __m512i r = L::set1(right);
  const __m512i x = L::set1(result);
  std::size_t w = 0;
  std::uint64_t carry = 0;  // 1 when the last pair of the previous block merged
  for (std::size_t i = 0; i < n; i += 64) {
    const std::size_t m = n - i < 64 ? n - i : 64;
    const std::uint64_t valid = m == 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << m) - 1;
    std::uint64_t match = 0;
    for (std::size_t k = 0; k < 64; k += L::kLanes) {
      const auto lanes = static_cast<Mask>(valid >> k);
      const Mask a = L::equal(lanes, L::load(lanes, ids + i + k), l);
      match |= static_cast<std::uint64_t>(L::equal(a, L::load(lanes, ids + i + k + 1), r)) << k;
    }
    match &= ~carry;  // the first id is the right part of the previous block's last merge
    const std::uint64_t merge = leftmost_pairs(match);
    const std::uint64_t keep = valid & ~((merge << 1) | carry);  // all but each merge's right part
    carry = merge >> 63;
    for (std::size_t k = 0; k < 64; k += L::kLanes) {
      // Stores only land below i + k (w <= i + k), on ids already read.
      const auto kept = static_cast<Mask>(keep >> k);
      const __m512i v = L::put(L::load(static_cast<Mask>(valid >> k), ids + i + k),
                               static_cast<Mask>(merge >> k), x);
      const auto count = static_cast<std::size_t>(std::popcount(kept));
      L::store(ids + w, static_cast<Mask>((std::uint64_t{1} << count) - 1), L::compress(kept, v));
      w += count;
    }
  }
  return w;
}

}  // namespace merge_pass_simd
#endif

/// Merges every occurrence of (left, right) in ids[0, n) into `result`, left to right, and
/// packs the ids; returns the new length. ids[n] must be readable and match neither part (a
/// sentinel); ids[new length, n) are left unspecified.
inline std::size_t merge_pass(std::uint32_t left, std::uint32_t right, std::uint32_t result,
                              std::uint32_t* ids, std::size_t n) noexcept {
#if defined(__AVX512F__)
  return merge_pass_simd::merge_pass<merge_pass_simd::Lanes32>(left, right, result, ids, n);
#else
#if defined(__SSE2__)
  const __m128i l = _mm_set1_epi32(static_cast<int>(left));
  const __m128i r = _mm_set1_epi32(static_cast<int>(right));
#endif
  std::size_t w = 0;
  std::uint64_t carry = 0;  // 1 when the last pair of the previous block merged
  for (std::size_t i = 0; i < n; i += 64) {
    const std::size_t m = n - i < 64 ? n - i : 64;
    std::uint64_t match = 0;
    std::size_t k = 0;
#if defined(__SSE2__)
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
    for (k = 0; k < m; ++k) {
      ids[w] = (merge >> k & 1) != 0 ? result : ids[i + k];
      w += (drop >> k & 1) != 0 ? 0 : 1;
    }
  }
  return w;
#endif
}

#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VBMI2__)
/// Defined where the 16-bit merge_pass below exists (AVX512BW and VBMI2).
#define LRFT_DETAIL_MERGE_PASS16 1

/// merge_pass over 16-bit ids, 32 to a register.
inline std::size_t merge_pass(std::uint16_t left, std::uint16_t right, std::uint16_t result,
                              std::uint16_t* ids, std::size_t n) noexcept {
  return merge_pass_simd::merge_pass<merge_pass_simd::Lanes16>(left, right, result, ids, n);
}
#endif

}  // namespace lrft::tokenizer::detail
