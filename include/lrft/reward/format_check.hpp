#pragma once
/// \file
/// The first step of every reward: a language model's completion -> action-token ids.
///
/// LmMap says where the action tokens live in the language model's vocabulary:
///  - identity: the completion already holds action-token ids;
///  - offset N: action token k is LM id N + k (NORA / NORA-Long: N = 151665, `<robot_action_k>`);
///  - from_end V, skip S: action token k is LM id V - 1 - S - k (openpi pi0-FAST on PaliGemma,
///    S = 128);
///  - table: action token k is LM id table[k].
/// An LM id that maps to no action token in [0, action vocabulary) makes the completion invalid
/// (Errc::id_out_of_range). An optional end-of-sequence id (an LM id) ends the completion: it and
/// every id after it are ignored. The eos is not required: a completion without one (cut at the
/// length limit) is scored on all its ids, since it either decodes to the chunk or it does not.

#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/lm_map.hpp"

#include <algorithm>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace lrft::reward {

/// The placement of action tokens in a language model's vocabulary (tokenizer/lm_map.hpp).
using tokenizer::LmMap;

namespace detail {

/// to_action_ids without a message: the failing position (or completion.size() when the
/// completion holds no action token), or -1 on success.
inline std::int64_t map_action_ids(core::TokenSpan completion, const LmMap& map,
                                   std::optional<core::TokenId> eos_id, std::size_t action_vocab,
                                   core::TokenIds& out) {
  out.clear();
  for (std::size_t i = 0; i < completion.size(); ++i) {
    const core::TokenId id = completion[i];
    if (eos_id && id == *eos_id) break;
    const core::TokenId k = map.to_action(id, action_vocab);
    if (k < 0) return static_cast<std::int64_t>(i);
    out.push_back(k);
  }
  return out.empty() ? static_cast<std::int64_t>(completion.size()) : -1;
}

}  // namespace detail

/// Maps a completion of LM ids to action-token ids into `out` (cleared first), stopping at the
/// first `eos_id` if given. Fails with Errc::id_out_of_range naming the position and id of the
/// first LM id outside the action range, and with Errc::empty_input when nothing precedes the
/// eos (or the completion is empty). Allocates nothing on success once `out` has grown.
inline core::Result<void> to_action_ids(core::TokenSpan completion, const LmMap& map,
                                        std::optional<core::TokenId> eos_id,
                                        std::size_t action_vocab, core::TokenIds& out) {
  const std::int64_t at = detail::map_action_ids(completion, map, eos_id, action_vocab, out);
  if (at < 0) return core::ok();
  if (static_cast<std::size_t>(at) == completion.size()) {
    return core::fail(core::Errc::empty_input, "the completion has no action tokens");
  }
  const auto i = static_cast<std::size_t>(at);
  return core::fail(core::Errc::id_out_of_range, "completion[" + std::to_string(i) +
                                                     "] = " + std::to_string(completion[i]) +
                                                     " is not an action token");
}

}  // namespace lrft::reward
