#include "lrft/core/result.hpp"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace lrft::core {
namespace {

Result<int> parse_digit(char c) {
  if (c < '0' || c > '9') return fail(Errc::invalid_argument, std::string("not a digit: ") + c);
  return c - '0';
}

TEST(Result, HoldsValue) {
  auto r = parse_digit('7');
  ASSERT_TRUE(r.has_value());
  EXPECT_TRUE(static_cast<bool>(r));
  EXPECT_EQ(*r, 7);
  EXPECT_EQ(r.value_or(-1), 7);
}

TEST(Result, HoldsError) {
  auto r = parse_digit('x');
  ASSERT_FALSE(r.has_value());
  EXPECT_EQ(r.error().code, Errc::invalid_argument);
  EXPECT_EQ(r.error().message, "not a digit: x");
  EXPECT_EQ(r.value_or(-1), -1);
}

TEST(Result, MovesValueOut) {
  Result<std::vector<int>> r(std::vector<int>{1, 2, 3});
  std::vector<int> v = std::move(r).value();
  EXPECT_EQ(v.size(), 3U);
  EXPECT_EQ(r->size(), 0U);  // moved-from but still a value
}

TEST(Result, VoidResult) {
  Result<void> good = ok();
  EXPECT_TRUE(good.has_value());
  Result<void> bad = fail(Errc::wrong_count, "7 coefficients, expected 70");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, Errc::wrong_count);
}

TEST(Result, ErrorCodesHaveStableNames) {
  EXPECT_EQ(to_string(Errc::invalid_utf8), "invalid_utf8");
  EXPECT_EQ(to_string(Errc::wrong_count), "wrong_count");
  EXPECT_EQ(to_string(Errc::not_scalar_value), "not_scalar_value");
}

TEST(ResultDeathTest, ValueOfFailedResultAsserts) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  auto r = parse_digit('x');
  EXPECT_DEATH({ [[maybe_unused]] int v = r.value(); }, "failed result");
}

}  // namespace
}  // namespace lrft::core
