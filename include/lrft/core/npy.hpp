#pragma once
/// \file
/// Reading and writing NumPy .npy files (format versions 1-3, little-endian float32, float64,
/// int32, int64 and bool, C order), the format of recorded action datasets; written as float32,
/// float64, int32 or bool.

#include "lrft/core/assert.hpp"
#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <istream>
#include <memory>
#include <numeric>
#include <span>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

namespace lrft::core {

/// An n-dimensional array read from a .npy file, its values widened to double.
struct NpyArray {
  std::vector<std::size_t> shape;  ///< The array's shape, outermost first.
  std::vector<double> data;        ///< The values in C (row-major) order.
  std::string dtype;               ///< The stored element type, e.g. "<f4".

  /// The number of elements, the product of the shape.
  [[nodiscard]] std::size_t size() const noexcept { return data.size(); }
};

namespace detail {

inline std::string npy_header_value(std::string_view header, std::string_view key,
                                    const std::string& file) {
  const std::string quoted = "'" + std::string(key) + "'";
  auto pos = header.find(quoted);
  if (pos == std::string_view::npos) throw FileError(file, std::string(key), "missing in header");
  pos = header.find(':', pos + quoted.size());
  if (pos == std::string_view::npos) throw FileError(file, std::string(key), "malformed header");
  ++pos;
  while (pos < header.size() && header[pos] == ' ') ++pos;
  std::size_t end = pos;
  if (end < header.size() && (header[end] == '\'' || header[end] == '(')) {
    const char close = header[end] == '\'' ? '\'' : ')';
    end = header.find(close, end + 1);
    if (end == std::string_view::npos) throw FileError(file, std::string(key), "malformed header");
    ++end;
  } else {
    while (end < header.size() && header[end] != ',' && header[end] != '}') ++end;
  }
  return std::string(header.substr(pos, end - pos));
}

// The bytes before a .npy file's header text, the magic, the version and the header's length:
// 10 for version 1, 12 for versions 2 and 3; 0 when `bytes` does not start as a .npy file
// of a version this reader knows.
inline std::size_t npy_prefix_size(std::string_view bytes) {
  if (bytes.size() < 10 || !bytes.starts_with("\x93NUMPY")) return 0;
  const auto major = static_cast<unsigned char>(bytes[6]);
  return major == 1 ? 10 : major == 2 || major == 3 ? 12 : 0;
}

// The length of the header text that the prefix (npy_prefix_size, all in `bytes`) gives.
inline std::size_t npy_header_length(std::string_view bytes, std::size_t prefix) {
  std::size_t length = 0;
  for (std::size_t i = 8; i < prefix; ++i)
    length |= static_cast<std::size_t>(static_cast<unsigned char>(bytes[i])) << (8 * (i - 8));
  return length;
}

}  // namespace detail

/// Where the values of a .npy file lie in its bytes and how they are stored (parse_npy_header).
struct NpyHeader {
  std::vector<std::size_t> shape;  ///< The array's shape, outermost first.
  std::string dtype;               ///< The stored element type, e.g. "<f4".
  std::size_t item = 0;            ///< Bytes per element.
  std::size_t offset = 0;          ///< Where the first element starts.
  std::size_t count = 0;           ///< The number of elements, the product of the shape.
};

/// Parses the header at the start of the bytes of a .npy file (`bytes` may end after the
/// header: check_npy_size checks the elements are all there); `source` names the file in errors.
[[nodiscard]] inline NpyHeader parse_npy_header(std::string_view bytes, const std::string& source) {
  static_assert(std::endian::native == std::endian::little,
                "lrft's .npy reader assumes little-endian");
  if (bytes.size() < 10 || !bytes.starts_with("\x93NUMPY")) {
    throw FileError(source, "", "not a .npy file (bad magic)");
  }
  const std::size_t offset = detail::npy_prefix_size(bytes);
  if (offset == 0) {
    throw FileError(
        source, "",
        "unsupported .npy format version " + std::to_string(static_cast<unsigned char>(bytes[6])));
  }
  if (bytes.size() < offset) throw FileError(source, "", "truncated header");
  const std::size_t header_len = detail::npy_header_length(bytes, offset);
  if (bytes.size() < offset + header_len) throw FileError(source, "", "truncated header");
  const std::string_view header = bytes.substr(offset, header_len);

  NpyHeader result;
  result.offset = offset + header_len;
  std::string descr = detail::npy_header_value(header, "descr", source);
  if (descr.size() < 2) throw FileError(source, "descr", "malformed");
  result.dtype = descr.substr(1, descr.size() - 2);
  const std::string fortran = detail::npy_header_value(header, "fortran_order", source);
  if (fortran != "False") {
    throw FileError(source, "fortran_order", "only C-order arrays are supported, got " + fortran);
  }
  std::string shape_text = detail::npy_header_value(header, "shape", source);
  std::size_t count = 1;
  {
    std::size_t i = 1;  // skip '('
    while (i < shape_text.size()) {
      while (i < shape_text.size() && (shape_text[i] == ' ' || shape_text[i] == ',')) ++i;
      if (i >= shape_text.size() || shape_text[i] == ')') break;
      std::size_t value = 0;
      std::size_t digits = 0;
      while (i < shape_text.size() && shape_text[i] >= '0' && shape_text[i] <= '9') {
        value = value * 10 + static_cast<std::size_t>(shape_text[i] - '0');
        ++i;
        if (++digits > 15) throw FileError(source, "shape", "dimension too large: " + shape_text);
      }
      if (digits == 0) throw FileError(source, "shape", "malformed: " + shape_text);
      result.shape.push_back(value);
      count *= value;
      if (count > (std::size_t{1} << 40)) throw FileError(source, "shape", "array too large");
    }
  }
  result.count = count;

  const std::string& dtype = result.dtype;
  if (dtype == "<f8" || dtype == "<i8" || dtype == "<u8") {
    result.item = 8;
  } else if (dtype == "<f4" || dtype == "<i4" || dtype == "<u4") {
    result.item = 4;
  } else if (dtype == "|b1" || dtype == "|u1" || dtype == "|i1") {
    result.item = 1;
  } else {
    throw FileError(source, "descr",
                    "unsupported dtype '" + dtype + "' (float32, float64, int32, int64, bool)");
  }
  return result;
}

/// Throws FileError unless a .npy file of `size` bytes holds every element `header` names.
inline void check_npy_size(const NpyHeader& header, std::size_t size, const std::string& source) {
  const std::size_t found = size > header.offset ? size - header.offset : 0;
  if (found < header.count * header.item) {
    throw FileError(source, "",
                    "truncated data: expected " + std::to_string(header.count * header.item) +
                        " bytes, found " + std::to_string(found));
  }
}

/// Reads the header of the .npy file open in `in` (at its start) and leaves `in` at the first
/// element; `source` names the file in errors. The elements are not read: check_npy_size with
/// the file's size says whether they are all there.
inline NpyHeader read_npy_header(std::istream& in, const std::string& source) {
  constexpr std::size_t kMaxHeader = std::size_t{1} << 20;  // numpy writes a few hundred bytes
  std::string bytes(12, '\0');  // the magic, the version and the header's length
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  bytes.resize(static_cast<std::size_t>(in.gcount()));
  const std::size_t prefix = detail::npy_prefix_size(bytes);
  if (prefix != 0 && bytes.size() >= prefix) {  // else parse_npy_header says what is wrong
    const std::size_t length = detail::npy_header_length(bytes, prefix);
    if (length > kMaxHeader) {
      throw FileError(source, "", "header of " + std::to_string(length) + " bytes is too large");
    }
    const std::size_t read = bytes.size();
    bytes.resize(std::max(read, prefix + length));
    in.read(bytes.data() + read, static_cast<std::streamsize>(bytes.size() - read));
    bytes.resize(read + static_cast<std::size_t>(in.gcount()));
    bytes.resize(std::min(bytes.size(), prefix + length));
  }
  return parse_npy_header(bytes, source);  // throws for a bad magic, version or length
}

/// The elements stored in `data` (as many as `out` holds, `data` starting at an element of the
/// array `header` describes) widened to double into `out`.
inline void read_npy_values(const NpyHeader& header, std::string_view data, std::span<double> out) {
  LRFT_ASSERT(data.size() >= out.size() * header.item, "read_npy_values: data too short");
  const char* p = data.data();
  // One loop per dtype, the element type known in it.
  auto widen = [&]<typename T>(T) {
    for (std::size_t i = 0; i < out.size(); ++i) {
      T v;
      std::memcpy(&v, p + i * sizeof(T), sizeof(T));
      out[i] = static_cast<double>(v);
    }
  };
  const std::string& dtype = header.dtype;
  if (dtype == "<f8") {
    widen(double{});
  } else if (dtype == "<f4") {
    widen(float{});
  } else if (dtype == "<i8") {
    widen(std::int64_t{});
  } else if (dtype == "<u8") {
    widen(std::uint64_t{});
  } else if (dtype == "<i4") {
    widen(std::int32_t{});
  } else if (dtype == "<u4") {
    widen(std::uint32_t{});
  } else if (dtype == "|i1") {
    widen(static_cast<signed char>(0));
  } else {
    widen(static_cast<unsigned char>(0));
  }
}

/// Parses the bytes of a .npy file; `source` names the file in errors.
[[nodiscard]] inline NpyArray parse_npy(std::string_view bytes, const std::string& source) {
  NpyHeader header = parse_npy_header(bytes, source);
  check_npy_size(header, bytes.size(), source);
  NpyArray array;
  array.data.resize(header.count);
  read_npy_values(header, bytes.substr(header.offset), array.data);
  array.shape = std::move(header.shape);
  array.dtype = std::move(header.dtype);
  return array;
}

/// Reads a .npy file; throws FileError naming the file on any problem.
[[nodiscard]] inline NpyArray read_npy(const std::filesystem::path& path) {
  return parse_npy(read_file(path), path.string());
}

namespace detail {

// The header of a .npy file (version 1.0) of `descr` and `shape`, for `count` elements, padded
// so that the data starts on a 64-byte boundary, and no sooner than `min_size` bytes into the
// file (a multiple of 64); throws unless the shape holds `count`.
inline std::string npy_header(std::span<const std::size_t> shape, std::string_view descr,
                              std::size_t count, const char* caller, std::size_t min_size = 0) {
  const std::size_t expected =
      std::accumulate(shape.begin(), shape.end(), std::size_t{1}, std::multiplies<>());
  if (expected != count) {
    throw InvalidArgument(std::string(caller) + ": shape holds " + std::to_string(expected) +
                          " elements but data has " + std::to_string(count));
  }
  std::string shape_text = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    shape_text += std::to_string(shape[i]);
    if (shape.size() == 1 || i + 1 < shape.size()) shape_text += ",";
    if (i + 1 < shape.size()) shape_text += " ";
  }
  shape_text += ")";
  std::string header = "{'descr': '" + std::string(descr) +
                       "', 'fortran_order': False, 'shape': " + shape_text + ", }";
  // Pad so that the data starts on a 64-byte boundary (and at `min_size` at least), ending the
  // header with a newline.
  const std::size_t unpadded = 10 + header.size() + 1;
  header.append(std::max((64 - unpadded % 64) % 64, min_size > unpadded ? min_size - unpadded : 0),
                ' ');
  header += '\n';
  std::string bytes = "\x93NUMPY";
  bytes += '\x01';
  bytes += '\x00';
  bytes += static_cast<char>(header.size() & 0xff);
  bytes += static_cast<char>((header.size() >> 8) & 0xff);
  bytes += header;
  return bytes;
}

}  // namespace detail

/// The bytes of a .npy file (version 1.0) holding `data` with `shape`, as float64 or float32.
[[nodiscard]] inline std::string format_npy(std::span<const std::size_t> shape,
                                            std::span<const double> data, bool as_float32 = false) {
  std::string bytes =
      detail::npy_header(shape, as_float32 ? "<f4" : "<f8", data.size(), "format_npy");
  if (!as_float32) {
    bytes.append(reinterpret_cast<const char*>(data.data()), data.size_bytes());
    return bytes;
  }
  bytes.reserve(bytes.size() + data.size() * 4);
  std::array<float, 1024> block;  // appended a block at a time: no zero-filled string first
  for (std::size_t start = 0; start < data.size(); start += block.size()) {
    const std::size_t n = std::min(block.size(), data.size() - start);
    for (std::size_t i = 0; i < n; ++i) block[i] = static_cast<float>(data[start + i]);
    bytes.append(reinterpret_cast<const char*>(block.data()), n * sizeof(float));
  }
  return bytes;
}

/// The bytes of a .npy file (version 1.0) holding int32 `data` with `shape` ('<i4').
[[nodiscard]] inline std::string format_npy_int32(std::span<const std::size_t> shape,
                                                  std::span<const std::int32_t> data) {
  std::string bytes = detail::npy_header(shape, "<i4", data.size(), "format_npy_int32");
  bytes.append(reinterpret_cast<const char*>(data.data()), data.size_bytes());
  return bytes;
}

/// The bytes of a .npy file (version 1.0) holding booleans with `shape` ('|b1'): each element
/// of `data` is written as 1 when non-zero, else 0.
[[nodiscard]] inline std::string format_npy_bool(std::span<const std::size_t> shape,
                                                 std::span<const std::uint8_t> data) {
  std::string bytes = detail::npy_header(shape, "|b1", data.size(), "format_npy_bool");
  for (const std::uint8_t v : data) bytes += static_cast<char>(v != 0 ? 1 : 0);
  return bytes;
}

/// Writes a .npy file atomically (see format_npy); float64 goes from `data` to the file as it
/// is, without a copy of it in memory.
inline void write_npy(const std::filesystem::path& path, std::span<const std::size_t> shape,
                      std::span<const double> data, bool as_float32 = false) {
  if (as_float32) {
    write_file_atomic(path, format_npy(shape, data, true));
    return;
  }
  const std::string header = detail::npy_header(shape, "<f8", data.size(), "format_npy");
  write_file_atomic(path, {header, std::string_view(reinterpret_cast<const char*>(data.data()),
                                                    data.size_bytes())});
}

/// Writes an int32 .npy file atomically (see format_npy_int32), without a copy of `data`.
inline void write_npy_int32(const std::filesystem::path& path, std::span<const std::size_t> shape,
                            std::span<const std::int32_t> data) {
  const std::string header = detail::npy_header(shape, "<i4", data.size(), "format_npy_int32");
  write_file_atomic(path, {header, std::string_view(reinterpret_cast<const char*>(data.data()),
                                                    data.size_bytes())});
}

/// Reads a .npy file row after row without holding the array: a row is the array below its
/// first dimension (an N x H x D array has N rows of H x D elements; a 1-D array N rows of one),
/// read from the file as it is asked for and widened to double. The constructor reads the header
/// and checks that the file holds every element (FileError naming the file otherwise); rows read
/// in order read the file once, in order.
class NpyReader {
 public:
  explicit NpyReader(const std::filesystem::path& path) : path_(path.string()) {
    in_.open(path, std::ios::binary);
    if (!in_) throw FileError(path_, "", "cannot open for reading");
    header_ = read_npy_header(in_, path_);
    std::error_code ec;
    if (const auto size = std::filesystem::file_size(path, ec); !ec)
      check_npy_size(header_, static_cast<std::size_t>(size), path_);
    rows_ = header_.shape.empty() ? 1 : header_.shape[0];
    row_size_ = rows_ == 0 ? 0 : header_.count / rows_;
  }

  /// The file's path, as errors name it.
  [[nodiscard]] const std::string& path() const noexcept { return path_; }
  /// The header: the shape, the stored dtype.
  [[nodiscard]] const NpyHeader& header() const noexcept { return header_; }
  /// The number of rows (the first dimension; 1 for a 0-d array).
  [[nodiscard]] std::size_t rows() const noexcept { return rows_; }
  /// The elements in a row.
  [[nodiscard]] std::size_t row_size() const noexcept { return row_size_; }

  /// Row `i` widened to double into `out` (row_size() elements); throws FileError when the
  /// file ends before it (it was cut after it was opened).
  void read_row(std::size_t i, std::span<double> out) {
    LRFT_ASSERT(i < rows_ && out.size() == row_size_, "NpyReader::read_row: no such row");
    const std::size_t bytes = row_size_ * header_.item;
    if (i != next_) {
      in_.clear();
      in_.seekg(static_cast<std::streamoff>(header_.offset + i * bytes));
    }
    raw_.resize(bytes);
    in_.read(raw_.data(), static_cast<std::streamsize>(bytes));
    if (static_cast<std::size_t>(in_.gcount()) != bytes) {
      next_ = rows_;  // unknown: seek before the next read
      throw FileError(path_, "", "truncated data: row " + std::to_string(i) + " is cut");
    }
    next_ = i + 1;
    read_npy_values(header_, raw_, out);
  }

 private:
  std::string path_;
  std::ifstream in_;
  NpyHeader header_;
  std::size_t rows_ = 0;
  std::size_t row_size_ = 0;
  std::size_t next_ = 0;  // the row the file is at
  std::string raw_;       // one row as stored
};

/// Writes a .npy file (float64, or float32) row after row without holding the array: the rows,
/// each of `row_shape`, go to a temporary file beside `path` (`path` + ".tmp"), and finish()
/// puts the header with the number of rows in front and renames the file over `path`, so that
/// readers see the old file or the whole new one (as write_file_atomic). A failed write throws
/// FileError naming `path` and the system's reason; a writer destroyed before finish() (an
/// error on the way) removes the temporary file and leaves `path` as it was.
class NpyWriter {
 public:
  NpyWriter(std::filesystem::path path, std::vector<std::size_t> row_shape, bool as_float32 = false)
      : path_(std::move(path)),
        tmp_(path_.string() + ".tmp"),
        row_shape_(std::move(row_shape)),
        float32_(as_float32) {
    row_size_ =
        std::accumulate(row_shape_.begin(), row_shape_.end(), std::size_t{1}, std::multiplies<>());
    errno = 0;
    out_.rdbuf()->pubsetbuf(buffer_.get(), static_cast<std::streamsize>(kBufferBytes));
    out_.open(tmp_, std::ios::binary | std::ios::trunc);
    if (!out_) fail("cannot open for writing");
    // Room for the header of as many rows as a shape can name; finish() pads to the same size.
    header_size_ = header(kMaxRows).size();
    out_.write(header(0).c_str(), static_cast<std::streamsize>(header_size_));
    if (!out_) fail("write error");
  }
  NpyWriter(const NpyWriter&) = delete;
  NpyWriter& operator=(const NpyWriter&) = delete;
  ~NpyWriter() {
    if (finished_) return;
    out_.close();
    std::error_code ignored;
    std::filesystem::remove(tmp_, ignored);
  }

  /// Appends one row (row_shape's product of values).
  void append(std::span<const double> row) {
    if (row.size() != row_size_) {
      throw InvalidArgument("NpyWriter::append: a row of " + std::to_string(row.size()) +
                            " values, expected " + std::to_string(row_size_));
    }
    if (float32_) {
      narrow_.resize(row.size());
      for (std::size_t i = 0; i < row.size(); ++i) narrow_[i] = static_cast<float>(row[i]);
      out_.write(reinterpret_cast<const char*>(narrow_.data()),
                 static_cast<std::streamsize>(narrow_.size() * sizeof(float)));
    } else {
      out_.write(reinterpret_cast<const char*>(row.data()),
                 static_cast<std::streamsize>(row.size_bytes()));
    }
    if (!out_) fail("write error");
    ++rows_;
  }

  /// The rows appended so far.
  [[nodiscard]] std::size_t rows() const noexcept { return rows_; }

  /// Writes the header for rows() rows and renames the file over `path`.
  void finish() {
    if (rows_ > kMaxRows) throw InvalidArgument("NpyWriter: too many rows");
    out_.seekp(0);
    const std::string text = header(rows_);
    out_.write(text.data(), static_cast<std::streamsize>(text.size()));
    out_.close();
    if (!out_) fail("write error");
    finished_ = true;  // the temporary file is renamed, or removed by replace_file
    detail::replace_file(tmp_, path_);
  }

 private:
  static constexpr std::size_t kMaxRows = 999999999999999;  // 15 digits, as read_npy reads
  // The file's buffer: rows of a few hundred bytes reach the system in blocks of 256 KiB, not
  // of libstdc++'s 8 KiB (a 10 x 7 float64 row written 0.47 -> 0.14 us on a 2-vCPU VM whose
  // system calls are dear). The rows are appended in order, so a larger block costs nothing
  // but its memory.
  static constexpr std::size_t kBufferBytes = std::size_t{1} << 18;

  std::string header(std::size_t rows) const {
    std::vector<std::size_t> shape{rows};
    shape.insert(shape.end(), row_shape_.begin(), row_shape_.end());
    return detail::npy_header(shape, float32_ ? "<f4" : "<f8", rows * row_size_, "NpyWriter",
                              header_size_);
  }
  // Throws FileError for `what` and the system's reason, the temporary file removed (the
  // destructor does not run for a constructor that throws).
  [[noreturn]] void fail(const char* what) {
    const int error = errno;
    out_.close();
    detail::abandon_write(path_, tmp_, what, error);
  }

  std::filesystem::path path_;
  std::filesystem::path tmp_;
  std::vector<std::size_t> row_shape_;
  bool float32_ = false;
  std::size_t row_size_ = 0;
  std::size_t header_size_ = 0;
  std::size_t rows_ = 0;
  bool finished_ = false;
  std::unique_ptr<char[]> buffer_{new char[kBufferBytes]};  // before out_: it outlives the stream
  std::ofstream out_;
  std::vector<float> narrow_;
};

/// Writes a boolean .npy file atomically (see format_npy_bool).
inline void write_npy_bool(const std::filesystem::path& path, std::span<const std::size_t> shape,
                           std::span<const std::uint8_t> data) {
  write_file_atomic(path, format_npy_bool(shape, data));
}

}  // namespace lrft::core
