#pragma once
/// \file
/// Reading and writing NumPy .npy files (format versions 1-3, little-endian float32, float64,
/// int32, int64 and bool, C order), the format of recorded action datasets; written as float32,
/// float64, int32 or bool.

#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <span>
#include <string>
#include <string_view>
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

}  // namespace detail

/// Parses the bytes of a .npy file; `source` names the file in errors.
[[nodiscard]] inline NpyArray parse_npy(std::string_view bytes, const std::string& source) {
  static_assert(std::endian::native == std::endian::little,
                "lrft's .npy reader assumes little-endian");
  if (bytes.size() < 10 || bytes.substr(0, 6) != "\x93NUMPY") {
    throw FileError(source, "", "not a .npy file (bad magic)");
  }
  const auto major = static_cast<unsigned char>(bytes[6]);
  std::size_t header_len = 0;
  std::size_t offset = 0;
  if (major == 1) {
    header_len = static_cast<unsigned char>(bytes[8]) |
                 (static_cast<std::size_t>(static_cast<unsigned char>(bytes[9])) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) throw FileError(source, "", "truncated header");
    for (int i = 0; i < 4; ++i) {
      header_len |= static_cast<std::size_t>(static_cast<unsigned char>(bytes[8 + i])) << (8 * i);
    }
    offset = 12;
  } else {
    throw FileError(source, "", "unsupported .npy format version " + std::to_string(major));
  }
  if (bytes.size() < offset + header_len) throw FileError(source, "", "truncated header");
  const std::string_view header = bytes.substr(offset, header_len);
  offset += header_len;

  NpyArray array;
  std::string descr = detail::npy_header_value(header, "descr", source);
  if (descr.size() < 2) throw FileError(source, "descr", "malformed");
  array.dtype = descr.substr(1, descr.size() - 2);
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
      array.shape.push_back(value);
      count *= value;
      if (count > (std::size_t{1} << 40)) throw FileError(source, "shape", "array too large");
    }
  }

  std::size_t item = 0;
  if (array.dtype == "<f8" || array.dtype == "<i8" || array.dtype == "<u8") {
    item = 8;
  } else if (array.dtype == "<f4" || array.dtype == "<i4" || array.dtype == "<u4") {
    item = 4;
  } else if (array.dtype == "|b1" || array.dtype == "|u1" || array.dtype == "|i1") {
    item = 1;
  } else {
    throw FileError(
        source, "descr",
        "unsupported dtype '" + array.dtype + "' (float32, float64, int32, int64, bool)");
  }
  if (bytes.size() - offset < count * item) {
    throw FileError(source, "",
                    "truncated data: expected " + std::to_string(count * item) + " bytes, found " +
                        std::to_string(bytes.size() - offset));
  }
  array.data.resize(count);
  const char* p = bytes.data() + offset;
  // One loop per dtype, the element type known in it.
  auto widen = [&]<typename T>(T) {
    for (std::size_t i = 0; i < count; ++i) {
      T v;
      std::memcpy(&v, p + i * sizeof(T), sizeof(T));
      array.data[i] = static_cast<double>(v);
    }
  };
  if (array.dtype == "<f8") {
    widen(double{});
  } else if (array.dtype == "<f4") {
    widen(float{});
  } else if (array.dtype == "<i8") {
    widen(std::int64_t{});
  } else if (array.dtype == "<u8") {
    widen(std::uint64_t{});
  } else if (array.dtype == "<i4") {
    widen(std::int32_t{});
  } else if (array.dtype == "<u4") {
    widen(std::uint32_t{});
  } else if (array.dtype == "|i1") {
    widen(static_cast<signed char>(0));
  } else {
    widen(static_cast<unsigned char>(0));
  }
  return array;
}

namespace detail {

// The bytes of a file, read in blocks; throws FileError as read_text_file does.
inline std::string read_binary_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw FileError(path.string(), "", "cannot open for reading");
  std::string bytes;
  std::vector<char> block(std::size_t{1} << 16);
  while (in.read(block.data(), static_cast<std::streamsize>(block.size())) || in.gcount() > 0) {
    bytes.append(block.data(), static_cast<std::size_t>(in.gcount()));
  }
  if (in.bad()) throw FileError(path.string(), "", "read error");
  return bytes;
}

}  // namespace detail

/// Reads a .npy file; throws FileError naming the file on any problem.
[[nodiscard]] inline NpyArray read_npy(const std::filesystem::path& path) {
  return parse_npy(detail::read_binary_file(path), path.string());
}

namespace detail {

// The header of a .npy file (version 1.0) of `descr` and `shape`, for `count` elements, padded
// so that the data starts on a 64-byte boundary; throws unless the shape holds `count`.
inline std::string npy_header(std::span<const std::size_t> shape, std::string_view descr,
                              std::size_t count, const char* caller) {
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
  // Pad so that the data starts on a 64-byte boundary, ending the header with a newline.
  const std::size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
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
  const std::size_t item = as_float32 ? 4 : 8;
  const std::size_t start = bytes.size();
  bytes.resize(start + data.size() * item);
  char* p = bytes.data() + start;
  for (std::size_t i = 0; i < data.size(); ++i, p += item) {
    if (as_float32) {
      const auto v = static_cast<float>(data[i]);
      std::memcpy(p, &v, 4);
    } else {
      std::memcpy(p, &data[i], 8);
    }
  }
  return bytes;
}

/// The bytes of a .npy file (version 1.0) holding int32 `data` with `shape` ('<i4').
[[nodiscard]] inline std::string format_npy_int32(std::span<const std::size_t> shape,
                                                  std::span<const std::int32_t> data) {
  std::string bytes = detail::npy_header(shape, "<i4", data.size(), "format_npy_int32");
  const std::size_t start = bytes.size();
  bytes.resize(start + data.size() * 4);
  if (!data.empty()) std::memcpy(bytes.data() + start, data.data(), data.size() * 4);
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

/// Writes a .npy file atomically (see format_npy).
inline void write_npy(const std::filesystem::path& path, std::span<const std::size_t> shape,
                      std::span<const double> data, bool as_float32 = false) {
  write_file_atomic(path, format_npy(shape, data, as_float32));
}

/// Writes an int32 .npy file atomically (see format_npy_int32).
inline void write_npy_int32(const std::filesystem::path& path, std::span<const std::size_t> shape,
                            std::span<const std::int32_t> data) {
  write_file_atomic(path, format_npy_int32(shape, data));
}

/// Writes a boolean .npy file atomically (see format_npy_bool).
inline void write_npy_bool(const std::filesystem::path& path, std::span<const std::size_t> shape,
                           std::span<const std::uint8_t> data) {
  write_file_atomic(path, format_npy_bool(shape, data));
}

}  // namespace lrft::core
