#pragma once
// Input and output shared by the `lrft` subcommands: action chunks from .npy or JSON Lines
// files, and the JSON-Lines-in, JSON-Lines-out loop with errors that name the line.

#include "cli/command.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/core/npy.hpp>
#include <lrft/core/types.hpp>

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <istream>
#include <stdexcept>
#include <string>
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

/// Action chunks from a .npy file (float32/float64, N x H x D; N x D reads as N chunks of H = 1)
/// or a JSON Lines file of {"actions": [[D numbers] x H]}; all chunks must share one shape.
inline std::vector<core::ActionChunk> read_action_chunks(const std::filesystem::path& path) {
  std::vector<core::ActionChunk> chunks;
  if (path.extension() == ".npy") {
    const auto array = core::read_npy(path);
    if (array.dtype != "<f4" && array.dtype != "<f8") {
      throw core::FileError(path.string(), "descr",
                            "expected float32 or float64, got " + array.dtype);
    }
    if (array.shape.size() != 3 && array.shape.size() != 2) {
      throw core::FileError(path.string(), "shape", "expected N x H x D (or N x D)");
    }
    const std::size_t n = array.shape[0];
    const std::size_t h = array.shape.size() == 3 ? array.shape[1] : 1;
    const std::size_t d = array.shape.back();
    if (n == 0 || h == 0 || d == 0)
      throw core::FileError(path.string(), "shape", "has a zero extent");
    chunks.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      core::ActionChunk chunk(static_cast<core::Index>(h), static_cast<core::Index>(d));
      for (std::size_t t = 0; t < h; ++t) {
        for (std::size_t k = 0; k < d; ++k) {
          const double v = array.data[(i * h + t) * d + k];
          if (!std::isfinite(v)) {
            throw core::FileError(path.string(), "",
                                  "chunk " + std::to_string(i) + ", step " + std::to_string(t) +
                                      ", dimension " + std::to_string(k) + " is not finite");
          }
          chunk(static_cast<core::Index>(t), static_cast<core::Index>(k)) = v;
        }
      }
      chunks.push_back(std::move(chunk));
    }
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

/// Reads JSON Lines from io.in, calls `handle(json, line_number)` for each non-blank line and
/// prints the JSON it returns. Stops at the first line that is not JSON or that `handle`
/// rejects (throws), reporting "line N: ..." on io.err; returns the exit status.
template <typename Handler>
int for_each_json_line(Io io, Handler&& handle) {
  std::string text;
  std::size_t number = 0;
  while (std::getline(io.in, text)) {
    ++number;
    if (text.find_first_not_of(" \t\r") == std::string::npos) continue;
    nlohmann::json line;
    try {
      line = nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {  // syntax, or a number overflow (out_of_range)
      io.err << "line " << number << ": malformed JSON: " << e.what() << "\n";
      return 1;
    }
    try {
      io.out << handle(line, number).dump() << "\n";
    } catch (const LineError& e) {
      io.err << e.what() << "\n";
      return 1;
    } catch (const std::exception& e) {
      io.err << "line " << number << ": " << e.what() << "\n";
      return 1;
    }
  }
  io.out.flush();
  return 0;
}

}  // namespace lrft::cli
