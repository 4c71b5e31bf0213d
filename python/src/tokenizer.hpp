#pragma once
/// \file
/// What the reward bindings share with the tokenizer bindings.

#include "common.hpp"

#include "lrft/core/result.hpp"
#include "lrft/tokenizer/fast.hpp"

#include <optional>
#include <string>

namespace lrft::python {

/// The Python view of a format check: ok, or the Errc name and the message.
struct FormatCheck {
  bool ok = false;                  ///< Whether the ids decode to a valid chunk.
  std::optional<std::string> code;  ///< The reason, when not ok.
  std::string message;              ///< The message, when not ok.

  /// The check's outcome from a Result.
  static FormatCheck from(const core::Result<void>& r);
};

/// DecodeOptions from the Python spelling of a mode ("strict", "reference", ...); ValueError
/// otherwise.
tokenizer::DecodeOptions decode_options(const std::string& mode);

/// An H x D chunk as a new float64 numpy array.
py::array_t<double> chunk_to_numpy(const core::ActionChunk& chunk);

}  // namespace lrft::python
