#include "lrft/core/rng.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace lrft::core {
namespace {

static_assert(std::uniform_random_bit_generator<Rng>);

TEST(Rng, SameSeedSameStream) {
  Rng a(42), b(42), c(43);
  bool differs = false;
  for (int i = 0; i < 100; ++i) {
    const auto x = a();
    EXPECT_EQ(x, b());
    differs = differs || x != c();
  }
  EXPECT_TRUE(differs);
}

TEST(Rng, StreamIsPinnedAcrossPlatforms) {
  // xoshiro256** with its state filled by SplitMix64 from the seed; the values were computed by
  // an independent Python transcription of Vigna's reference code. Pinned, so that a seed
  // names the same experiment on every platform and standard library.
  Rng rng(0);
  EXPECT_EQ(rng(), 0x99ec5f36cb75f2b4ULL);
  EXPECT_EQ(rng(), 0xbf6e1f784956452aULL);
  EXPECT_EQ(rng(), 0x1a5f849d4933e6e0ULL);
}

TEST(Rng, ReseedRestarts) {
  Rng rng(7);
  const auto first = rng();
  rng();
  rng.reseed(7);
  EXPECT_EQ(rng(), first);
}

TEST(Rng, UniformInUnitInterval) {
  Rng rng(1);
  double sum = 0.0;
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    const double u = rng.uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
  }
  EXPECT_NEAR(sum / n, 0.5, 0.01);
}

TEST(Rng, NormalMoments) {
  Rng rng(2);
  const int n = 200000;
  double sum = 0.0, sum2 = 0.0;
  for (int i = 0; i < n; ++i) {
    const double x = rng.normal(1.0, 2.0);
    sum += x;
    sum2 += x * x;
  }
  const double mean = sum / n;
  EXPECT_NEAR(mean, 1.0, 0.02);
  EXPECT_NEAR(std::sqrt(sum2 / n - mean * mean), 2.0, 0.02);
}

TEST(Rng, BelowIsUniformAndInRange) {
  Rng rng(3);
  std::vector<int> counts(7, 0);
  for (int i = 0; i < 70000; ++i) {
    const auto k = rng.below(7);
    ASSERT_LT(k, 7U);
    ++counts[k];
  }
  for (int c : counts) EXPECT_NEAR(c, 10000, 500);
  EXPECT_THROW(rng.below(0), InvalidArgument);
}

TEST(Rng, CategoricalFollowsWeights) {
  Rng rng(4);
  const std::vector<double> w = {0.0, 1.0, 3.0, 0.0};
  std::vector<int> counts(4, 0);
  for (int i = 0; i < 40000; ++i) ++counts[rng.categorical(w)];
  EXPECT_EQ(counts[0], 0);
  EXPECT_EQ(counts[3], 0);
  EXPECT_NEAR(counts[2] / 40000.0, 0.75, 0.01);
}

TEST(Rng, CategoricalRejectsBadWeights) {
  Rng rng(5);
  EXPECT_THROW(rng.categorical(std::vector<double>{0.0, 0.0}), InvalidArgument);
  EXPECT_THROW(rng.categorical(std::vector<double>{1.0, -1.0}), InvalidArgument);
  EXPECT_THROW(rng.categorical(std::vector<double>{1.0, std::nan("")}), InvalidArgument);
  EXPECT_THROW(rng.categorical(std::vector<double>{}), InvalidArgument);
}

TEST(Rng, SplitGivesIndependentDeterministicStreams) {
  const Rng parent(9);
  Rng a = parent.split(0), b = parent.split(1), a2 = parent.split(0);
  const auto x = a();
  EXPECT_EQ(x, a2());
  EXPECT_NE(x, b());
}

}  // namespace
}  // namespace lrft::core
