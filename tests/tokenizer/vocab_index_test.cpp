// detail::VocabIndex, the vocabulary's token -> id table: every token is found at its id,
// nothing else is found, the first token equal to an earlier one is named.
#include <lrft/tokenizer/detail/vocab_index.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

namespace {

using lrft::tokenizer::detail::VocabIndex;

std::string random_token(std::mt19937& rng) {
  std::string s;
  for (int k = std::uniform_int_distribution<int>(0, 24)(rng); k > 0; --k)
    s += static_cast<char>(std::uniform_int_distribution<int>(0, 255)(rng) % 6 + 'a');
  return s;
}

TEST(VocabIndex, FindsEveryTokenAtItsIdAndNothingElse) {
  std::mt19937 rng(3);
  for (const std::size_t size : {0, 1, 7, 8, 9, 1000, 30000}) {
    std::set<std::string> distinct;
    while (distinct.size() < size) distinct.insert(random_token(rng));
    std::vector<std::string> tokens(distinct.begin(), distinct.end());
    std::shuffle(tokens.begin(), tokens.end(), rng);
    VocabIndex index;
    ASSERT_EQ(index.build(tokens), -1);
    for (std::size_t i = 0; i < tokens.size(); ++i)
      ASSERT_EQ(index.find(tokens[i], tokens), static_cast<lrft::core::TokenId>(i));
    for (int k = 0; k < 2000; ++k) {
      const std::string probe = random_token(rng) + "z";  // no token has a z
      ASSERT_EQ(index.find(probe, tokens), -1);
    }
    // Neighbouring texts (a letter more or less), found exactly when they are tokens.
    std::map<std::string, lrft::core::TokenId> id_of;
    for (std::size_t i = 0; i < tokens.size(); ++i)
      id_of[tokens[i]] = static_cast<lrft::core::TokenId>(i);
    for (std::size_t i = 0; i < tokens.size() && i < 500; ++i) {
      for (const std::string& probe :
           {tokens[i] + "a", tokens[i].substr(0, tokens[i].size() / 2), "b" + tokens[i]}) {
        const auto it = id_of.find(probe);
        ASSERT_EQ(index.find(probe, tokens), it == id_of.end() ? -1 : it->second) << probe;
      }
    }
  }
}

TEST(VocabIndex, NamesTheFirstTokenSeenTwice) {
  const std::vector<std::string> tokens = {"a", "b", "", "ab", "b", "", "a"};
  VocabIndex index;
  EXPECT_EQ(index.build(tokens), 4);
  EXPECT_EQ(index.build({"", ""}), 1);
  EXPECT_EQ(index.build({"x"}), -1);
}

TEST(VocabIndex, AnEmptyIndexFindsNothing) {
  const VocabIndex index;
  const std::vector<std::string> tokens = {"a"};
  EXPECT_EQ(index.find("a", tokens), -1);
  EXPECT_EQ(index.find("", tokens), -1);
}

}  // namespace
