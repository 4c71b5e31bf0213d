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
/// only occur for left = right), found with one addition per parity; then the ids are packed.
/// Three kernels, chosen at run time by core::active_isa() (lrft/core/cpu.hpp), whatever the
/// flags the including program was compiled with, give the same ids:
///  - AVX-512: masked compares and compress, no branch that depends on the ids (every block,
///    the last one too, is compared and packed through masks, whether or not anything in it
///    merges, so that the data cannot cause mispredictions: docs/tokenizer.md); with it also
///    a pass over 16-bit ids (VBMI2's 16-bit compress), twice as many per instruction, which
///    the encoder uses for vocabularies below 65535 tokens (merge_pass16_available);
///  - AVX2: compares 8 ids at a time, and each group of 8 packed by a permutation from a table
///    indexed by its kept-lane mask;
///  - SSE2 (the baseline, and portable C++ elsewhere): compares 4 ids at a time, a block with
///    no merge moved as it is, the others packed by a branch-free loop.

#include "lrft/core/cpu.hpp"

#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>

#if defined(LRFT_X86_KERNELS) || defined(__SSE2__)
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

namespace merge_pass_kernels {

/// The block's ids from `k` on, packed by a loop: id k becomes `result` where `merge` has bit
/// k, and is dropped where `drop` has it; returns the new write position.
template <typename Id>
std::size_t pack_tail(const Id* block, std::size_t k, std::size_t m, std::uint64_t merge,
                      std::uint64_t drop, Id result, Id* ids, std::size_t w) noexcept {
  for (; k < m; ++k) {
    ids[w] = (merge >> k & 1) != 0 ? result : block[k];
    w += (drop >> k & 1) != 0 ? 0 : 1;
  }
  return w;
}

/// The match bits of ids[i + k, i + m) from `k` on, one comparison at a time.
template <typename Id>
std::uint64_t match_tail(const Id* block, std::size_t k, std::size_t m, Id left,
                         Id right) noexcept {
  std::uint64_t match = 0;
  for (; k < m; ++k) {
    match |= static_cast<std::uint64_t>(block[k] == left && block[k + 1] == right) << k;
  }
  return match;
}

/// The SSE2 kernel (and, without SSE2, the portable one) over 32-bit ids.
inline std::size_t sse2(std::uint32_t left, std::uint32_t right, std::uint32_t result,
                        std::uint32_t* ids, std::size_t n) noexcept {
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
    match |= match_tail(ids + i, k, m, left, right);
    match &= ~carry;  // the first id is the right part of the previous block's last merge
    const std::uint64_t merge = leftmost_pairs(match);
    const std::uint64_t drop = (merge << 1) | carry;  // the right part of each merge
    carry = merge >> 63;
    if (drop == 0 && merge == 0) {
      if (w != i) std::memmove(ids + w, ids + i, m * sizeof(std::uint32_t));
      w += m;
      continue;
    }
    w = pack_tail(ids + i, 0, m, merge, drop, result, ids, w);
  }
  return w;
}

/// The portable kernel over 16-bit ids (merge_pass16_available() says when the AVX-512 one
/// runs instead).
inline std::size_t portable16(std::uint16_t left, std::uint16_t right, std::uint16_t result,
                              std::uint16_t* ids, std::size_t n) noexcept {
  std::size_t w = 0;
  std::uint64_t carry = 0;
  for (std::size_t i = 0; i < n; i += 64) {
    const std::size_t m = n - i < 64 ? n - i : 64;
    const std::uint64_t match = match_tail(ids + i, 0, m, left, right) & ~carry;
    const std::uint64_t merge = leftmost_pairs(match);
    const std::uint64_t drop = (merge << 1) | carry;
    carry = merge >> 63;
    w = pack_tail(ids + i, 0, m, merge, drop, result, ids, w);
  }
  return w;
}

#if defined(LRFT_X86_KERNELS)

/// For each 8-bit mask, the indices of its set bits in order, one byte each (the rest 0): the
/// permutation that packs the kept lanes of 8 ids to the front.
inline constexpr std::array<std::uint64_t, 256> kPackPermutations = [] {
  std::array<std::uint64_t, 256> table{};
  for (unsigned mask = 0; mask < 256; ++mask) {
    unsigned slot = 0;
    for (unsigned lane = 0; lane < 8; ++lane) {
      if ((mask >> lane & 1u) != 0) table[mask] |= std::uint64_t{lane} << (8 * slot++);
    }
  }
  return table;
}();

/// The AVX2 kernel over 32-bit ids: the SSE2 kernel's blocks with 8 ids per comparison, and
/// each group of 8 in a block that merges packed by kPackPermutations and one store (of which
/// only the kept ids stay: the store lands below ids not yet read).
LRFT_TARGET_AVX2 inline std::size_t avx2(std::uint32_t left, std::uint32_t right,
                                         std::uint32_t result, std::uint32_t* ids,
                                         std::size_t n) noexcept {
  const __m256i l = _mm256_set1_epi32(static_cast<int>(left));
  const __m256i r = _mm256_set1_epi32(static_cast<int>(right));
  const __m256i x = _mm256_set1_epi32(static_cast<int>(result));
  const __m256i lane_bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
  std::size_t w = 0;
  std::uint64_t carry = 0;  // 1 when the last pair of the previous block merged
  for (std::size_t i = 0; i < n; i += 64) {
    const std::size_t m = n - i < 64 ? n - i : 64;
    const std::uint32_t* block = ids + i;
    std::uint64_t match = 0;
    std::size_t k = 0;
    for (; k + 8 <= m; k += 8) {
      const __m256i a = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(block + k));
      const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(block + k + 1));
      const __m256i both = _mm256_and_si256(_mm256_cmpeq_epi32(a, l), _mm256_cmpeq_epi32(b, r));
      match |= static_cast<std::uint64_t>(_mm256_movemask_ps(_mm256_castsi256_ps(both))) << k;
    }
    match |= match_tail(block, k, m, left, right);
    match &= ~carry;  // the first id is the right part of the previous block's last merge
    const std::uint64_t merge = leftmost_pairs(match);
    const std::uint64_t drop = (merge << 1) | carry;  // the right part of each merge
    carry = merge >> 63;
    if (drop == 0 && merge == 0) {
      if (w != i) std::memmove(ids + w, block, m * sizeof(std::uint32_t));
      w += m;
      continue;
    }
    const std::uint64_t keep = ~drop;
    for (k = 0; k + 8 <= m; k += 8) {
      const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(block + k));
      const __m256i merged_lanes = _mm256_cmpeq_epi32(
          _mm256_and_si256(_mm256_set1_epi32(static_cast<int>(merge >> k & 0xFF)), lane_bits),
          lane_bits);
      const auto kept = static_cast<unsigned>(keep >> k & 0xFF);
      const __m256i order =
          _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(static_cast<long long>(kPackPermutations[kept])));
      // w <= i + k: the 8 stored lanes end below block + k + 8, all read already.
      _mm256_storeu_si256(
          reinterpret_cast<__m256i*>(ids + w),
          _mm256_permutevar8x32_epi32(_mm256_blendv_epi8(v, x, merged_lanes), order));
      w += static_cast<std::size_t>(std::popcount(kept));
    }
    w = pack_tail(block, k, m, merge, drop, result, ids, w);
  }
  return w;
}

// The AVX-512 operations of a pass over 32-bit ids (16 to a register) ...
struct Lanes32 {
  using Id = std::uint32_t;
  using Mask = __mmask16;
  static constexpr std::size_t kLanes = 16;
  LRFT_TARGET_AVX512 static __m512i set1(Id v) noexcept {
    return _mm512_set1_epi32(static_cast<int>(v));
  }
  LRFT_TARGET_AVX512 static __m512i load(Mask m, const Id* p) noexcept {
    return _mm512_maskz_loadu_epi32(m, p);
  }
  LRFT_TARGET_AVX512 static Mask equal(Mask m, __m512i a, __m512i b) noexcept {
    return _mm512_mask_cmpeq_epi32_mask(m, a, b);
  }
  LRFT_TARGET_AVX512 static __m512i put(__m512i v, Mask m, __m512i x) noexcept {
    return _mm512_mask_mov_epi32(v, m, x);
  }
  LRFT_TARGET_AVX512 static __m512i compress(Mask m, __m512i v) noexcept {
    return _mm512_maskz_compress_epi32(m, v);
  }
  LRFT_TARGET_AVX512 static void store(Id* p, Mask m, __m512i v) noexcept {
    _mm512_mask_storeu_epi32(p, m, v);
  }
};

// ... and over 16-bit ids (32 to a register; compress needs VBMI2).
struct Lanes16 {
  using Id = std::uint16_t;
  using Mask = __mmask32;
  static constexpr std::size_t kLanes = 32;
  LRFT_TARGET_AVX512 static __m512i set1(Id v) noexcept {
    return _mm512_set1_epi16(static_cast<short>(v));
  }
  LRFT_TARGET_AVX512 static __m512i load(Mask m, const Id* p) noexcept {
    return _mm512_maskz_loadu_epi16(m, p);
  }
  LRFT_TARGET_AVX512 static Mask equal(Mask m, __m512i a, __m512i b) noexcept {
    return _mm512_mask_cmpeq_epi16_mask(m, a, b);
  }
  LRFT_TARGET_AVX512 static __m512i put(__m512i v, Mask m, __m512i x) noexcept {
    return _mm512_mask_mov_epi16(v, m, x);
  }
  LRFT_TARGET_AVX512 static __m512i compress(Mask m, __m512i v) noexcept {
    return _mm512_maskz_compress_epi16(m, v);
  }
  LRFT_TARGET_AVX512 static void store(Id* p, Mask m, __m512i v) noexcept {
    _mm512_mask_storeu_epi16(p, m, v);
  }
};

/// The AVX-512 kernel on ids of L::Id: per block of 64 ids, the match bits from masked
/// compares (lanes past the word are off, so the last block needs no scalar tail), then each
/// register's kept ids compressed and stored under a mask of exactly their count.
template <class L>
LRFT_TARGET_AVX512 std::size_t avx512(typename L::Id left, typename L::Id right,
                                      typename L::Id result, typename L::Id* ids,
                                      std::size_t n) noexcept {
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

#endif  // LRFT_X86_KERNELS

}  // namespace merge_pass_kernels

/// Merges every occurrence of (left, right) in ids[0, n) into `result`, left to right, and
/// packs the ids; returns the new length. ids[n] must be readable and match neither part (a
/// sentinel); ids[new length, n) are left unspecified. Runs the kernel of core::active_isa().
inline std::size_t merge_pass(std::uint32_t left, std::uint32_t right, std::uint32_t result,
                              std::uint32_t* ids, std::size_t n) noexcept {
#if defined(LRFT_X86_KERNELS)
  switch (core::active_isa()) {
    case core::Isa::avx512:
      return merge_pass_kernels::avx512<merge_pass_kernels::Lanes32>(left, right, result, ids, n);
    case core::Isa::avx2:
      return merge_pass_kernels::avx2(left, right, result, ids, n);
    case core::Isa::sse2:
      break;
  }
#endif
  return merge_pass_kernels::sse2(left, right, result, ids, n);
}

/// Whether the 16-bit merge_pass below has its own kernel now (AVX-512 with VBMI2 active),
/// twice as fast per id as the 32-bit one; without it, it is a portable loop that the encoder
/// does not use.
[[nodiscard]] inline bool merge_pass16_available() noexcept {
#if defined(LRFT_X86_KERNELS)
  return core::active_isa() >= core::Isa::avx512;
#else
  return false;
#endif
}

/// merge_pass over 16-bit ids, 32 to a register (the same preconditions, with a 16-bit
/// sentinel).
inline std::size_t merge_pass(std::uint16_t left, std::uint16_t right, std::uint16_t result,
                              std::uint16_t* ids, std::size_t n) noexcept {
#if defined(LRFT_X86_KERNELS)
  if (merge_pass16_available()) {
    return merge_pass_kernels::avx512<merge_pass_kernels::Lanes16>(left, right, result, ids, n);
  }
#endif
  return merge_pass_kernels::portable16(left, right, result, ids, n);
}

}  // namespace lrft::tokenizer::detail
