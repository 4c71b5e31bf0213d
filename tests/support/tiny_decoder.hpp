#pragma once
// Test support: a chunk decoder small enough to compute by hand, for the reward and GRPO tests.

#include <lrft/core/errors.hpp>
#include <lrft/core/result.hpp>
#include <lrft/core/types.hpp>

#include <cstddef>

namespace lrft::testing_support {

/// 21 action tokens: token k is the value (k - 10) / 10 in [-1, 1], laid out row by row; any
/// count other than H * D, or an id outside [0, 21), fails. Counts its calls in the Scratch.
struct TinyDecoder {
  struct Scratch {
    int calls = 0;  ///< decode_into calls made with this scratch.
  };
  core::Result<void> decode_into(core::TokenSpan ids, core::ChunkShape s, core::ActionChunk& out,
                                 Scratch& scratch) const {
    ++scratch.calls;
    if (static_cast<core::Index>(ids.size()) != s.size())
      return core::fail(core::Errc::wrong_count, "wrong count");
    out.resize(s.horizon, s.dim);
    for (std::size_t i = 0; i < ids.size(); ++i) {
      if (ids[i] < 0 || ids[i] >= 21) return core::fail(core::Errc::id_out_of_range, "id");
      out(static_cast<core::Index>(i) / s.dim, static_cast<core::Index>(i) % s.dim) =
          (ids[i] - 10) / 10.0;
    }
    return core::ok();
  }
  [[nodiscard]] std::size_t vocab_size() const { return 21; }
};

}  // namespace lrft::testing_support
