#include "lrft/core/npy.hpp"

#include "support/process.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <span>
#include <sstream>
#include <string>
#include <vector>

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

// read_npy_header reads from a stream what parse_npy_header reads from the bytes, stops at the
// first element, and throws where it throws, for every prefix of a good file and for a file
// with each byte of its header flipped.
TEST(Npy, StreamedHeaderIsTheParsedOne) {
  const std::vector<std::size_t> shape = {3, 2};
  const std::vector<double> data = {1, 2, 3, 4, 5, 6};
  std::string version2 = format_npy(shape, data);  // the same header as a version 2.0 file
  const std::size_t length = static_cast<unsigned char>(version2[8]);
  version2[6] = '\x02';
  version2.replace(8, 2, std::string{static_cast<char>(length), 0, 0, 0});
  for (const std::string& good : {format_npy(shape, data), version2}) {
    auto outcome = [](const std::string& bytes, bool stream) -> std::string {
      try {
        NpyHeader h;
        std::size_t at = 0;
        if (stream) {
          std::istringstream in(bytes);
          h = read_npy_header(in, "x.npy");
          at = static_cast<std::size_t>(in.tellg());
        } else {
          h = parse_npy_header(bytes, "x.npy");
          at = h.offset;
        }
        std::string text = h.dtype + " " + std::to_string(h.offset) + " " + std::to_string(at);
        for (const auto n : h.shape) text += " " + std::to_string(n);
        return text;
      } catch (const FileError& e) {
        return std::string("error: ") + e.what();
      }
    };
    EXPECT_EQ(outcome(good, true), outcome(good, false));
    EXPECT_EQ(outcome(good, true).substr(0, 3), "<f8");
    for (std::size_t n = 0; n < good.size(); ++n) {
      EXPECT_EQ(outcome(good.substr(0, n), true), outcome(good.substr(0, n), false)) << n;
    }
    const NpyHeader h = parse_npy_header(good, "x.npy");
    for (std::size_t i = 0; i < h.offset; ++i) {
      std::string bad = good;
      bad[i] = static_cast<char>(bad[i] ^ 0x41);
      const std::string streamed = outcome(bad, true);
      if (streamed.find("is too large") != std::string::npos) {  // the stream refuses sooner
        EXPECT_EQ(outcome(bad, false).substr(0, 6), "error:") << i;
      } else {
        EXPECT_EQ(streamed, outcome(bad, false)) << i;
      }
    }
    EXPECT_NO_THROW(check_npy_size(h, good.size(), "x.npy"));
    EXPECT_THROW(check_npy_size(h, good.size() - 1, "x.npy"), FileError);
  }
  // A header length that no file of ours has is refused before it is allocated.
  std::string huge = "\x93NUMPY\x02";
  huge += std::string{0, 0, 0, 0, 0x40};
  std::istringstream in(huge);
  EXPECT_THROW((void)read_npy_header(in, "x.npy"), FileError);
}

// NpyWriter writes, row by row, the bytes write_npy writes for the whole array, in float64 and
// float32, for no rows too and for more than its 256 KiB buffer holds; until finish() the target
// keeps its old content and a writer destroyed early leaves no temporary file.
TEST(Npy, WriterWritesWhatWriteNpyWrites) {
  TempDir dir;
  const std::vector<std::size_t> row_shape = {2, 3};
  std::vector<double> data(12000 * 6);  // 12,000 rows: 576,000 bytes in float64
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = 0.37 * static_cast<double>(i) - 3;
  for (const bool float32 : {false, true}) {
    for (const std::size_t rows :
         {std::size_t{0}, std::size_t{1}, std::size_t{4}, std::size_t{12000}}) {
      const std::vector<std::size_t> shape = {rows, 2, 3};
      const std::span<const double> part(data.data(), rows * 6);
      write_npy(dir / "whole.npy", shape, part, float32);
      write_file_atomic(dir / "rows.npy", "old");
      {
        NpyWriter writer(dir / "rows.npy", row_shape, float32);
        for (std::size_t r = 0; r < rows; ++r) writer.append(part.subspan(r * 6, 6));
        EXPECT_EQ(read_file(dir / "rows.npy"), "old");
        EXPECT_EQ(writer.rows(), rows);
        writer.finish();
      }
      EXPECT_EQ(read_file(dir / "rows.npy"), read_file(dir / "whole.npy"))
          << "float32 " << float32 << ", rows " << rows;
      EXPECT_EQ(read_npy(dir / "rows.npy").shape, shape);
    }
  }
  {
    NpyWriter writer(dir / "rows.npy", row_shape);
    writer.append(std::span<const double>(data.data(), 6));
    EXPECT_THROW(writer.append(std::span<const double>(data.data(), 5)), InvalidArgument);
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "rows.npy.tmp"));
  EXPECT_EQ(read_npy(dir / "rows.npy").shape, (std::vector<std::size_t>{12000, 2, 3}));
  EXPECT_THROW(NpyWriter(dir / "no" / "such" / "dir.npy", row_shape), FileError);
}

// NpyReader hands out the rows read_npy reads, in any order, for every dtype it widens; a file
// shorter than its header says is refused when opened, one cut after it was opened when the
// row is read.
TEST(Npy, ReaderReadsTheRowsReadNpyReads) {
  TempDir dir;
  const std::vector<std::size_t> shape = {5, 2, 3};
  std::vector<double> data(30);
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = 1.25 * static_cast<double>(i) - 7;
  std::vector<std::int32_t> ints(data.begin(), data.end());
  write_npy(dir / "f8.npy", shape, data);
  write_npy(dir / "f4.npy", shape, data, true);
  write_npy_int32(dir / "i4.npy", shape, ints);
  for (const char* name : {"f8.npy", "f4.npy", "i4.npy"}) {
    const NpyArray whole = read_npy(dir / name);
    NpyReader reader(dir / name);
    EXPECT_EQ(reader.header().shape, shape);
    EXPECT_EQ(reader.header().dtype, whole.dtype);
    ASSERT_EQ(reader.rows(), 5U);
    ASSERT_EQ(reader.row_size(), 6U);
    std::vector<double> row(6);
    for (const std::size_t i : {0, 1, 2, 4, 3, 3, 0}) {
      reader.read_row(i, row);
      EXPECT_TRUE(std::equal(row.begin(), row.end(), whole.data.begin() + 6 * i)) << name << i;
    }
  }
  const std::string bytes = read_file(dir / "f8.npy");
  write_file_atomic(dir / "short.npy", bytes.substr(0, bytes.size() - 8));
  EXPECT_THROW(NpyReader(dir / "short.npy"), FileError);
  NpyReader reader(dir / "f8.npy");
  std::filesystem::resize_file(dir / "f8.npy", bytes.size() - 8);
  std::vector<double> row(6);
  reader.read_row(0, row);
  EXPECT_THROW(reader.read_row(4, row), FileError);
  reader.read_row(1, row);  // the rows before the cut still read
  EXPECT_EQ(row[0], data[6]);
}

// read_file reads a regular file at its size and a file that does not say its size (a /proc
// file reports 0) to its end; write_file_atomic writes its parts one after the other.
TEST(Npy, FilesReadWholeAndWriteInParts) {
  TempDir dir;
  std::string big(300000, '\0');
  for (std::size_t i = 0; i < big.size(); ++i) big[i] = static_cast<char>(i * 7 % 251);
  write_file_atomic(dir / "big.bin",
                    {std::string_view(big).substr(0, 1000), std::string_view(big).substr(1000)});
  EXPECT_EQ(read_file(dir / "big.bin"), big);
  write_file_atomic(dir / "empty.bin", "");
  EXPECT_EQ(read_file(dir / "empty.bin"), "");
  const std::string status = read_file("/proc/self/status");
  EXPECT_NE(status.find("Name:"), std::string::npos);
  // A file that cannot be opened is named with the system's reason; a folder cannot be read.
  try {
    (void)read_file(dir / "missing.bin");
    ADD_FAILURE() << "a missing file read";
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("missing.bin"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("No such file"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)read_file(dir.path()), FileError);
}

}  // namespace
}  // namespace lrft::core
