// The BPE encoder's pair map (detail/pair_map.hpp) against std::map: present pairs give their
// value, overwritten pairs their last one, absent pairs nothing, whether the Bloom filter in
// front of the slots lets them through or not (a map of every size up to past the filter's
// minimum, and one with adversarial keys: ids at both ends of 32 bits).
#include <lrft/tokenizer/detail/pair_map.hpp>

#include <gtest/gtest.h>

#include <cstdint>
#include <map>
#include <random>
#include <utility>

namespace {

using lrft::tokenizer::detail::MergeValue;
using lrft::tokenizer::detail::PairMap;

void check_against_std_map(std::size_t count, std::uint32_t id_range, std::mt19937& rng) {
  std::uniform_int_distribution<std::uint32_t> id(0, id_range - 1);
  std::map<std::pair<std::uint32_t, std::uint32_t>, MergeValue> expected;
  PairMap map;
  map.reset(count);
  for (std::uint32_t rank = 0; expected.size() < count; ++rank) {
    const std::uint32_t a = id(rng);
    const std::uint32_t b = id(rng);
    const MergeValue value{rank, id(rng)};
    map.insert_or_assign(a, b, value);
    expected[{a, b}] = value;  // a pair inserted twice keeps its later value, as the map does
  }
  ASSERT_EQ(map.size(), expected.size());
  for (const auto& [key, value] : expected) {
    const MergeValue* found = map.find(key.first, key.second);
    ASSERT_NE(found, nullptr) << count << ": (" << key.first << ", " << key.second << ")";
    EXPECT_EQ(found->rank, value.rank);
    EXPECT_EQ(found->id, value.id);
  }
  // Many more absent pairs than present ones: the filter rejects most, the slots the rest.
  for (int i = 0; i < 20000; ++i) {
    const std::uint32_t a = id(rng);
    const std::uint32_t b = id(rng);
    const auto it = expected.find({a, b});
    const MergeValue* found = map.find(a, b);
    ASSERT_EQ(found != nullptr, it != expected.end()) << count << ": (" << a << ", " << b << ")";
    if (found != nullptr) {
      EXPECT_EQ(found->rank, it->second.rank);
    }
  }
}

TEST(PairMap, AgreesWithStdMapAtEverySize) {
  std::mt19937 rng(3);
  for (std::size_t count : {1u, 2u, 7u, 100u, 1000u, 8191u, 8192u, 8193u, 30000u}) {
    check_against_std_map(count, 400, rng);  // small ids: a dense corner of the key space
    check_against_std_map(count, 70000, rng);
  }
}

TEST(PairMap, KeysAtTheEndsOfTheirRange) {
  PairMap map;
  map.reset(4);
  const std::uint32_t top = 0xFFFFFFFEu;
  map.insert_or_assign(0, 0, MergeValue{0, 1});
  map.insert_or_assign(top, top, MergeValue{1, 2});
  map.insert_or_assign(0, top, MergeValue{2, 3});
  map.insert_or_assign(0, 0, MergeValue{3, 4});  // overwritten
  EXPECT_EQ(map.size(), 3u);
  ASSERT_NE(map.find(0, 0), nullptr);
  EXPECT_EQ(map.find(0, 0)->rank, 3u);
  ASSERT_NE(map.find(top, top), nullptr);
  EXPECT_EQ(map.find(top, top)->id, 2u);
  ASSERT_NE(map.find(0, top), nullptr);
  EXPECT_EQ(map.find(top, 0), nullptr);
  EXPECT_EQ(map.find(1, 0), nullptr);
}

TEST(PairMap, EmptyMapsFindNothing) {
  const PairMap never_reset;
  EXPECT_EQ(never_reset.find(0, 0), nullptr);
  PairMap map;
  map.reset(0);
  EXPECT_EQ(map.find(0, 0), nullptr);
  EXPECT_EQ(map.size(), 0u);
}

}  // namespace
