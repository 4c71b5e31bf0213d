#include <lrft/tokenizer/quantize.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cfenv>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace {

using namespace lrft::tokenizer;
using lrft::core::Errc;

TEST(Quantize, RoundsHalfToEvenLikeNumpy) {
  EXPECT_EQ(round_half_even(0.5), 0.0);
  EXPECT_EQ(round_half_even(1.5), 2.0);
  EXPECT_EQ(round_half_even(2.5), 2.0);
  EXPECT_EQ(round_half_even(-0.5), -0.0);
  EXPECT_EQ(round_half_even(-1.5), -2.0);
  EXPECT_EQ(round_half_even(-2.5), -2.0);
  EXPECT_EQ(round_half_even(2.5000000000000004), 3.0);
  EXPECT_EQ(round_half_even(0.49999999999999994), 0.0);
  EXPECT_EQ(round_half_even(2.5f), 2.0f);
}

TEST(Quantize, ScalesPerDimensionAndFlattensFrequencyMajor) {
  Eigen::MatrixXd coeff(2, 3);
  coeff << 0.14, -0.26, 1.0, 0.05, 0.35, -0.04;
  Eigen::MatrixXd q(2, 3);
  const std::vector<double> scale{10.0, 10.0, 100.0};
  scale_and_round<double>(coeff, scale, q);
  Eigen::MatrixXd expected(2, 3);
  expected << 1, -3, 100, 0, 4, -4;
  EXPECT_EQ(q, expected);
  std::vector<char32_t> codes;
  ASSERT_TRUE(to_code_points(q, -3, codes));
  EXPECT_EQ(codes, (std::vector<char32_t>{4, 0, 103, 3, 7, 0}));
  Eigen::MatrixXd back(2, 3);
  dequantize<double>(codes, -3, scale, back);
  Eigen::MatrixXd expected_back(2, 3);
  expected_back << 0.1, -0.3, 1.0, 0.0, 0.4, -0.03;  // -4 clamped to the alphabet's bottom -3
  EXPECT_LE((back - expected_back).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(Quantize, ScalarScaleAppliesToEveryDimension) {
  Eigen::MatrixXd coeff = Eigen::MatrixXd::Constant(3, 2, 0.25);
  Eigen::MatrixXd q(3, 2);
  const std::vector<double> scale{10.0};
  scale_and_round<double>(coeff, scale, q);
  EXPECT_EQ(q, Eigen::MatrixXd::Constant(3, 2, 2.0));  // 2.5 -> 2
}

TEST(Quantize, RejectsBadScales) {
  Eigen::MatrixXd coeff = Eigen::MatrixXd::Zero(2, 3);
  Eigen::MatrixXd q(2, 3);
  EXPECT_THROW(scale_and_round<double>(coeff, std::vector<double>{1.0, 2.0}, q),
               lrft::core::InvalidArgument);
  EXPECT_THROW(scale_and_round<double>(coeff, std::vector<double>{}, q),
               lrft::core::InvalidArgument);
  EXPECT_THROW(scale_and_round<double>(coeff, std::vector<double>{0.0}, q),
               lrft::core::InvalidArgument);
  EXPECT_THROW(scale_and_round<double>(coeff, std::vector<double>{std::nan("")}, q),
               lrft::core::InvalidArgument);
  Eigen::MatrixXd wrong(3, 3);
  EXPECT_THROW(scale_and_round<double>(coeff, std::vector<double>{1.0}, wrong),
               lrft::core::InvalidArgument);
  std::vector<char32_t> codes(5, 0);
  EXPECT_THROW(dequantize<double>(codes, 0, std::vector<double>{1.0}, q),
               lrft::core::InvalidArgument);
}

TEST(Quantize, NonScalarValuesAndNonFiniteAreErrors) {
  std::vector<char32_t> codes;
  Eigen::MatrixXd q(1, 1);
  q(0, 0) = 0xD800;
  auto r = to_code_points(q, 0, codes);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::not_scalar_value);
  q(0, 0) = 0xDFFF + 10;
  r = to_code_points(q, 10, codes);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::not_scalar_value);
  q(0, 0) = 0x110000;
  r = to_code_points(q, 0, codes);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::not_scalar_value);
  q(0, 0) = 1e300;
  r = to_code_points(q, 0, codes);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::not_scalar_value);
  q(0, 0) = std::numeric_limits<double>::quiet_NaN();
  r = to_code_points(q, 0, codes);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::non_finite);
  q(0, 0) = -std::numeric_limits<double>::infinity();
  r = to_code_points(q, 0, codes);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::non_finite);
  q(0, 0) = 0xD7FF;
  ASSERT_TRUE(to_code_points(q, 0, codes));
  q(0, 0) = -1e300;  // clamps to 0 as the reference's np.maximum does
  ASSERT_TRUE(to_code_points(q, 0, codes));
  EXPECT_EQ(codes[0], 0U);
  q(0, 0) = 0x10FFFF;
  ASSERT_TRUE(to_code_points(q, 0, codes));
}

TEST(Quantize, OneBadValueAmongManyIsFoundAndNamed) {
  // A chunk of values below the surrogates takes a path without per-value checks; one value
  // anywhere that is not finite or not a scalar value once shifted must still fail, naming it.
  Eigen::MatrixXd q(50, 14);
  for (Eigen::Index d = 0; d < q.cols(); ++d) {
    for (Eigen::Index k = 0; k < q.rows(); ++k)
      q(k, d) = static_cast<double>((k * 37 + d * 11) % 900) - 500.0;
  }
  std::vector<char32_t> codes;
  ASSERT_TRUE(to_code_points(q, -354, codes));
  for (Eigen::Index k = 0; k < q.rows(); ++k) {
    for (Eigen::Index d = 0; d < q.cols(); ++d) {
      EXPECT_EQ(codes[static_cast<std::size_t>(k * q.cols() + d)],
                static_cast<char32_t>(std::max(q(k, d) + 354.0, 0.0)));
    }
  }
  const struct {
    double value;
    Errc code;
  } bad[] = {{std::numeric_limits<double>::quiet_NaN(), Errc::non_finite},
             {std::numeric_limits<double>::infinity(), Errc::non_finite},
             {-std::numeric_limits<double>::infinity(), Errc::non_finite},
             {0xD800 - 354.0, Errc::not_scalar_value},
             {0x110000 - 354.0, Errc::not_scalar_value}};
  for (const auto& [value, code] : bad) {
    for (const auto& [k, d] : {std::pair<Eigen::Index, Eigen::Index>{0, 0}, {17, 5}, {49, 13}}) {
      Eigen::MatrixXd with = q;
      with(k, d) = value;
      const auto r = to_code_points(with, -354, codes);
      ASSERT_FALSE(r) << value;
      EXPECT_EQ(r.error().code, code) << value;
      EXPECT_NE(r.error().message.find("frequency " + std::to_string(k) + ", dimension " +
                                       std::to_string(d)),
                std::string::npos)
          << r.error().message;
    }
  }
  // At the edges of the fast path: just below the surrogates, and past them at a valid value.
  Eigen::MatrixXd edge = q;
  edge(3, 4) = 0xD7FF - 354.0;
  ASSERT_TRUE(to_code_points(edge, -354, codes));
  EXPECT_EQ(codes[3 * 14 + 4], 0xD7FFu);
  edge(3, 4) = 0xE000 - 354.0;
  ASSERT_TRUE(to_code_points(edge, -354, codes));
  EXPECT_EQ(codes[3 * 14 + 4], 0xE000u);
  EXPECT_EQ(codes[0], static_cast<char32_t>(std::max(q(0, 0) + 354.0, 0.0)));
}

TEST(Quantize, Utf8EncodesEveryLength) {
  std::string s;
  code_points_to_utf8(std::vector<char32_t>{0x41, 0xE9, 0x20AC, 0x1F600, 0}, s);
  EXPECT_EQ(s, std::string("A\xC3\xA9\xE2\x82\xAC\xF0\x9F\x98\x80", 10) + std::string(1, '\0'));
  std::vector<char32_t> back;
  ASSERT_TRUE(decode_utf8(s, Utf8Errors::reject, back));
  EXPECT_EQ(back, (std::vector<char32_t>{0x41, 0xE9, 0x20AC, 0x1F600, 0}));
}

TEST(Quantize, Utf8DecodingRejectsOrReplacesLikeRust) {
  std::vector<char32_t> out;
  struct Case {
    std::string bytes;
    std::vector<char32_t> lossy;
  };
  const std::vector<Case> cases = {
      {"\x80", {0xFFFD}},
      {"a\xC3", {'a', 0xFFFD}},
      {"\xE2\x82", {0xFFFD}},  // one maximal subpart
      {"\xE2\x82z", {0xFFFD, 'z'}},
      {"\xC0\x80", {0xFFFD, 0xFFFD}},              // overlong: C0 never starts a sequence
      {"\xED\xA0\x80", {0xFFFD, 0xFFFD, 0xFFFD}},  // a surrogate
      {"\xF4\x90\x80\x80", {0xFFFD, 0xFFFD, 0xFFFD, 0xFFFD}},  // above U+10FFFF
      {"\xF0\x9F\x98", {0xFFFD}},
      {"\xF0\x9F\x98\xC3\xA9", {0xFFFD, 0xE9}},
      {"\xFF\xFE", {0xFFFD, 0xFFFD}},
  };
  for (const auto& c : cases) {
    auto strict = decode_utf8(c.bytes, Utf8Errors::reject, out);
    ASSERT_FALSE(strict);
    EXPECT_EQ(strict.error().code, Errc::invalid_utf8);
    ASSERT_TRUE(decode_utf8(c.bytes, Utf8Errors::replace, out));
    EXPECT_EQ(out, c.lossy);
  }
}

TEST(Quantize, Utf8RejectionNamesTheOffsetAndKeepsAWrittenReplacementCharacter) {
  std::vector<char32_t> out;
  // U+FFFD written out is valid UTF-8; only an ill-formed sequence is an error.
  ASSERT_TRUE(decode_utf8("a\xEF\xBF\xBDz", Utf8Errors::reject, out));
  EXPECT_EQ(out, (std::vector<char32_t>{'a', 0xFFFD, 'z'}));
  const auto bad = decode_utf8("ab\xEF\xBF\xBD\xE2\x82z", Utf8Errors::reject, out);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("at byte 5"), std::string::npos) << bad.error().message;
}

}  // namespace
