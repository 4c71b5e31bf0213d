// Unit tests of train_bpe: Hugging Face's worked example, the stopping rules, the alphabet
// order, max_token_length, and round trips of the training texts.

#include "tokenizer/support_bpe.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/tokenizer/bpe_trainer.hpp>

#include <gtest/gtest.h>

#include <map>
#include <random>
#include <string>
#include <vector>

namespace {

using lrft::tokenizer::BpeTrainerOptions;
using lrft::tokenizer::ByteLevelOptions;
using lrft::tokenizer::train_bpe;
using Merges = std::vector<std::pair<std::string, std::string>>;

// The word counts of trainer.rs's test_train, one text per occurrence, kept whole.
std::vector<std::string> roses() {
  return {"roses", "are", "are", "red", "voilets", "blue", "BERT",
          "is",    "is",  "big", "and", "so",      "GPT-2"};
}

TEST(BpeTrainer, ReproducesHuggingFacesWorkedExample) {
  BpeTrainerOptions options;
  options.min_frequency = 2;
  options.byte_level = ByteLevelOptions{false, true, false};
  const auto tok = train_bpe(roses(), options);
  // The vocabulary and merges trainer.rs's test_train expects: the sorted alphabet, then
  // "re", "are", "is" (count 2 each; "re" wins the tie on the smaller pair ids).
  const std::vector<std::string> expected = {"-", "2", "B", "E", "G",  "P",   "R", "T", "a",
                                             "b", "d", "e", "g", "i",  "l",   "n", "o", "r",
                                             "s", "t", "u", "v", "re", "are", "is"};
  EXPECT_EQ(tok.vocab(), expected);
  EXPECT_EQ(tok.merges(), (Merges{{"r", "e"}, {"a", "re"}, {"i", "s"}}));
}

TEST(BpeTrainer, StopsAtTheVocabularySize) {
  BpeTrainerOptions options;
  options.byte_level = ByteLevelOptions{false, true, false};
  options.vocab_size = 23;
  const auto tok = train_bpe(roses(), options);
  EXPECT_EQ(tok.vocab_size(), 23u);
  EXPECT_EQ(tok.merges(), (Merges{{"r", "e"}}));
  // An alphabet already bigger than vocab_size is kept whole, with no merge.
  options.vocab_size = 5;
  EXPECT_EQ(train_bpe(roses(), options).vocab_size(), 22u);
}

TEST(BpeTrainer, MinFrequencyZeroMergesEveryPairSeenOnce) {
  BpeTrainerOptions options;
  options.byte_level = ByteLevelOptions{false, true, false};
  const auto tok = train_bpe(std::vector<std::string>{"abcd"}, options);
  // Every pair has count 1; ties go to the smaller id pair: a b (0, 1), then c d (2, 3) before
  // ab c (4, 2), then ab cd.
  EXPECT_EQ(tok.merges(), (Merges{{"a", "b"}, {"c", "d"}, {"ab", "cd"}}));
  EXPECT_EQ(tok.encode("abcd"), (lrft::core::TokenIds{6}));
}

TEST(BpeTrainer, InitialAlphabetIsAddedAndSortedWithTheWordsCharacters) {
  BpeTrainerOptions options;
  options.byte_level = ByteLevelOptions{false, true, false};
  options.initial_alphabet = {U'z', 0x0, U'b', 0x2FF, U'b'};
  const auto tok = train_bpe(std::vector<std::string>{"cb"}, options);
  using lrft::testing_support::utf8;
  const std::vector<std::string> alphabet = {utf8(0), "b", "c", "z", utf8(0x2FF), "cb"};
  EXPECT_EQ(tok.vocab(), alphabet);
  EXPECT_THROW(
      (void)train_bpe(std::vector<std::string>{"a"}, BpeTrainerOptions{30000, 0, {0xD800}, {}, {}}),
      lrft::core::InvalidArgument);
  EXPECT_THROW((void)train_bpe(std::vector<std::string>{"a"},
                               BpeTrainerOptions{30000, 0, {0x110000}, {}, {}}),
               lrft::core::InvalidArgument);
}

TEST(BpeTrainer, MaxTokenLengthBoundsTheMergedTokens) {
  std::mt19937 rng(1);
  std::vector<std::string> texts;
  for (int i = 0; i < 200; ++i)
    texts.push_back(lrft::testing_support::fast_like_text(rng, 30, 300, 600));
  for (const std::size_t max_length : {2u, 3u, 5u}) {
    BpeTrainerOptions options;
    options.max_token_length = max_length;
    const auto tok = train_bpe(texts, options);
    for (const auto& [a, b] : tok.merges()) {
      std::vector<char32_t> cps;
      lrft::tokenizer::detail::decode_utf8(a + b, cps);
      // Pairs of two single characters are counted before any length check (as in
      // trainer.rs); later ones only while shorter than max_token_length.
      EXPECT_TRUE(cps.size() == 2 || cps.size() < max_length)
          << a << b << " with max " << max_length;
    }
  }
}

TEST(BpeTrainer, TrainedTokenizerRoundTripsItsTrainingTexts) {
  std::mt19937 rng(2);
  std::vector<std::string> texts;
  for (int i = 0; i < 300; ++i)
    texts.push_back(lrft::testing_support::fast_like_text(rng, 70, 354, 720));
  BpeTrainerOptions options;
  options.vocab_size = 1024;
  options.min_frequency = 2;
  options.max_token_length = 10000;
  for (char32_t c = 0; c < 720; ++c) options.initial_alphabet.push_back(c);
  const auto tok = train_bpe(texts, options);
  EXPECT_EQ(tok.vocab_size(), 1024u);
  for (const auto& text : texts) {
    const auto ids = tok.encode(text);
    EXPECT_LT(ids.size(), 140u);  // merges do compress
    EXPECT_EQ(tok.decode(ids).value(), text);
  }
}

TEST(BpeTrainer, CountsEveryTextAsASequence) {
  // "ab ab" pre-tokenizes to "ab", "Ġab": the pair a b has count 2 and merges first.
  const auto tok = train_bpe(std::vector<std::string>{"ab ab", "xy"}, BpeTrainerOptions{});
  ASSERT_FALSE(tok.merges().empty());
  EXPECT_EQ(tok.merges()[0], (std::pair<std::string, std::string>{"a", "b"}));
  EXPECT_EQ(train_bpe(std::vector<std::string>{}, BpeTrainerOptions{}).vocab_size(), 0u);
}

}  // namespace
