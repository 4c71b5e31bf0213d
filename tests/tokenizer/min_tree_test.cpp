// The BPE encoder's min-tree (detail/min_tree.hpp) against the smallest key found by a scan,
// across the sizes where its levels change (8, 64, 512 keys) and for a tree reused at other sizes.
#include <lrft/tokenizer/detail/min_tree.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

namespace {

using lrft::tokenizer::detail::MinTree;

std::uint64_t scan_min(const std::vector<std::uint64_t>& keys) {
  return keys.empty() ? MinTree::kEmpty : *std::min_element(keys.begin(), keys.end());
}

// Fills a tree of `n` keys from `rng`, then changes random keys (some to kEmpty, some to values
// equal to others) and checks the minimum after each change.
void check_random_changes(MinTree& tree, std::size_t n, std::mt19937_64& rng) {
  std::uniform_int_distribution<std::uint64_t> value(0, 4 * n);  // repeats are likely
  std::uniform_int_distribution<std::size_t> index(0, n - 1);
  std::vector<std::uint64_t> keys(n);
  const auto span = tree.assign(n);
  ASSERT_EQ(span.size(), n);
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_EQ(span[i], MinTree::kEmpty);
    keys[i] = rng() % 5 == 0 ? MinTree::kEmpty : value(rng);
    span[i] = keys[i];
  }
  tree.build();
  ASSERT_EQ(tree.min(), scan_min(keys)) << "n " << n << " after build";
  for (std::size_t step = 0; step < 4 * n + 20; ++step) {
    const std::size_t i = index(rng);
    keys[i] = rng() % 3 == 0 ? MinTree::kEmpty : value(rng);
    tree.set(i, keys[i]);
    ASSERT_EQ(tree.key(i), keys[i]);
    ASSERT_EQ(tree.min(), scan_min(keys)) << "n " << n << " step " << step;
  }
  // Emptied smallest first, as the encoder consumes it.
  for (std::size_t i = 0; i < n; ++i) keys[i] = value(rng);
  for (std::size_t i = 0; i < n; ++i) tree.set(i, keys[i]);
  for (std::size_t step = 0; step < n; ++step) {
    const std::uint64_t m = tree.min();
    ASSERT_EQ(m, scan_min(keys));
    const auto at = static_cast<std::size_t>(std::find(keys.begin(), keys.end(), m) - keys.begin());
    keys[at] = MinTree::kEmpty;
    tree.set(at, MinTree::kEmpty);
  }
  EXPECT_EQ(tree.min(), MinTree::kEmpty);
}

TEST(MinTree, GivesTheSmallestKeyAfterEveryChange) {
  std::mt19937_64 rng(1);
  for (const std::size_t n : {1u, 2u, 7u, 8u, 9u, 63u, 64u, 65u, 200u, 511u, 512u, 513u, 4097u}) {
    MinTree tree;
    check_random_changes(tree, n, rng);
  }
}

TEST(MinTree, AReusedTreeStartsEmptyAtEverySize) {
  std::mt19937_64 rng(2);
  MinTree tree;
  for (const std::size_t n : {600u, 3u, 64u, 1u, 1000u, 9u}) check_random_changes(tree, n, rng);
}

TEST(MinTree, AnEmptyTreeHasNoMinimum) {
  MinTree tree;
  EXPECT_TRUE(tree.assign(0).empty());
  tree.build();
  EXPECT_EQ(tree.min(), MinTree::kEmpty);
  (void)tree.assign(5);
  tree.build();
  EXPECT_EQ(tree.min(), MinTree::kEmpty);
}

TEST(MinTree, TiesAreBrokenByTheLowBitsAsTheEncoderUsesThem) {
  // Keys (rank << 32 | position): the lowest rank first, then the leftmost position.
  MinTree tree;
  const auto keys = tree.assign(20);
  for (std::uint64_t pos = 0; pos < 20; ++pos) keys[pos] = (std::uint64_t{7} << 32) | pos;
  keys[13] = (std::uint64_t{3} << 32) | 13;
  keys[17] = (std::uint64_t{3} << 32) | 17;
  tree.build();
  EXPECT_EQ(tree.min(), (std::uint64_t{3} << 32) | 13);
  tree.set(13, MinTree::kEmpty);
  EXPECT_EQ(tree.min(), (std::uint64_t{3} << 32) | 17);
  tree.set(17, MinTree::kEmpty);
  EXPECT_EQ(tree.min(), (std::uint64_t{7} << 32) | 0);
}

}  // namespace
