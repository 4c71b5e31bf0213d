// The BPE encoder's whole-word merge pass (lrft/tokenizer/detail/merge_pass.hpp), each kernel
// the machine has (SSE2, AVX2, AVX-512 and its 16-bit pass) against the obvious pass, and the
// encoder that uses them against the naive merge rule.
#include "support/isa.hpp"
#include "support_bpe.hpp"

#include <lrft/tokenizer/bpe_trainer.hpp>
#include <lrft/tokenizer/detail/merge_pass.hpp>

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

namespace lrft::tokenizer::merge_pass_test {
namespace {

using testing_support::fast_like_text;
using testing_support::naive_encode;

constexpr std::uint32_t kSentinel = ~std::uint32_t{0};

// The pass written the obvious way: left to right, a matching pair merges and is skipped.
std::vector<std::uint32_t> naive_pass(std::uint32_t left, std::uint32_t right, std::uint32_t result,
                                      const std::vector<std::uint32_t>& ids) {
  std::vector<std::uint32_t> out;
  for (std::size_t i = 0; i < ids.size();) {
    if (i + 1 < ids.size() && ids[i] == left && ids[i + 1] == right) {
      out.push_back(result);
      i += 2;
    } else {
      out.push_back(ids[i++]);
    }
  }
  return out;
}

std::vector<std::uint32_t> pass(std::uint32_t left, std::uint32_t right, std::uint32_t result,
                                std::vector<std::uint32_t> ids) {
  const std::size_t n = ids.size();
  ids.push_back(kSentinel);
  ids.resize(detail::merge_pass(left, right, result, ids.data(), n));
  return ids;
}

// The same pass over 16-bit ids, widened back.
std::vector<std::uint32_t> pass16(std::uint32_t left, std::uint32_t right, std::uint32_t result,
                                  const std::vector<std::uint32_t>& ids) {
  std::vector<std::uint16_t> narrow(ids.begin(), ids.end());
  narrow.push_back(0xFFFF);
  narrow.resize(detail::merge_pass(static_cast<std::uint16_t>(left),
                                   static_cast<std::uint16_t>(right),
                                   static_cast<std::uint16_t>(result), narrow.data(), ids.size()));
  return {narrow.begin(), narrow.end()};
}

// Both widths (the 16-bit pass has its own kernel with AVX-512, a portable loop otherwise),
// with each instruction set's kernels.
void expect_pass(std::uint32_t left, std::uint32_t right, std::uint32_t result,
                 const std::vector<std::uint32_t>& ids, const std::string& what) {
  const auto expected = naive_pass(left, right, result, ids);
  testing_support::for_each_isa([&](core::Isa) {
    EXPECT_EQ(pass(left, right, result, ids), expected) << what;
    EXPECT_EQ(pass16(left, right, result, ids), expected) << what << " (16-bit)";
  });
}

TEST(MergePass, LeftmostPairsPairRunsFromTheirStart) {
  static_assert(detail::leftmost_pairs(0) == 0);
  static_assert(detail::leftmost_pairs(0b1) == 0b1);
  static_assert(detail::leftmost_pairs(0b11) == 0b01);
  static_assert(detail::leftmost_pairs(0b111) == 0b101);
  static_assert(detail::leftmost_pairs(0b1110) == 0b1010);
  static_assert(detail::leftmost_pairs(0b1101101) == 0b0100101);
  EXPECT_EQ(detail::leftmost_pairs(~std::uint64_t{0}), 0x5555555555555555ull);
  EXPECT_EQ(detail::leftmost_pairs(~std::uint64_t{0} << 1), 0xAAAAAAAAAAAAAAAAull);
  EXPECT_EQ(detail::leftmost_pairs(std::uint64_t{1} << 63), std::uint64_t{1} << 63);
}

TEST(MergePass, RunsOfOneTokenPairFromTheStartAcrossBlocks) {
  // Runs of 0 with the rule 0 0 -> 9, ending and starting on both sides of the 64-id blocks.
  for (std::size_t n :
       {0u, 1u, 2u, 3u, 15u, 16u, 17u, 63u, 64u, 65u, 66u, 127u, 128u, 129u, 200u}) {
    const std::vector<std::uint32_t> run(n, 0);
    expect_pass(0, 0, 9, run, std::to_string(n));
    for (std::size_t gap = 0; gap < n; gap += 7) {
      auto ids = run;
      ids[gap] = 1;
      expect_pass(0, 0, 9, ids, std::to_string(n) + " " + std::to_string(gap));
    }
  }
}

TEST(MergePass, EqualsTheObviousPassOnRandomWords) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<std::uint32_t> token(0, 3);
  std::uniform_int_distribution<std::size_t> length(0, 300);
  for (int trial = 0; trial < 3000; ++trial) {
    std::vector<std::uint32_t> ids(length(rng));
    // Mostly token 0, as FAST words are mostly the zero coefficient.
    for (auto& id : ids) id = rng() % 4 == 0 ? token(rng) : 0;
    const std::uint32_t left = token(rng);
    const std::uint32_t right = trial % 3 == 0 ? left : token(rng);
    expect_pass(left, right, 7, ids, std::to_string(trial));
    if (testing::Test::HasFailure()) return;
  }
}

TEST(MergePass, IdsAtTheTopOfTheirWidthAreNotTheSentinel) {
  // 0xFFFE is the largest 16-bit id (0xFFFF is the sentinel past the word); 32-bit ids up to
  // 0xFFFFFFFE.
  std::vector<std::uint32_t> ids{0xFFFE, 0xFFFE, 1, 0xFFFE, 0xFFFE, 0xFFFE};
  expect_pass(0xFFFE, 0xFFFE, 0xFFFD, ids, "16-bit top");
  const std::vector<std::uint32_t> wide{0xFFFFFFFEu, 0xFFFFFFFEu, 3, 0xFFFFFFFEu};
  testing_support::for_each_isa([&](core::Isa) {
    EXPECT_EQ(pass(0xFFFFFFFEu, 0xFFFFFFFEu, 5, wide),
              naive_pass(0xFFFFFFFEu, 0xFFFFFFFEu, 5, wide));
  });
}

TEST(MergePass, LongWordsEncodeAsTheNaiveRule) {
  // Words of hundreds of characters go through the passes (and then the min-tree): around
  // an ASCII character, and around a two-byte one as in FAST+ strings (min_token -354), whose
  // bytes merge before anything else (starting_token) so that the first passes merge nothing.
  for (const int center : {70, 354}) {
    std::mt19937 rng(static_cast<std::uint32_t>(center));
    std::vector<std::string> corpus;
    for (int i = 0; i < 200; ++i) corpus.push_back(fast_like_text(rng, 300, center, 2 * center));
    BpeTrainerOptions options;
    options.vocab_size = 700;
    const BpeTokenizer tok = train_bpe(corpus, options);
    ASSERT_TRUE(tok.monotone_merges());
    for (int i = 0; i < 8; ++i) {
      const std::string text = fast_like_text(rng, 150 + 80 * i, center, 2 * center);
      const auto expected = naive_encode(tok, text);
      testing_support::for_each_isa(
          [&](core::Isa) { EXPECT_EQ(tok.encode(text), expected) << center << " " << i; });
    }
  }
}

}  // namespace
}  // namespace lrft::tokenizer::merge_pass_test
