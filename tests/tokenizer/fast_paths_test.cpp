// The tokenizer's fast paths give exactly the ids and chunks of the plain ones: the word cache
// (hit, miss, full, reused across tokenizers), the scan loop of short words, the min-tree merge
// loop and the whole-word passes against the naive merge rule (support_bpe.hpp), encode_code_points
// against encode, and decode's per-token code point table against decoding the bytes.
#include "support/chunks.hpp"
#include "support_bpe.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <limits>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace {

using lrft::core::ActionChunk;
using lrft::core::ChunkShape;
using lrft::core::TokenIds;
using namespace lrft::tokenizer;
using lrft::testing_support::fast_like_text;
using lrft::testing_support::mixed_text;
using lrft::testing_support::naive_encode;
using lrft::testing_support::random_walks;

std::vector<std::string> fast_corpus(std::uint32_t seed, int count, int length, int center,
                                     int span) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> len(1, length);
  std::vector<std::string> texts;
  for (int i = 0; i < count; ++i) texts.push_back(fast_like_text(rng, len(rng), center, span));
  return texts;
}

TEST(BpeFastPaths, TrainedVocabulariesAreMonotoneAndMergeAsTheNaiveRule) {
  const auto corpus = fast_corpus(1, 300, 40, 60, 120);
  BpeTrainerOptions options;
  options.vocab_size = 400;
  const BpeTokenizer tok = train_bpe(corpus, options);
  ASSERT_TRUE(tok.monotone_merges());
  ASSERT_GT(tok.merges().size(), 50u);
  const auto texts = fast_corpus(2, 150, 60, 60, 120);
  for (const std::string& text : texts)
    EXPECT_EQ(tok.encode(text), naive_encode(tok, text)) << text;
}

TEST(BpeFastPaths, LongWordsMergeAsTheNaiveRule) {
  // Long runs around one character: a single pre-token of hundreds of characters, beyond the
  // word cache's limit, merged by the passes and then the min-tree.
  const auto corpus = fast_corpus(3, 200, 300, 70, 30);
  BpeTrainerOptions options;
  options.vocab_size = 600;
  const BpeTokenizer tok = train_bpe(corpus, options);
  ASSERT_TRUE(tok.monotone_merges());
  std::mt19937 rng(4);
  for (int i = 0; i < 6; ++i) {
    const std::string text = fast_like_text(rng, 400, 70, 30);
    EXPECT_EQ(tok.encode(text), naive_encode(tok, text));
  }
}

TEST(BpeFastPaths, WordsThatLeaveTheContextFreeCharactersMidwayMergeAsTheNaiveRule) {
  // A word's leading characters that start as one token by themselves take a shortcut; the
  // rest of the word goes character by character. Words here start with ASCII letters and go on
  // with two-byte letters (whose starting token depends on their neighbours) and with letters
  // whose bytes the vocabulary lacks (dropped), at every length of the ASCII prefix.
  std::mt19937 rng(12);
  std::vector<std::string> corpus;
  for (int i = 0; i < 200; ++i)
    corpus.push_back(fast_like_text(rng, 60, 70, 20) + fast_like_text(rng, 60, 300, 20));
  BpeTrainerOptions options;
  options.vocab_size = 500;
  const BpeTokenizer tok = train_bpe(corpus, options);
  ASSERT_TRUE(tok.monotone_merges());
  std::string zhe;  // Cyrillic Zhe: its lead byte never occurs in training, so it is dropped
  lrft::tokenizer::detail::append_utf8(0x416, zhe);
  ASSERT_TRUE(tok.encode(zhe).empty());
  for (int prefix = 0; prefix < 40; ++prefix) {
    const std::string ascii = fast_like_text(rng, prefix, 70, 20);
    for (const std::string& rest :
         {fast_like_text(rng, 30, 300, 20), zhe + fast_like_text(rng, 30, 70, 20),
          fast_like_text(rng, 5, 300, 20) + zhe + fast_like_text(rng, 25, 300, 20)}) {
      const std::string text = ascii + rest;
      EXPECT_EQ(tok.encode(text), naive_encode(tok, text)) << "prefix " << prefix;
    }
  }
}

TEST(BpeFastPaths, NonMonotoneMergesMergeAsTheNaiveRule) {
  // "ab c" comes before "a b" creates ab: not monotone. After a b merges, ab c (rank 0) wins.
  const std::vector<std::string> vocab = {"a", "b", "c", "ab", "abc", "bc", "cc"};
  const std::vector<std::pair<std::string, std::string>> merges = {
      {"ab", "c"}, {"c", "c"}, {"a", "b"}, {"b", "c"}};
  const auto tok = BpeTokenizer::from_vocab_and_merges(vocab, merges);
  EXPECT_FALSE(tok.monotone_merges());
  for (const char* text : {"abc", "abcc", "abccc", "bcab", "aabcbc", "ccabc"}) {
    EXPECT_EQ(tok.encode(text), naive_encode(tok, text)) << text;
  }
  EXPECT_EQ(tok.encode("abc"), (TokenIds{4}));
  // Long words (no passes without monotone merges: the min-tree takes every merge).
  std::mt19937 rng(13);
  std::uniform_int_distribution<int> letter(0, 3);
  for (int length : {20, 63, 64, 65, 300, 1000}) {
    std::string text;
    for (int i = 0; i < length; ++i) text += static_cast<char>('a' + letter(rng));
    EXPECT_EQ(tok.encode(text), naive_encode(tok, text)) << text;
  }
  // ab c is made after its rank has gone by in rank order: "abcd" is "abc d", where merging rank
  // by rank (a b, then c d) would give "ab cd". Words long enough for the passes.
  const auto late = BpeTokenizer::from_vocab_and_merges(
      {"a", "b", "c", "d", "ab", "abc", "cd"},
      std::vector<std::pair<std::string, std::string>>{{"ab", "c"}, {"a", "b"}, {"c", "d"}});
  EXPECT_FALSE(late.monotone_merges());
  EXPECT_EQ(late.encode("abcd"), (TokenIds{5, 3}));
  for (int length : {16, 40, 200}) {
    std::string text;
    for (int i = 0; i < length; ++i) text += static_cast<char>('a' + letter(rng));
    for (const std::string& word :
         {text, std::string(static_cast<std::size_t>(length), 'a') + "bcd" + text}) {
      EXPECT_EQ(late.encode(word), naive_encode(late, word)) << word;
    }
    std::string repeated;
    for (int i = 0; i < length; ++i) repeated += "abcd";
    EXPECT_EQ(late.encode(repeated), naive_encode(late, repeated));
  }
}

TEST(BpeFastPaths, TrainedMergesInNonMonotoneOrdersMergeAsTheNaiveRule) {
  // A trained vocabulary with its merges shuffled: merges whose parts come later, and words
  // whose pairs of one rank are created after higher ranks merged.
  const auto corpus = fast_corpus(14, 200, 200, 70, 30);
  BpeTrainerOptions options;
  options.vocab_size = 500;
  const BpeTokenizer trained = train_bpe(corpus, options);
  const std::vector<std::string>& vocab = trained.vocab();
  auto merges = trained.merges();
  std::mt19937 rng(15);
  for (int variant = 0; variant < 3; ++variant) {
    if (variant == 0) std::reverse(merges.begin(), merges.end());
    if (variant == 1) std::shuffle(merges.begin(), merges.end(), rng);
    if (variant == 2)
      std::rotate(merges.begin(), merges.begin() + static_cast<std::ptrdiff_t>(merges.size() / 3),
                  merges.end());
    const auto tok = BpeTokenizer::from_vocab_and_merges(vocab, merges);
    ASSERT_FALSE(tok.monotone_merges()) << "variant " << variant;
    for (int i = 0; i < 20; ++i) {
      const std::string text = fast_like_text(rng, 1 + 20 * i, 70, 30);
      EXPECT_EQ(tok.encode(text), naive_encode(tok, text)) << "variant " << variant << ": " << text;
    }
  }
}

TEST(BpeFastPaths, WordsOfEveryLengthAroundTheScanLoopMergeAsTheNaiveRule) {
  // Words shorter than 16 symbols merge by scans of their pairs' ranks (merge_short), longer
  // ones by the min-tree, after passes that may leave them shorter than 16: every length from 1
  // to 48 (FAST-like texts, mostly letters, so mostly one word), with monotone and shuffled
  // merges, each text encoded twice (a miss, then a hit of the word cache); and
  // one-character words, which take their character's token without the cache.
  const auto corpus = fast_corpus(21, 300, 60, 70, 30);
  BpeTrainerOptions options;
  options.vocab_size = 500;
  const BpeTokenizer trained = train_bpe(corpus, options);
  ASSERT_TRUE(trained.monotone_merges());
  auto shuffled = trained.merges();
  std::mt19937 rng(22);
  std::shuffle(shuffled.begin(), shuffled.end(), rng);
  const auto unordered = BpeTokenizer::from_vocab_and_merges(trained.vocab(), shuffled);
  ASSERT_FALSE(unordered.monotone_merges());
  for (const BpeTokenizer* tok : {&trained, &unordered}) {
    BpeTokenizer::Scratch scratch;  // one scratch: the second pass is served by the cache
    TokenIds ids;
    for (int pass = 0; pass < 2; ++pass) {
      std::mt19937 words(23);
      for (int length = 1; length <= 48; ++length) {
        for (int k = 0; k < 8; ++k) {
          const std::string word = fast_like_text(words, length, 70, 30);
          tok->encode(word, ids, scratch);
          EXPECT_EQ(ids, naive_encode(*tok, word)) << "length " << length << ": " << word;
        }
      }
    }
  }
}

TEST(BpeFastPaths, CacheHitAndMissGiveTheSameIds) {
  const BpeTokenizer tok = train_bpe(fast_corpus(5, 300, 30, 40, 80), BpeTrainerOptions{});
  const auto texts = fast_corpus(6, 200, 30, 40, 80);
  BpeTokenizer::Scratch scratch;
  TokenIds first;
  TokenIds again;
  for (const auto& text : texts) {
    tok.encode(text, first, scratch);  // misses, then cached
    const std::size_t cached = scratch.cache.size();
    ASSERT_GT(cached, 0u);
    tok.encode(text, again, scratch);  // every word a hit: nothing new is cached
    EXPECT_EQ(scratch.cache.size(), cached);
    EXPECT_EQ(first, again);
    EXPECT_EQ(first, tok.encode(text));  // a fresh scratch
    EXPECT_EQ(first, naive_encode(tok, text));
  }
}

TEST(BpeFastPaths, WordsMissingFromTheVocabularyAreCachedAsNoIds) {
  const auto tok = BpeTokenizer::from_vocab_and_merges(
      {"a", "b", "ab"}, std::vector<std::pair<std::string, std::string>>{{"a", "b"}});
  BpeTokenizer::Scratch scratch;
  TokenIds out;
  tok.encode("zz ab zz", out, scratch);
  EXPECT_EQ(out, (TokenIds{2}));
  const std::size_t cached = scratch.cache.size();
  tok.encode("zz ab zz", out, scratch);
  EXPECT_EQ(out, (TokenIds{2}));
  EXPECT_EQ(scratch.cache.size(), cached);
}

TEST(BpeFastPaths, AFullCacheEmptiesItselfAndKeepsTheIds) {
  const BpeTokenizer tok = train_bpe(fast_corpus(7, 300, 30, 40, 80), BpeTrainerOptions{});
  BpeTokenizer::Scratch scratch;
  scratch.cache.set_capacity(5);
  TokenIds out;
  for (const auto& text : fast_corpus(8, 300, 30, 40, 80)) {
    tok.encode(text, out, scratch);
    EXPECT_LE(scratch.cache.size(), 5u);
    EXPECT_EQ(out, tok.encode(text));
  }
  EXPECT_GT(scratch.cache.evictions(), 0u);
  scratch.clear_cache();
  EXPECT_EQ(scratch.cache.size(), 0u);
}

TEST(BpeFastPaths, OneScratchServesSeveralTokenizers) {
  const auto corpus = fast_corpus(9, 300, 30, 40, 80);
  const BpeTokenizer a = train_bpe(corpus, BpeTrainerOptions{});
  BpeTrainerOptions small;
  small.vocab_size = 300;
  const BpeTokenizer b = train_bpe(corpus, small);
  BpeTokenizer::Scratch scratch;
  TokenIds out;
  std::size_t differ = 0;
  for (const auto& text : fast_corpus(10, 100, 30, 40, 80)) {
    a.encode(text, out, scratch);
    EXPECT_EQ(out, a.encode(text));
    const TokenIds from_a = out;
    b.encode(text, out, scratch);
    EXPECT_EQ(out, b.encode(text));
    differ += from_a != out ? 1 : 0;
  }
  EXPECT_GT(differ, 0u);  // the two vocabularies really encode differently
}

TEST(BpeFastPaths, CopiesShareTheCacheMovesAndRebuildsDoNot) {
  const auto corpus = fast_corpus(11, 200, 30, 40, 80);
  BpeTokenizer a = train_bpe(corpus, BpeTrainerOptions{});
  BpeTokenizer::Scratch scratch;
  TokenIds out;
  const std::string text = corpus.front();
  a.encode(text, out, scratch);
  const TokenIds expected = out;
  const BpeTokenizer copy = a;
  copy.encode(text, out, scratch);
  EXPECT_EQ(out, expected);
  BpeTokenizer moved = std::move(a);
  moved.encode(text, out, scratch);
  EXPECT_EQ(out, expected);
  // Another tokenizer assigned into `moved`: the scratch's words must not leak into it.
  BpeTrainerOptions tiny;
  tiny.vocab_size = 260;
  moved = train_bpe(corpus, tiny);
  moved.encode(text, out, scratch);
  EXPECT_EQ(out, moved.encode(text));
  EXPECT_NE(out, expected);
}

TEST(BpeFastPaths, EncodeCodePointsEqualsEncodeOfTheText) {
  const BpeTokenizer tok = train_bpe(fast_corpus(12, 300, 30, 40, 80), BpeTrainerOptions{});
  BpeModelOptions prefixed = tok.options();
  prefixed.byte_level.add_prefix_space = true;
  const auto with_prefix = BpeTokenizer::from_vocab_and_merges(tok.vocab(), tok.merges(), prefixed);
  std::mt19937 rng(13);
  BpeTokenizer::Scratch scratch;
  TokenIds from_text;
  TokenIds from_codes;
  for (int i = 0; i < 200; ++i) {
    const std::string text =
        i % 2 == 0 ? fast_like_text(rng, 1 + i % 40, 40, 80) : mixed_text(rng, 1 + i % 40, 0x3000);
    std::vector<char32_t> codes;
    detail::decode_utf8(text, codes);
    for (const BpeTokenizer* t : {&tok, &with_prefix}) {
      t->encode(text, from_text, scratch);
      t->encode_code_points(codes, from_codes, scratch);
      EXPECT_EQ(from_codes, from_text);
    }
  }
  // Values that are not scalar values read as the text path reads their bytes.
  const std::vector<char32_t> odd = {U'a', 0xD800, U'b', 0x110000, U' ', 0xDFFF};
  std::string text;
  for (const char32_t c : odd) detail::append_utf8(c, text);
  tok.encode_code_points(odd, from_codes, scratch);
  EXPECT_EQ(from_codes, tok.encode(text));
  tok.encode_code_points({}, from_codes, scratch);
  EXPECT_TRUE(from_codes.empty());
}

// decode without the fast paths: the BPE's bytes, UTF-8, dequantize, inverse DCT.
ActionChunk decode_through_bytes(const FastTokenizer& tok, const TokenIds& ids, ChunkShape shape) {
  std::string bytes;
  EXPECT_TRUE(tok.bpe().decode_bytes(ids, bytes));
  std::vector<char32_t> codes;
  EXPECT_TRUE(decode_utf8(bytes, Utf8Errors::reject, codes));
  lrft::core::Chunk<double> coeff(shape.horizon, shape.dim);
  dequantize<double>(codes, tok.min_token(), tok.scale(), coeff);
  return idct_ortho<double>(coeff);
}

bool same_bits(const ActionChunk& a, const ActionChunk& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::memcmp(a.data(), b.data(), static_cast<std::size_t>(a.size()) * sizeof(double)) == 0;
}

TEST(FastTokenizerFastPaths, EncodeAndDecodeEqualThePlainPipelineBitForBit) {
  for (const auto& [h, d] : {std::pair{10, 7}, std::pair{16, 3}}) {
    const auto train = random_walks(300, h, d, 20 + static_cast<std::uint64_t>(h));
    for (const std::vector<double>& scale :
         {std::vector<double>{10.0}, std::vector<double>(static_cast<std::size_t>(d), 7.0)}) {
      FastFitOptions fit;
      fit.vocab_size = 600;
      fit.scale = scale;
      if (scale.size() > 1) fit.scale[1] = 13.0;
      fit.threads = 1;
      const FastTokenizer tok = FastTokenizer::fit(train, fit);
      FastTokenizer::Scratch scratch;  // reused for every chunk, both directions
      TokenIds ids;
      ActionChunk out;
      // The training chunks (strict decode needs coefficients inside the fitted alphabet).
      for (const auto& chunk : std::span(train).first(100)) {
        ASSERT_TRUE(tok.encode_into(chunk, ids, scratch));
        // encode = the BPE on the UTF-8 text of the shifted, rounded DCT coefficients
        lrft::core::Chunk<double> coeff(h, d);
        lrft::core::Chunk<double> q(h, d);
        dct_ortho<double>(chunk, coeff);
        scale_and_round<double>(coeff, tok.scale(), q);
        std::vector<char32_t> codes;
        ASSERT_TRUE(to_code_points(q, tok.min_token(), codes));
        std::string text;
        code_points_to_utf8(codes, text);
        EXPECT_EQ(ids, tok.bpe().encode(text));
        const auto decoded = tok.decode_into(ids, {h, d}, out, scratch);
        ASSERT_TRUE(decoded) << decoded.error().message;
        EXPECT_TRUE(same_bits(out, decode_through_bytes(tok, ids, {h, d})));
      }
    }
  }
}

TEST(FastTokenizerFastPaths, TokensThatSplitACharacterDecodeThroughTheBytes) {
  // No merges (min_frequency out of reach): a coefficient above U+007F becomes two byte
  // tokens, neither valid UTF-8 alone, so decode takes the bytes path.
  const auto train = random_walks(50, 4, 2, 5);
  FastFitOptions fit;
  fit.vocab_size = 2048;
  fit.scale = {100.0};  // a wide alphabet: code points up to a few hundred
  fit.min_frequency = 1000000000;
  fit.threads = 1;
  const FastTokenizer tok = FastTokenizer::fit(train, fit);
  FastTokenizer::Scratch scratch;
  TokenIds ids;
  ActionChunk out;
  int split = 0;
  std::string bytes;
  for (const auto& chunk : train) {
    ASSERT_TRUE(tok.encode_into(chunk, ids, scratch));
    for (const auto id : ids) {
      ASSERT_TRUE(tok.bpe().decode_bytes(TokenIds{id}, bytes));
      split += detail::is_valid_utf8(bytes) ? 0 : 1;
    }
    ASSERT_TRUE(tok.decode_into(ids, {4, 2}, out, scratch));
    EXPECT_TRUE(same_bits(out, decode_through_bytes(tok, ids, {4, 2})));
  }
  EXPECT_GT(split, 0);
  // A lone lead byte is still invalid UTF-8 in strict mode.
  std::optional<lrft::core::TokenId> lead;
  for (std::size_t i = 0; i < tok.vocab_size() && !lead; ++i) {
    const auto id = static_cast<lrft::core::TokenId>(i);
    ASSERT_TRUE(tok.bpe().decode_bytes(TokenIds{id}, bytes));
    if (bytes.size() == 1 && static_cast<unsigned char>(bytes[0]) >= 0xC2 &&
        static_cast<unsigned char>(bytes[0]) <= 0xDF)
      lead = id;
  }
  ASSERT_TRUE(lead.has_value());
  const auto r = tok.decode_into(TokenIds(8, *lead), {4, 2}, out, scratch);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, lrft::core::Errc::invalid_utf8);
}

TEST(FastTokenizerFastPaths, OneScratchServesSeveralFastTokenizers) {
  const auto train = random_walks(300, 10, 7, 30);
  FastFitOptions big;
  big.vocab_size = 1024;
  big.threads = 1;
  FastFitOptions small = big;
  small.vocab_size = 400;
  const FastTokenizer a = FastTokenizer::fit(train, big);
  const FastTokenizer b = FastTokenizer::fit(train, small);
  FastTokenizer::Scratch scratch;
  TokenIds ids;
  for (const auto& chunk : random_walks(50, 10, 7, 31)) {
    for (const FastTokenizer* t : {&a, &b, &a}) {
      ASSERT_TRUE(t->encode_into(chunk, ids, scratch));
      EXPECT_EQ(ids, t->encode(chunk).value());
    }
  }
}

}  // namespace
