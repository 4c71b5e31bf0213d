#include "lrft/core/normalizer.hpp"

#include "support/process.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace lrft::core {
namespace {

using testing_support::TempDir;
using testing_support::write_file;

TEST(QuantileNormalizer, OpenpiFormulaAndInverse) {
  const QuantileNormalizer n({0.0, -2.0}, {1.0, 2.0});
  ActionChunk x(3, 2);
  x << 0.0, -2.0,  //
      1.0, 2.0,    //
      0.5, 0.0;
  const auto y = n.normalize<double>(x);
  ASSERT_TRUE(y);
  EXPECT_DOUBLE_EQ((*y)(0, 0), -1.0);
  EXPECT_DOUBLE_EQ((*y)(1, 0), (1.0 - 0.0) / (1.0 + 1e-6) * 2 - 1);
  EXPECT_DOUBLE_EQ((*y)(2, 1), (0.0 + 2.0) / (4.0 + 1e-6) * 2 - 1);
  const auto back = n.unnormalize<double>(*y);
  ASSERT_TRUE(back);
  EXPECT_LT((*back - x).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(QuantileNormalizer, FloatScalar) {
  const QuantileNormalizer n({0.0}, {2.0});
  Chunk<float> x(2, 1);
  x << 0.0F, 2.0F;
  const auto y = n.normalize<float>(x);
  ASSERT_TRUE(y);
  EXPECT_NEAR((*y)(0, 0), -1.0F, 1e-6F);
  EXPECT_NEAR((*y)(1, 0), 1.0F, 1e-6F);
}

TEST(QuantileNormalizer, FitMatchesLinearQuantiles) {
  Eigen::MatrixXd samples(101, 1);
  for (int i = 0; i <= 100; ++i) samples(i, 0) = 100 - i;  // 0..100, unsorted
  const auto n = QuantileNormalizer::fit(samples);
  EXPECT_DOUBLE_EQ(n.q01()[0], 1.0);
  EXPECT_DOUBLE_EQ(n.q99()[0], 99.0);
  Eigen::MatrixXd two(2, 1);
  two << 0.0, 10.0;
  const auto m = QuantileNormalizer::fit(two);
  EXPECT_DOUBLE_EQ(m.q01()[0], 0.1);  // numpy.quantile([0, 10], 0.01) == 0.1
  EXPECT_DOUBLE_EQ(m.q99()[0], 9.9);
}

TEST(QuantileNormalizer, PassThroughAndClip) {
  const QuantileNormalizer n({0.0, 0.0}, {1.0, 1.0}, {true, false}, /*clip=*/true);
  ActionChunk x(1, 2);
  x << 5.0, 0.7;
  const auto y = n.normalize<double>(x);
  ASSERT_TRUE(y);
  EXPECT_DOUBLE_EQ((*y)(0, 0), 1.0);  // clipped
  EXPECT_DOUBLE_EQ((*y)(0, 1), 0.7);  // not normalized
}

TEST(QuantileNormalizer, RejectsNonFiniteNamingTheDimension) {
  const QuantileNormalizer n({0.0, 0.0, 0.0}, {1.0, 1.0, 1.0});
  ActionChunk x = ActionChunk::Zero(2, 3);
  x(1, 2) = std::numeric_limits<double>::quiet_NaN();
  const auto y = n.normalize<double>(x);
  ASSERT_FALSE(y);
  EXPECT_EQ(y.error().code, Errc::non_finite);
  EXPECT_NE(y.error().message.find("dimension 2"), std::string::npos) << y.error().message;
  x(1, 2) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(n.unnormalize<double>(x));
}

TEST(QuantileNormalizer, RejectsWrongDimension) {
  const QuantileNormalizer n({0.0, 0.0}, {1.0, 1.0});
  const auto y = n.normalize<double>(ActionChunk::Zero(2, 3));
  ASSERT_FALSE(y);
  EXPECT_EQ(y.error().code, Errc::shape_mismatch);
  EXPECT_NE(y.error().message.find("3 dimensions"), std::string::npos);
}

TEST(QuantileNormalizer, ConstructorAndFitRejectBadStatistics) {
  EXPECT_THROW(QuantileNormalizer({0.0}, {1.0, 2.0}), InvalidArgument);
  EXPECT_THROW(QuantileNormalizer({1.0}, {0.0}), InvalidArgument);
  EXPECT_THROW(QuantileNormalizer({std::nan("")}, {0.0}), InvalidArgument);
  EXPECT_THROW(QuantileNormalizer({}, {}), InvalidArgument);
  Eigen::MatrixXd bad = Eigen::MatrixXd::Zero(3, 2);
  bad(1, 1) = std::numeric_limits<double>::infinity();
  try {
    (void)QuantileNormalizer::fit(bad);
    FAIL() << "fit accepted an infinite sample";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("dimension 1"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)QuantileNormalizer::fit(Eigen::MatrixXd(0, 2)), InvalidArgument);
}

TEST(QuantileNormalizer, SaveLoadRoundTrip) {
  TempDir dir;
  const QuantileNormalizer n({-0.1, 0.2}, {0.3, 0.9}, {true, false}, true);
  n.save(dir / "stats.json");
  const auto m = QuantileNormalizer::load(dir / "stats.json");
  EXPECT_EQ(m.q01(), n.q01());
  EXPECT_EQ(m.q99(), n.q99());
  EXPECT_EQ(m.normalized(), n.normalized());
  EXPECT_TRUE(m.clip());
}

void expect_file_error(const std::string& json, const std::string& field) {
  TempDir dir;
  write_file(dir / "stats.json", json);
  try {
    (void)QuantileNormalizer::load(dir / "stats.json");
    ADD_FAILURE() << "accepted " << json;
  } catch (const FileError& e) {
    EXPECT_EQ(e.field(), field) << e.what();
    EXPECT_NE(std::string(e.what()).find("stats.json"), std::string::npos) << e.what();
  }
}

TEST(QuantileNormalizer, MalformedFilesNameFileAndField) {
  expect_file_error(R"({"q99": [1.0]})", "q01");
  expect_file_error(R"({"q01": [0.0], "q99": "x"})", "q99");
  expect_file_error(R"({"q01": [0.0], "q99": [1.0, "a"]})", "q99[1]");
  expect_file_error(R"({"q01": [0.0], "q99": [1.0], "clip": 3})", "clip");
  expect_file_error(R"({"q01": [0.0], "q99": [1.0], "extra": 1})", "extra");
  expect_file_error(R"({"q01": [0.0], "q99": [1.0, 2.0]})", "q99");
  expect_file_error(R"({"q01": [0.0], )", "");
  expect_file_error(R"([1, 2])", "");
  EXPECT_THROW((void)QuantileNormalizer::load("/nonexistent/stats.json"), FileError);
}

}  // namespace
}  // namespace lrft::core
