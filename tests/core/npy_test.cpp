#include "lrft/core/npy.hpp"

#include "support/process.hpp"

#include <gtest/gtest.h>

namespace lrft::core {
namespace {

using testing_support::TempDir;

TEST(Npy, RoundTripFloat64AndFloat32) {
  TempDir dir;
  const std::vector<std::size_t> shape = {2, 3, 2};
  std::vector<double> data(12);
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = 0.1 * static_cast<double>(i) - 0.5;
  write_npy(dir / "a.npy", shape, data);
  const auto a = read_npy(dir / "a.npy");
  EXPECT_EQ(a.shape, shape);
  EXPECT_EQ(a.data, data);
  EXPECT_EQ(a.dtype, "<f8");
  write_npy(dir / "b.npy", shape, data, /*as_float32=*/true);
  const auto b = read_npy(dir / "b.npy");
  EXPECT_EQ(b.dtype, "<f4");
  for (std::size_t i = 0; i < data.size(); ++i) {
    EXPECT_EQ(b.data[i], static_cast<double>(static_cast<float>(data[i])));
  }
}

TEST(Npy, HeaderIsAligned) {
  const std::vector<std::size_t> shape = {3};
  const std::vector<double> data = {1, 2, 3};
  const std::string bytes = format_npy(shape, data);
  EXPECT_EQ((bytes.size() - 24) % 64, 0U);
  EXPECT_EQ(bytes.substr(0, 6), "\x93NUMPY");
}

TEST(Npy, RejectsMalformedFiles) {
  EXPECT_THROW((void)parse_npy("", "x.npy"), FileError);
  EXPECT_THROW((void)parse_npy("not numpy at all", "x.npy"), FileError);
  const std::vector<std::size_t> shape = {4};
  const std::vector<double> data = {1, 2, 3, 4};
  const std::string good = format_npy(shape, data);
  EXPECT_THROW((void)parse_npy(good.substr(0, good.size() - 1), "x.npy"), FileError);  // truncated
  EXPECT_THROW((void)parse_npy(good.substr(0, 30), "x.npy"), FileError);
  std::string fortran = good;
  fortran.replace(fortran.find("False"), 5, "True ");
  EXPECT_THROW((void)parse_npy(fortran, "x.npy"), FileError);
  std::string complex = good;
  complex.replace(complex.find("<f8"), 3, "<c8");
  EXPECT_THROW((void)parse_npy(complex, "x.npy"), FileError);
  EXPECT_THROW((void)format_npy(shape, std::vector<double>{1.0}), InvalidArgument);
}

TEST(Npy, FuzzedHeadersNeverCrash) {
  const std::vector<std::size_t> shape = {2, 2};
  const std::vector<double> data = {1, 2, 3, 4};
  const std::string good = format_npy(shape, data);
  for (std::size_t i = 0; i < good.size(); ++i) {
    for (int flip : {0x01, 0x80, 0xff}) {
      std::string bad = good;
      bad[i] = static_cast<char>(bad[i] ^ flip);
      try {
        const auto a = parse_npy(bad, "fuzz.npy");
        EXPECT_EQ(a.data.size(), std::accumulate(a.shape.begin(), a.shape.end(), std::size_t{1},
                                                 std::multiplies<>()));
      } catch (const FileError&) {
      }
    }
  }
}

}  // namespace
}  // namespace lrft::core
