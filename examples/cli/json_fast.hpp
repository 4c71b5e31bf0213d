#pragma once
// The fast path of the `lrft` subcommands' JSON Lines: a reader for the common shapes of a line
// ({"actions": [[numbers] x H]}, {"ids": [integers]}, the fields of a `score` line) that builds
// no JSON document, and writers of the replies that allocate nothing once their buffer is warm.
//
// The reader accepts a line only when nlohmann::json would read it to the same values: the JSON
// grammar exactly (no leading zeros, no "+1", ".5", "1.", NaN or Infinity), keys without
// escapes, numbers that std::from_chars reads without a range error (libstdc++'s from_chars is
// correctly rounded, as glibc's strtod, which nlohmann uses; it reads first, and the few places
// where its grammar is wider than JSON's are checked after it), integers read in one pass, "-0"
// read as the integer 0 (as nlohmann reads it), no key twice. Anything else makes it answer false,
// and the caller then reads the line with nlohmann::json as before, so that what is accepted and
// every error message stay those of the full reader. The writers print what nlohmann::json::dump
// prints for the same values but for the digits of some doubles: integers in decimal, doubles
// with the fewest digits that read back to them in dump's layout (cli/json_double.hpp: "1.0",
// "1e-05", "-0.0"; dump's Grisu2 has a digit more for about one double in 1,700), non-finite
// doubles as null, objects with their keys sorted.

#include "cli/json_double.hpp"

#include <lrft/core/detail/json_cursor.hpp>
#include <lrft/core/types.hpp>

#include <nlohmann/json.hpp>

#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli::json_fast {

/// The cursor the line readers below read with (core/detail/json_cursor.hpp).
using Cursor = core::detail::JsonCursor;

/// A line {"actions": [[D numbers] x H]} and nothing else: its numbers row after row.
inline bool read_actions_line(std::string_view text, std::vector<double>& values, core::Index& rows,
                              core::Index& cols) {
  Cursor c(text);
  std::string_view key;
  return c.eat('{') && c.key(key) && key == "actions" && c.number_rows(values, rows, cols) &&
         c.eat('}') && c.at_end();
}

/// A line {"ids": [32-bit integers]} and nothing else.
inline bool read_ids_line(std::string_view text, core::TokenIds& ids) {
  Cursor c(text);
  std::string_view key;
  return c.eat('{') && c.key(key) && key == "ids" && c.int32_array(ids) && c.eat('}') && c.at_end();
}

/// Copies `values` (row after row) into `chunk`, resized to rows x cols.
inline void fill_chunk(const std::vector<double>& values, core::Index rows, core::Index cols,
                       core::ActionChunk& chunk) {
  chunk.resize(rows, cols);
  for (core::Index t = 0; t < rows; ++t) {
    for (core::Index k = 0; k < cols; ++k)
      chunk(t, k) = values[static_cast<std::size_t>(t * cols + k)];
  }
}

/// Appends an integer as nlohmann::json::dump prints it.
template <typename Int>
void append_int(std::string& out, Int value) {
  std::array<char, 24> buffer{};
  const auto [end, ec] = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
  out.append(buffer.data(), static_cast<std::size_t>(end - buffer.data()));
}

/// Writes a double as a JSON value to `p` and returns the end: the fewest digits that read back
/// to it, in nlohmann::json::dump's layout (cli/json_double.hpp), or null when it is not
/// finite, as dump prints it. [p, p + json_double::kBufferChars) must be writable.
inline char* write_double(char* p, double value) {
  if (std::isfinite(value)) return json_double::write(p, value);
  std::memcpy(p, "null", 4);
  return p + 4;
}

/// Appends a double as write_double writes it.
inline void append_double(std::string& out, double value) {
  std::array<char, json_double::kBufferChars> buffer;
  const char* end = write_double(buffer.data(), value);
  out.append(buffer.data(), static_cast<std::size_t>(end - buffer.data()));
}

/// Appends ids as a JSON array.
inline void append_ids(std::string& out, core::TokenSpan ids) {
  out += '[';
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (i != 0) out += ',';
    append_int(out, ids[i]);
  }
  out += ']';
}

/// Appends a chunk as a JSON array of rows (chunk_to_json(chunk).dump()'s layout, its doubles
/// as append_double writes them), written in place in `out` grown to what the longest text
/// would take, then cut to what it took.
inline void append_chunk(std::string& out, const core::ActionChunk& chunk) {
  const std::size_t start = out.size();
  const auto count = static_cast<std::size_t>(chunk.size());
  // each double, its comma or bracket; two brackets a row; the slack of the last write
  out.resize(start + count * (json_double::kMaxChars + 1) +
             2 * static_cast<std::size_t>(chunk.rows()) + 2 + json_double::kBufferChars);
  char* p = out.data() + start;
  *p++ = '[';
  for (core::Index t = 0; t < chunk.rows(); ++t) {
    if (t != 0) *p++ = ',';
    *p++ = '[';
    for (core::Index k = 0; k < chunk.cols(); ++k) {
      if (k != 0) *p++ = ',';
      p = write_double(p, chunk(t, k));
    }
    *p++ = ']';
  }
  *p++ = ']';
  out.resize(static_cast<std::size_t>(p - out.data()));
}

}  // namespace lrft::cli::json_fast
