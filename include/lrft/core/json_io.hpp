#pragma once
/// \file
/// Reading and writing the JSON files lrft uses (tokenizer directories, statistics, configs)
/// with errors that name the file and the field, and atomic writes that never leave a
/// half-written file behind.

#include "lrft/core/errors.hpp"

#include <nlohmann/json.hpp>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iterator>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <utility>
#include <vector>

namespace lrft::core {

/// The bytes of a file, text or binary: a regular file is read at its size in one read (and
/// to its end, should it have grown), anything else (a pipe) in blocks until its end; throws
/// FileError naming the file when it cannot be opened or read. (C stdio, not a file stream: a
/// stream's buffer and locale cost a process's first read about 0.2 ms of first-touch pages.)
[[nodiscard]] inline std::string read_file(const std::filesystem::path& path) {
  errno = 0;
#if defined(_WIN32)
  std::FILE* file = _wfopen(path.c_str(), L"rb");  // the path's own (wide) characters
#else
  std::FILE* file = std::fopen(path.c_str(), "rb");
#endif
  if (file == nullptr) {
    throw FileError(
        path.string(), "",
        std::string("cannot open for reading") +
            (errno != 0 ? ": " + std::generic_category().message(errno) : std::string()));
  }
  const std::unique_ptr<std::FILE, int (*)(std::FILE*)> closer(file, &std::fclose);
  std::string bytes;
  std::error_code ec;
  const bool regular = std::filesystem::is_regular_file(path, ec);
  const auto size = regular && !ec ? std::filesystem::file_size(path, ec) : std::uintmax_t{0};
  if (!ec && size > 0) {
    bytes.resize(static_cast<std::size_t>(size));
    bytes.resize(std::fread(bytes.data(), 1, bytes.size(), file));
  }
  std::array<char, std::size_t{1} << 16> block;
  while (!std::ferror(file) && !std::feof(file)) {
    const std::size_t n = std::fread(block.data(), 1, block.size(), file);
    bytes.append(block.data(), n);
  }
  if (std::ferror(file)) throw FileError(path.string(), "", "read error");
  return bytes;
}

/// Parses JSON text; `source` names the file in errors (a syntax error, or a number too large
/// for a double such as 1e999, which nlohmann reports as out_of_range).
[[nodiscard]] inline nlohmann::json parse_json(std::string_view text, const std::string& source) {
  try {
    return nlohmann::json::parse(text.begin(), text.end());
  } catch (const nlohmann::json::exception& e) {
    throw FileError(source, "", std::string("malformed JSON: ") + e.what());
  }
}

/// Reads and parses a JSON file; throws FileError naming the file when it cannot.
[[nodiscard]] inline nlohmann::json read_json_file(const std::filesystem::path& path) {
  return parse_json(read_file(path), path.string());
}

namespace detail {

// Renames `tmp` over `path`; when it cannot, removes `tmp` and throws FileError naming `path`.
inline void replace_file(const std::filesystem::path& tmp, const std::filesystem::path& path) {
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw FileError(path.string(), "", "cannot replace the file: " + ec.message());
  }
}

// Removes `tmp`, the temporary file of a write to `path` that failed, and throws FileError naming
// `path` with `what` and the system's reason for `error` (an errno value; 0 when none is known).
[[noreturn]] inline void abandon_write(const std::filesystem::path& path,
                                       const std::filesystem::path& tmp, std::string_view what,
                                       int error) {
  std::error_code ignored;
  std::filesystem::remove(tmp, ignored);
  throw FileError(path.string(), "",
                  std::string(what) +
                      (error != 0 ? ": " + std::generic_category().message(error) : std::string()));
}

}  // namespace detail

/// Writes `parts`, one after the other, to `path` atomically: to a temporary file beside it
/// (`path` + ".tmp"), closed, then renamed over the target, so readers see the old file or the
/// new one and never a torn one, even when the process is killed midway. A failed write (a full
/// disk, a file size limit) throws FileError naming `path` and the system's reason, removes the
/// temporary file and leaves the target as it was. (The data is not fsync'ed: this protects
/// against a killed process, not against a machine that loses power.)
inline void write_file_atomic(const std::filesystem::path& path,
                              std::initializer_list<std::string_view> parts) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  errno = 0;
  std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
  if (!out) detail::abandon_write(path, tmp, "cannot open for writing", errno);
  for (const std::string_view part : parts)
    out.write(part.data(), static_cast<std::streamsize>(part.size()));
  out.close();
  if (!out) detail::abandon_write(path, tmp, "write error", errno);
  detail::replace_file(tmp, path);
}

/// Writes `content` to `path` atomically (see the overload for parts).
inline void write_file_atomic(const std::filesystem::path& path, std::string_view content) {
  write_file_atomic(path, {content});
}

/// Writes JSON to `path` atomically, indented by `indent` spaces (-1: one line).
inline void write_json_file(const std::filesystem::path& path, const nlohmann::json& value,
                            int indent = 2) {
  write_file_atomic(path, value.dump(indent) + "\n");
}

/// A short rendering of a JSON value for error messages.
[[nodiscard]] inline std::string describe_json(const nlohmann::json& value) {
  std::string text = value.dump();
  if (text.size() > 60) text = text.substr(0, 57) + "...";
  return std::string(value.type_name()) + " " + text;
}

/// Reads the fields of one JSON object with errors naming the file and the field path.
///
///     JsonObjectReader r(json, "reward.json");
///     double alpha = r.get("alpha", 5.0);        // optional, with default
///     auto dims = r.required<std::vector<int>>("pose_dims");
///     r.reject_unknown();                        // any key not read is an error
///     r.finish([&] { options.validate(); });     // or: that, then validate the whole
class JsonObjectReader {
 public:
  /// Views `object` (which must be a JSON object) from `file`, at field path `path`.
  JsonObjectReader(const nlohmann::json& object, std::string file, std::string path = "")
      : object_(object), file_(std::move(file)), path_(std::move(path)) {
    if (!object_.is_object()) {
      throw FileError(file_, path_, "expected a JSON object, got " + describe_json(object_));
    }
  }

  /// The full path of field `key` ("model.vocab").
  [[nodiscard]] std::string field_path(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }
  /// The file named in errors.
  [[nodiscard]] const std::string& file() const noexcept { return file_; }

  /// Whether the object has `key` (null counts as present).
  [[nodiscard]] bool contains(std::string_view key) const { return object_.contains(key); }

  /// The raw JSON of a required field.
  [[nodiscard]] const nlohmann::json& at(std::string_view key) {
    read_.emplace(key);
    const auto it = object_.find(key);
    if (it == object_.end()) throw FileError(file_, field_path(key), "missing");
    return *it;
  }

  /// A required field converted to T.
  template <typename T>
  [[nodiscard]] T required(std::string_view key) {
    return convert<T>(at(key), field_path(key));
  }

  /// An optional field converted to T, or `fallback` when absent.
  template <typename T>
  [[nodiscard]] T get(std::string_view key, T fallback) {
    read_.emplace(key);
    const auto it = object_.find(key);
    if (it == object_.end()) return fallback;
    return convert<T>(*it, field_path(key));
  }

  /// An optional field: std::nullopt when absent or null.
  template <typename T>
  [[nodiscard]] std::optional<T> maybe(std::string_view key) {
    read_.emplace(key);
    const auto it = object_.find(key);
    if (it == object_.end() || it->is_null()) return std::nullopt;
    return convert<T>(*it, field_path(key));
  }

  /// Marks keys as known without reading them (fields another reader handles).
  void ignore(std::initializer_list<std::string_view> keys) {
    for (auto key : keys) read_.emplace(key);
  }

  /// Throws FileError naming the first key that no call above asked for.
  void reject_unknown() const {
    for (const auto& item : object_.items()) {
      if (read_.find(item.key()) == read_.end()) {
        throw FileError(file_, field_path(item.key()), "unknown key");
      }
    }
  }

  /// Ends reading an options object: rejects the keys not read, then runs `validate` (which
  /// throws InvalidArgument for values that are each well-formed but wrong together, as the
  /// options structs' validate() do) and reports its error as a FileError of this object.
  template <typename Validate>
  void finish(Validate&& validate) const {
    reject_unknown();
    try {
      std::forward<Validate>(validate)();
    } catch (const InvalidArgument& e) {
      throw FileError(file_, path_, e.what());
    }
  }

  /// Converts one JSON value to T, throwing FileError naming `field` when it does not fit.
  /// Numbers must be finite; integers must be integral and in T's range.
  template <typename T>
  [[nodiscard]] T convert(const nlohmann::json& value, const std::string& field) const {
    if constexpr (std::is_same_v<T, bool>) {
      if (!value.is_boolean()) fail_type(field, "a boolean", value);
      return value.get<bool>();
    } else if constexpr (std::is_integral_v<T>) {
      if (!value.is_number_integer()) {
        if (value.is_number_float()) {
          const double d = value.get<double>();
          if (std::isfinite(d) && d == std::floor(d) && std::abs(d) < 9.0e15) {
            return checked_integer<T>(static_cast<long long>(d), field, value);
          }
        }
        fail_type(field, "an integer", value);
      }
      if (value.is_number_unsigned()) {
        const auto u = value.get<unsigned long long>();
        if constexpr (std::is_unsigned_v<T>) {  // the whole range, up to 2^64 - 1 for uint64
          if (u > static_cast<unsigned long long>(std::numeric_limits<T>::max())) {
            fail_type(field, "an integer in range", value);
          }
          return static_cast<T>(u);
        } else {
          if (u > static_cast<unsigned long long>(std::numeric_limits<long long>::max())) {
            fail_type(field, "an integer in range", value);
          }
          return checked_integer<T>(static_cast<long long>(u), field, value);
        }
      }
      return checked_integer<T>(value.get<long long>(), field, value);
    } else if constexpr (std::is_floating_point_v<T>) {
      if (!value.is_number()) fail_type(field, "a number", value);
      const auto d = value.get<T>();
      if (!std::isfinite(d)) fail_type(field, "a finite number", value);
      return d;
    } else if constexpr (std::is_same_v<T, std::string>) {
      if (!value.is_string()) fail_type(field, "a string", value);
      return value.get<std::string>();
    } else if constexpr (std::is_same_v<T, nlohmann::json>) {
      return value;
    } else {
      static_assert(is_vector<T>::value, "JsonObjectReader: unsupported field type");
      if (!value.is_array()) fail_type(field, "an array", value);
      T out;
      out.reserve(value.size());
      for (std::size_t i = 0; i < value.size(); ++i) {
        out.push_back(
            convert<typename T::value_type>(value[i], field + "[" + std::to_string(i) + "]"));
      }
      return out;
    }
  }

 private:
  template <typename T>
  struct is_vector : std::false_type {};
  template <typename U, typename A>
  struct is_vector<std::vector<U, A>> : std::true_type {};

  [[noreturn]] void fail_type(const std::string& field, std::string_view expected,
                              const nlohmann::json& value) const {
    throw FileError(file_, field,
                    "expected " + std::string(expected) + ", got " + describe_json(value));
  }

  template <typename T>
  T checked_integer(long long v, const std::string& field, const nlohmann::json& value) const {
    if (v < static_cast<long long>(std::numeric_limits<T>::min()) ||
        (v > 0 && static_cast<unsigned long long>(v) >
                      static_cast<unsigned long long>(std::numeric_limits<T>::max()))) {
      fail_type(field, "an integer in range", value);
    }
    return static_cast<T>(v);
  }

  const nlohmann::json& object_;
  std::string file_;
  std::string path_;
  std::set<std::string, std::less<>> read_;
};

}  // namespace lrft::core
