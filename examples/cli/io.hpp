#pragma once
// Input and output shared by the `lrft` subcommands: action chunks from .npy or JSON Lines
// files, and the JSON-Lines-in, JSON-Lines-out loop with errors that name the line.

#include "cli/command.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/core/npy.hpp>
#include <lrft/core/types.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <istream>
#include <ostream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

/// A problem with one input line; reported as "line N: message".
class LineError : public std::runtime_error {
 public:
  LineError(std::size_t line, const std::string& message)
      : std::runtime_error("line " + std::to_string(line) + ": " + message) {}
};

/// An H x D chunk from a JSON array of H rows of D finite numbers; `where` names the input.
inline core::ActionChunk chunk_from_json_array(const nlohmann::json& rows,
                                               const std::string& where) {
  if (!rows.is_array() || rows.empty())
    throw std::runtime_error(where + ": expected a non-empty array of rows");
  const auto h = static_cast<core::Index>(rows.size());
  if (!rows[0].is_array() || rows[0].empty()) {
    throw std::runtime_error(where + ": row 0 is not a non-empty array of numbers");
  }
  const auto d = static_cast<core::Index>(rows[0].size());
  core::ActionChunk chunk(h, d);
  for (core::Index t = 0; t < h; ++t) {
    const auto& row = rows[static_cast<std::size_t>(t)];
    if (!row.is_array() || static_cast<core::Index>(row.size()) != d) {
      throw std::runtime_error(where + ": row " + std::to_string(t) + " does not have " +
                               std::to_string(d) + " values");
    }
    for (core::Index k = 0; k < d; ++k) {
      const auto& v = row[static_cast<std::size_t>(k)];
      if (!v.is_number() || !std::isfinite(v.get<double>())) {
        throw std::runtime_error(where + ": row " + std::to_string(t) + ", dimension " +
                                 std::to_string(k) + " is not a finite number");
      }
      chunk(t, k) = v.get<double>();
    }
  }
  return chunk;
}

/// The chunk in field "actions" of a JSON Lines record.
inline core::ActionChunk chunk_from_json(const nlohmann::json& line, std::size_t number,
                                         const char* field = "actions") {
  if (!line.is_object() || !line.contains(field)) {
    throw LineError(number, std::string("expected an object with field \"") + field + "\"");
  }
  try {
    return chunk_from_json_array(line.at(field), field);
  } catch (const LineError&) {
    throw;
  } catch (const std::exception& e) {
    throw LineError(number, e.what());
  }
}

/// A chunk as a JSON array of rows.
inline nlohmann::json chunk_to_json(const core::ActionChunk& chunk) {
  nlohmann::json rows = nlohmann::json::array();
  for (core::Index t = 0; t < chunk.rows(); ++t) {
    nlohmann::json row = nlohmann::json::array();
    for (core::Index d = 0; d < chunk.cols(); ++d) row.push_back(chunk(t, d));
    rows.push_back(std::move(row));
  }
  return rows;
}

/// The action chunks of a .npy file (float32/float64, N x H x D; N x D reads as N chunks of
/// H = 1), read from the file chunk by chunk as they are asked for (core::NpyReader), so that a
/// dataset of any size takes the memory of one chunk.
class NpyChunks {
 public:
  /// Opens `path` and reads its header; throws FileError for another dtype or rank, a zero
  /// extent, or a file too short for its shape.
  explicit NpyChunks(const std::filesystem::path& path) : file_(path) {
    const auto& header = file_.header();
    if (header.dtype != "<f4" && header.dtype != "<f8") {
      throw core::FileError(file_.path(), "descr",
                            "expected float32 or float64, got " + header.dtype);
    }
    const auto& shape = header.shape;
    if (shape.size() != 3 && shape.size() != 2) {
      throw core::FileError(file_.path(), "shape", "expected N x H x D (or N x D)");
    }
    n_ = shape[0];
    h_ = shape.size() == 3 ? shape[1] : 1;
    d_ = shape.back();
    if (n_ == 0 || h_ == 0 || d_ == 0)
      throw core::FileError(file_.path(), "shape", "has a zero extent");
  }

  /// The number of chunks, N.
  [[nodiscard]] std::size_t size() const noexcept { return n_; }

  /// Chunk `i` into `chunk` (resized to H x D); throws FileError for a value that is not finite
  /// or a file that ends before it.
  void get(std::size_t i, core::ActionChunk& chunk) {
    values_.resize(h_ * d_);
    file_.read_row(i, values_);
    chunk.resize(static_cast<core::Index>(h_), static_cast<core::Index>(d_));
    for (std::size_t t = 0; t < h_; ++t) {
      for (std::size_t k = 0; k < d_; ++k) {
        const double v = values_[t * d_ + k];
        if (!std::isfinite(v)) {
          throw core::FileError(file_.path(), "",
                                "chunk " + std::to_string(i) + ", step " + std::to_string(t) +
                                    ", dimension " + std::to_string(k) + " is not finite");
        }
        chunk(static_cast<core::Index>(t), static_cast<core::Index>(k)) = v;
      }
    }
  }

 private:
  core::NpyReader file_;
  std::size_t n_ = 0, h_ = 0, d_ = 0;
  std::vector<double> values_;  // one chunk, widened
};

/// Whether a path names a .npy file (by its extension).
inline bool is_npy(const std::filesystem::path& path) {
  return path.extension() == ".npy";
}

/// Action chunks from a .npy file (see NpyChunks) or a JSON Lines file of
/// {"actions": [[D numbers] x H]}; all chunks must share one shape.
inline std::vector<core::ActionChunk> read_action_chunks(const std::filesystem::path& path) {
  std::vector<core::ActionChunk> chunks;
  if (is_npy(path)) {
    NpyChunks npy(path);
    chunks.resize(npy.size());
    for (std::size_t i = 0; i < npy.size(); ++i) npy.get(i, chunks[i]);
    return chunks;
  }
  std::ifstream in(path);
  if (!in) throw core::FileError(path.string(), "", "cannot open for reading");
  std::string text;
  std::size_t number = 0;
  while (std::getline(in, text)) {
    ++number;
    if (text.find_first_not_of(" \t\r") == std::string::npos) continue;
    nlohmann::json line;
    try {
      line = nlohmann::json::parse(text);
      chunks.push_back(chunk_from_json(line, number));
    } catch (const std::exception& e) {
      throw core::FileError(path.string(), "", e.what());
    }
    if (chunks.back().rows() != chunks.front().rows() ||
        chunks.back().cols() != chunks.front().cols()) {
      throw core::FileError(path.string(), "",
                            "line " + std::to_string(number) + ": chunk shape differs from line 1");
    }
  }
  if (chunks.empty()) throw core::FileError(path.string(), "", "holds no chunks");
  return chunks;
}

/// Writes lines to a stream in blocks of 64 KiB. libstdc++'s file buffer hands a write of 1 KiB
/// or more straight to the system, so a decoded chunk's reply line (1.4 KiB) written alone cost
/// a system call each; gathered here they cost one a block. What is gathered is written by
/// flush() and by the destructor, so that the lines before an error are not lost.
class LineWriter {
 public:
  explicit LineWriter(std::ostream& out) : out_(out) {}
  LineWriter(const LineWriter&) = delete;
  LineWriter& operator=(const LineWriter&) = delete;
  ~LineWriter() { write_gathered(); }

  /// Writes `text` and a newline, unless `text` is empty.
  void line(std::string_view text) {
    if (text.empty()) return;
    gathered_ += text;
    gathered_ += '\n';
    if (gathered_.size() >= kBlock) write_gathered();
  }

  /// Writes what is gathered and flushes the stream.
  void flush() {
    write_gathered();
    out_.flush();
  }

 private:
  static constexpr std::size_t kBlock = 1 << 16;

  void write_gathered() {
    if (gathered_.empty()) return;
    out_.write(gathered_.data(), static_cast<std::streamsize>(gathered_.size()));
    gathered_.clear();
  }

  std::ostream& out_;
  std::string gathered_;
};

/// Reads the lines of a stream in blocks, as std::getline splits them (the last one may lack
/// its newline), without a copy or an allocation per line once warm. Before it waits for more
/// input than the stream holds it flushes `flush_before_wait`, so that a program that writes a
/// line and waits for the reply (a coprocess) gets it, as it did when std::cin, tied to
/// std::cout, flushed it before every line.
class LineReader {
 public:
  explicit LineReader(std::istream& in, LineWriter* flush_before_wait = nullptr)
      : in_(*in.rdbuf()), flush_(flush_before_wait) {}

  /// The next line, without its newline; false at the end of the input. The view lasts until
  /// the next call.
  bool next(std::string_view& line) {
    while (true) {
      const auto newline = buffer_.find('\n', scan_);
      if (newline != std::string::npos) {
        line = std::string_view(buffer_).substr(start_, newline - start_);
        start_ = scan_ = newline + 1;
        return true;
      }
      scan_ = buffer_.size();
      if (eof_) {
        if (start_ == buffer_.size()) return false;
        line = std::string_view(buffer_).substr(start_);
        start_ = scan_ = buffer_.size();
        return true;
      }
      refill();
    }
  }

 private:
  void refill() {
    buffer_.erase(0, start_);
    scan_ -= start_;
    start_ = 0;
    constexpr std::streamsize kBlock = 1 << 16;
    std::streamsize available = in_.in_avail();
    if (available <= 0) {
      if (flush_ != nullptr) flush_->flush();
      if (std::char_traits<char>::eq_int_type(in_.sgetc(), std::char_traits<char>::eof())) {
        eof_ = true;
        return;
      }
      available = in_.in_avail();
    }
    if (available <= 0) {  // a stream that does not say what it holds: up to the newline
      while (true) {
        const auto c = in_.sbumpc();
        if (std::char_traits<char>::eq_int_type(c, std::char_traits<char>::eof())) {
          eof_ = true;
          return;
        }
        buffer_ += std::char_traits<char>::to_char_type(c);
        if (buffer_.back() == '\n') return;
      }
    }
    const auto old = buffer_.size();
    const auto n = std::min(available, kBlock);
    buffer_.resize(old + static_cast<std::size_t>(n));
    const auto got = in_.sgetn(buffer_.data() + old, n);
    buffer_.resize(old + static_cast<std::size_t>(std::max<std::streamsize>(got, 0)));
    if (got <= 0) eof_ = true;
  }

  std::streambuf& in_;
  LineWriter* flush_;
  std::string buffer_;
  std::size_t start_ = 0;  // where the next line starts
  std::size_t scan_ = 0;   // how far from start_ no newline was found
  bool eof_ = false;
};

/// The file at `path`, opened into `file`, or `standard` when `path` is empty.
inline std::istream& input_stream(const std::string& path, std::ifstream& file,
                                  std::istream& standard) {
  if (path.empty()) return standard;
  file.open(path, std::ios::binary);
  if (!file) throw core::FileError(path, "", "cannot open for reading");
  return file;
}

/// Whether a line holds only blanks (spaces, tabs, carriage returns): it is skipped.
inline bool blank_line(std::string_view text) {
  return text.find_first_not_of(" \t\r") == std::string_view::npos;
}

/// Parses one line of JSON Lines; a line that is not JSON (a syntax error, a number no double
/// holds) throws LineError "line N: malformed JSON: ...".
inline nlohmann::json parse_json_line(std::string_view text, std::size_t number) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // syntax, or a number overflow (out_of_range)
    throw LineError(number, std::string("malformed JSON: ") + e.what());
  }
}

/// Reads lines from io.in and calls `handle(text, line_number, reply)` for each non-blank one;
/// what it appends to `reply` (cleared first) is printed as one line (nothing when it appends
/// nothing). Stops at the first line
/// that `handle` rejects (throws), reporting "line N: ..." on io.err (a LineError as it is);
/// returns the exit status.
template <typename Handler>
int for_each_line(Io io, Handler&& handle) {
  LineWriter writer(io.out);
  LineReader reader(io.in, &writer);
  std::string_view text;
  std::string reply;
  std::size_t number = 0;
  while (reader.next(text)) {
    ++number;
    if (blank_line(text)) continue;
    try {
      reply.clear();
      handle(text, number, reply);
    } catch (const LineError& e) {
      io.err << e.what() << "\n";
      return 1;
    } catch (const std::exception& e) {
      io.err << "line " << number << ": " << e.what() << "\n";
      return 1;
    }
    writer.line(reply);
  }
  writer.flush();
  return 0;
}

/// Reads JSON Lines from io.in, calls `handle(json, line_number)` for each non-blank line and
/// prints the JSON it returns. Stops at the first line that is not JSON or that `handle`
/// rejects (throws), reporting "line N: ..." on io.err; returns the exit status.
template <typename Handler>
int for_each_json_line(Io io, Handler&& handle) {
  return for_each_line(io, [&](std::string_view text, std::size_t number, std::string& reply) {
    reply += handle(parse_json_line(text, number), number).dump();
  });
}

}  // namespace lrft::cli
