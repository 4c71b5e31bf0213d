#pragma once
/// \file
/// The multi-dimensional process reward of LifeLong-RFT (the paper's eq. for r, restated in
/// docs/rewards.md):
///
///     r = omega * QACR + (1 - omega) * CTAR + lambda * FCR
///
/// FCR is 1 when the completion is a valid chunk (its ids map to action tokens and decode to
/// exactly the target's H x D) and 0 otherwise. With `decode = strict` (the paper's) QACR and
/// CTAR are 0 for an invalid completion, so an invalid completion scores exactly 0; with
/// `decode = pad_or_truncate` they read the completion as a FAST policy executes it (a wrong
/// coefficient count padded with zeros or cut), while FCR stays the strict check. Paper
/// defaults: alpha 5, beta 0.8, omega 0.7, lambda 0.1, strict. One completion, one group, or a
/// batch of B prompts x G completions on all cores.

#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"
#include "lrft/core/parallel.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/reward/concepts/chunk_decoder.hpp"
#include "lrft/reward/ctar.hpp"
#include "lrft/reward/format_check.hpp"
#include "lrft/reward/qacr.hpp"

#include <nlohmann/json.hpp>

#include <array>
#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::reward {

/// How QACR and CTAR read a completion (FCR is always the strict check).
enum class RewardDecode {
  /// The paper's: a completion that fails the strict check scores 0 on every term.
  strict,
  /// As a FAST policy executes it (LeRobot's relaxed decoding): a wrong coefficient count is
  /// padded with zeros or cut before QACR and CTAR; other format errors still score 0.
  pad_or_truncate,
};

/// The name of a RewardDecode as reward.json spells it ("strict", "pad_or_truncate").
[[nodiscard]] constexpr std::string_view to_string(RewardDecode d) noexcept {
  return d == RewardDecode::strict ? "strict" : "pad_or_truncate";
}

/// The RewardDecode named `name`; throws core::InvalidArgument naming the known ones.
[[nodiscard]] inline RewardDecode reward_decode_from_string(std::string_view name) {
  if (name == "strict") return RewardDecode::strict;
  if (name == "pad_or_truncate") return RewardDecode::pad_or_truncate;
  throw core::InvalidArgument("unknown reward decode '" + std::string(name) +
                              "' (known: strict, pad_or_truncate)");
}

/// Every setting of the process reward; names and defaults are those of reward.json.
struct ProcessRewardOptions {
  double alpha = 5.0;   ///< CTAR's decay with distance; >= 0.
  double beta = 0.8;    ///< CTAR's weight of the pose term; in [0, 1].
  double omega = 0.7;   ///< Weight of QACR against CTAR; in [0, 1].
  double lambda = 0.1;  ///< Weight of FCR; finite.
  std::optional<std::vector<core::Index>> pose_dims;     ///< Default: every dimension but the last.
  std::optional<std::vector<core::Index>> gripper_dims;  ///< Default: the last dimension.
  double gripper_threshold = 0.0;  ///< Gripper state = value > threshold (NORA-Long: 0.5).
  LmMap lm_map = {};               ///< Where action tokens live in the LM vocabulary; identity.
  std::optional<core::TokenId> eos_id;  ///< LM id that ends a completion (not required).
  bool strict_utf8 =
      true;  ///< false: the Python reference's lenient UTF-8 (needs a RequestChunkDecoder).
  RewardDecode decode = RewardDecode::strict;  ///< How QACR and CTAR read a completion.

  /// Throws core::InvalidArgument naming the first setting out of its domain.
  void validate() const {
    auto bad = [](const std::string& what) {
      throw core::InvalidArgument("ProcessRewardOptions: " + what);
    };
    if (!(alpha >= 0.0) || !std::isfinite(alpha))
      bad("alpha = " + std::to_string(alpha) + " must be finite and >= 0");
    if (!(beta >= 0.0 && beta <= 1.0)) bad("beta = " + std::to_string(beta) + " must be in [0, 1]");
    if (!(omega >= 0.0 && omega <= 1.0))
      bad("omega = " + std::to_string(omega) + " must be in [0, 1]");
    if (!std::isfinite(lambda)) bad("lambda must be finite");
    if (!std::isfinite(gripper_threshold)) bad("gripper_threshold must be finite");
    if (!strict_utf8 && decode == RewardDecode::pad_or_truncate) {
      bad("strict_utf8 = false with decode = pad_or_truncate: a repaired count needs strict UTF-8");
    }
    auto check_dims = [&](const std::optional<std::vector<core::Index>>& dims, const char* name) {
      if (!dims) return;
      for (std::size_t i = 0; i < dims->size(); ++i) {
        if ((*dims)[i] < 0) bad(std::string(name) + "[" + std::to_string(i) + "] is negative");
        for (std::size_t j = 0; j < i; ++j) {
          if ((*dims)[j] == (*dims)[i])
            bad(std::string(name) + " repeats dimension " + std::to_string((*dims)[i]));
        }
      }
    };
    check_dims(pose_dims, "pose_dims");
    check_dims(gripper_dims, "gripper_dims");
    if (pose_dims && gripper_dims) {
      for (const auto p : *pose_dims) {
        for (const auto g : *gripper_dims) {
          if (p == g)
            bad("dimension " + std::to_string(p) + " is both a pose and a gripper dimension");
        }
      }
    }
  }
};

/// Every term of one completion's reward.
template <typename Scalar = double>
struct RewardBreakdown {
  Scalar fcr = 0;                   ///< 1 if valid, else 0.
  Scalar qacr = 0;                  ///< Token match (0 if invalid).
  Scalar ctar = 0;                  ///< Trajectory alignment (0 if invalid).
  Scalar total = 0;                 ///< omega * qacr + (1 - omega) * ctar + lambda * fcr.
  bool valid = false;               ///< Whether the format check passed.
  std::optional<core::Errc> error;  ///< Why it failed (id_out_of_range, wrong_count, ...).
  /// Coefficients the completion held before any repair; -1 when decoding stopped before the
  /// count was known (an id outside the vocabulary, invalid UTF-8) or the decoder does not say.
  std::int64_t coefficients = -1;

  /// The terms in the order of ProcessReward::term_names().
  [[nodiscard]] std::array<double, 3> terms() const noexcept {
    return {static_cast<double>(fcr), static_cast<double>(qacr), static_cast<double>(ctar)};
  }
};

/// The process reward over a decoder that models ChunkDecoder (FastTokenizer, or your own).
///
/// Holds a reference to the decoder, which must outlive it. Everything const is safe to call
/// from many threads at once, each with its own Workspace.
template <ChunkDecoder Decoder, typename Scalar = double>
class ProcessReward {
 public:
  using Breakdown = RewardBreakdown<Scalar>;  ///< One completion's terms.

  /// A demonstration's target, decoded once and scored against many completions.
  struct Target {
    core::TokenIds ids;       ///< Action-token ids (for QACR).
    core::ActionChunk chunk;  ///< The normalized H x D chunk (for CTAR); H is the horizon.
    /// The chunk's shape, the shape every completion must decode to.
    [[nodiscard]] core::ChunkShape shape() const noexcept { return {chunk.rows(), chunk.cols()}; }
  };

  /// Per-thread buffers; default-constructible, reused across calls.
  struct Workspace {
    typename Decoder::Scratch scratch;  ///< The decoder's buffers.
    core::TokenIds action_ids;          ///< The completion mapped to action tokens.
    core::ActionChunk decoded;          ///< The completion's decoded chunk.
  };

  /// A reward over `decoder`; throws core::InvalidArgument when options are out of range.
  explicit ProcessReward(const Decoder& decoder, ProcessRewardOptions options = {})
      : decoder_(&decoder), options_(std::move(options)) {
    options_.validate();
    if (!Traits::takes_requests &&
        (!options_.strict_utf8 || options_.decode != RewardDecode::strict)) {
      throw core::InvalidArgument(
          "ProcessReward: strict_utf8 = false and decode = pad_or_truncate need a decoder that "
          "models "
          "RequestChunkDecoder (decode_chunk); this one decodes strictly only");
    }
  }

  /// The options in use.
  [[nodiscard]] const ProcessRewardOptions& options() const noexcept { return options_; }

  /// The names of the terms of RewardBreakdown::terms(), for logs and statistics.
  [[nodiscard]] static constexpr std::array<std::string_view, 3> term_names() noexcept {
    return {"fcr", "qacr", "ctar"};
  }

  /// The target of action-token ids `ids` decoded to `shape`; fails with the decoder's error
  /// when they do not decode. Throws core::InvalidArgument when a configured dimension is not
  /// below shape.dim.
  [[nodiscard]] core::Result<Target> decode_target(core::TokenSpan ids, core::ChunkShape shape,
                                                   Workspace& workspace) const {
    check_dims(shape.dim);
    Target target;
    target.ids.assign(ids.begin(), ids.end());
    auto decoded =
        Traits::decode(*decoder_, ids, shape, target.chunk, workspace.scratch,
                       core::ChunkDecodeRequest{.strict_utf8 = options_.strict_utf8}, nullptr);
    if (!decoded) return core::fail(decoded.error().code, "target: " + decoded.error().message);
    if (target.chunk.rows() != shape.horizon || target.chunk.cols() != shape.dim ||
        !target.chunk.allFinite()) {
      return core::fail(core::Errc::wrong_count,
                        "target: the decoder returned no finite chunk of the shape asked");
    }
    return target;
  }

  /// A target from ids and the chunk they stand for (e.g. a demonstration's actions and their
  /// encoding). Throws core::InvalidArgument on an empty or non-finite chunk or dims out of range.
  [[nodiscard]] Target make_target(core::TokenIds ids, core::ActionChunk chunk) const {
    if (chunk.size() == 0 || !chunk.allFinite()) {
      throw core::InvalidArgument("ProcessReward::make_target: the chunk is empty or not finite");
    }
    check_dims(chunk.cols());
    return Target{std::move(ids), std::move(chunk)};
  }

  /// Targets of B prompts (action-token ids, all of `shape`), decoded in parallel. Throws
  /// core::InvalidArgument naming the first prompt whose target does not decode.
  [[nodiscard]] std::vector<Target> decode_targets(std::span<const core::TokenIds> target_ids,
                                                   core::ChunkShape shape, int threads = 0) const {
    if (target_ids.empty())
      throw core::InvalidArgument("ProcessReward::decode_targets: empty batch");
    std::vector<Target> targets(target_ids.size());
    std::vector<Workspace> workspaces(
        static_cast<std::size_t>(threads > 0 ? threads : core::default_thread_count()));
    std::vector<std::optional<core::Error>> errors(target_ids.size());
    core::parallel_for(
        static_cast<core::Index>(target_ids.size()),
        [&](core::Index b, int worker) {
          const auto i = static_cast<std::size_t>(b);
          auto t =
              decode_target(target_ids[i], shape, workspaces[static_cast<std::size_t>(worker)]);
          if (t) {
            targets[i] = std::move(*t);
          } else {
            errors[i] = t.error();
          }
        },
        threads);
    for (std::size_t i = 0; i < errors.size(); ++i) {
      if (errors[i]) {
        throw core::InvalidArgument("ProcessReward: the target of prompt " + std::to_string(i) +
                                    " does not decode: " + errors[i]->message);
      }
    }
    return targets;
  }

  /// The reward of one completion (LM ids) against `target`. Allocates nothing once
  /// `workspace` has seen a completion of this size, unless the completion is invalid and the
  /// decoder builds its error message.
  [[nodiscard]] Breakdown score(core::TokenSpan completion, const Target& target,
                                Workspace& workspace) const {
    Breakdown out;
    const std::int64_t bad = detail::map_action_ids(completion, options_.lm_map, options_.eos_id,
                                                    decoder_->vocab_size(), workspace.action_ids);
    if (bad >= 0) {
      out.error = static_cast<std::size_t>(bad) == completion.size() ? core::Errc::empty_input
                                                                     : core::Errc::id_out_of_range;
      return out;
    }
    const core::ChunkShape shape = target.shape();
    const bool relaxed = options_.decode == RewardDecode::pad_or_truncate;
    const core::ChunkDecodeRequest request{.strict_utf8 = options_.strict_utf8,
                                           .repair_count = relaxed};
    auto decoded = Traits::decode(*decoder_, workspace.action_ids, shape, workspace.decoded,
                                  workspace.scratch, request, &out.coefficients);
    if (!decoded) {
      out.error = decoded.error().code;
      return out;
    }
    if (workspace.decoded.rows() != shape.horizon || workspace.decoded.cols() != shape.dim) {
      out.error = core::Errc::wrong_count;
      return out;
    }
    if (!all_finite(workspace.decoded)) {
      out.error = core::Errc::non_finite;
      return out;
    }
    // Under pad_or_truncate the decode above succeeded on a repaired count too; the strict check
    // (FCR) still asks for exactly H x D coefficients.
    out.valid = !relaxed || out.coefficients < 0 || out.coefficients == shape.size();
    if (!out.valid) out.error = core::Errc::wrong_count;
    out.fcr = out.valid ? Scalar(1) : Scalar(0);
    out.qacr = qacr<Scalar>(workspace.action_ids, target.ids);
    out.ctar = ctar<Scalar>(workspace.decoded, target.chunk, dims(), ctar_params());
    const auto omega = static_cast<Scalar>(options_.omega);
    out.total = omega * out.qacr + (Scalar(1) - omega) * out.ctar +
                static_cast<Scalar>(options_.lambda) * out.fcr;
    return out;
  }

  /// The rewards of a group of completions against one target, into `out` (one per completion).
  /// Throws core::InvalidArgument when out.size() != completions.size().
  void score_group(const Target& target, std::span<const core::TokenIds> completions,
                   std::span<Breakdown> out, Workspace& workspace) const {
    if (out.size() != completions.size()) {
      throw core::InvalidArgument("ProcessReward::score_group: " + std::to_string(out.size()) +
                                  " outputs for " + std::to_string(completions.size()) +
                                  " completions");
    }
    for (std::size_t i = 0; i < completions.size(); ++i)
      out[i] = score(completions[i], target, workspace);
  }

  /// score_group with a workspace of its own (allocates; for callers that score rarely).
  void score_group(const Target& target, std::span<const core::TokenIds> completions,
                   std::span<Breakdown> out) const {
    Workspace workspace;
    score_group(target, completions, out, workspace);
  }

  /// The rewards of B prompts x G completions (prompt-major: completions[b * G + g] answers
  /// targets[b]) on `threads` workers (0: all cores), into `out`. Throws core::InvalidArgument
  /// on an empty batch, a completion count that is not a multiple of the target count
  /// (mismatched group sizes), or `out` of another size.
  void score_batch(std::span<const Target> targets, std::span<const core::TokenIds> completions,
                   std::span<Breakdown> out, int threads = 0) const {
    if (targets.empty() || completions.empty())
      throw core::InvalidArgument("ProcessReward::score_batch: empty batch");
    if (completions.size() % targets.size() != 0) {
      throw core::InvalidArgument(
          "ProcessReward::score_batch: " + std::to_string(completions.size()) +
          " completions do not form equal groups for " + std::to_string(targets.size()) +
          " prompts");
    }
    if (out.size() != completions.size()) {
      throw core::InvalidArgument("ProcessReward::score_batch: " + std::to_string(out.size()) +
                                  " outputs for " + std::to_string(completions.size()) +
                                  " completions");
    }
    const std::size_t group = completions.size() / targets.size();
    const int workers = threads > 0 ? threads : core::default_thread_count();
    std::vector<Workspace> workspaces(static_cast<std::size_t>(workers));
    core::parallel_for(
        static_cast<core::Index>(completions.size()),
        [&](core::Index i, int worker) {
          const auto k = static_cast<std::size_t>(i);
          out[k] = score(completions[k], targets[k / group],
                         workspaces[static_cast<std::size_t>(worker)]);
        },
        workers);
  }

 private:
  using Traits = ChunkDecoderTraits<Decoder>;

  // Whether every value is finite, as allFinite(): x - x is 0 exactly for finite x and NaN
  // otherwise, summed in SIMD packets (allFinite tests one value at a time).
  static bool all_finite(const core::ActionChunk& m) {
    return (m.array() - m.array()).sum() == 0.0;
  }

  void check_dims(core::Index d) const {
    if (d <= 0) throw core::InvalidArgument("ProcessReward: chunks need at least one dimension");
    auto check = [&](const std::optional<std::vector<core::Index>>& dims, const char* name) {
      if (!dims) return;
      for (const auto j : *dims) {
        if (j >= d) {
          throw core::InvalidArgument("ProcessReward: " + std::string(name) + " names dimension " +
                                      std::to_string(j) + " of a chunk of " + std::to_string(d) +
                                      " dimensions");
        }
      }
    };
    check(options_.pose_dims, "pose_dims");
    check(options_.gripper_dims, "gripper_dims");
  }

  [[nodiscard]] CtarDims dims() const noexcept {
    CtarDims d;
    if (options_.pose_dims) {
      d.default_pose = false;
      d.pose = *options_.pose_dims;
    }
    if (options_.gripper_dims) {
      d.default_gripper = false;
      d.gripper = *options_.gripper_dims;
    }
    return d;
  }

  [[nodiscard]] CtarParams ctar_params() const noexcept {
    return {options_.alpha, options_.beta, options_.gripper_threshold};
  }

  const Decoder* decoder_;
  ProcessRewardOptions options_;
};

/// Reads reward.json: every key optional with ProcessRewardOptions' defaults (lm_map null,
/// {"offset": N}, {"from_end": V, "skip": 128} or {"table": [...]}); an unknown key, a value of
/// the wrong type or out of range throws core::FileError naming `source` and the field.
[[nodiscard]] inline ProcessRewardOptions process_reward_options_from_json(
    const nlohmann::json& json, const std::string& source) {
  core::JsonObjectReader reader(json, source);
  ProcessRewardOptions o;
  o.alpha = reader.get("alpha", o.alpha);
  o.beta = reader.get("beta", o.beta);
  o.omega = reader.get("omega", o.omega);
  o.lambda = reader.get("lambda", o.lambda);
  o.pose_dims = reader.maybe<std::vector<core::Index>>("pose_dims");
  o.gripper_dims = reader.maybe<std::vector<core::Index>>("gripper_dims");
  o.gripper_threshold = reader.get("gripper_threshold", o.gripper_threshold);
  o.eos_id = reader.maybe<core::TokenId>("eos_id");
  o.strict_utf8 = reader.get("strict_utf8", o.strict_utf8);
  if (const auto decode = reader.maybe<std::string>("decode")) {
    try {
      o.decode = reward_decode_from_string(*decode);
    } catch (const core::InvalidArgument& e) {
      throw core::FileError(source, "decode", e.what());
    }
  }
  if (const auto map = reader.maybe<nlohmann::json>("lm_map")) {
    core::JsonObjectReader m(*map, source, "lm_map");
    try {
      if (m.contains("offset")) {
        o.lm_map = LmMap::offset(m.required<core::TokenId>("offset"));
      } else if (m.contains("from_end")) {
        o.lm_map = LmMap::from_end(m.required<core::TokenId>("from_end"),
                                   m.get<core::TokenId>("skip", 128));
      } else if (m.contains("table")) {
        o.lm_map = LmMap::table(m.required<std::vector<core::TokenId>>("table"));
      } else {
        throw core::FileError(
            source, "lm_map",
            "expected {\"offset\": N}, {\"from_end\": V, \"skip\": S} or {\"table\": [...]}");
      }
    } catch (const core::InvalidArgument& e) {
      throw core::FileError(source, "lm_map", e.what());
    }
    m.reject_unknown();
  }
  reader.finish([&] { o.validate(); });
  return o;
}

/// reward.json for `options` (every key written).
[[nodiscard]] inline nlohmann::json to_json(const ProcessRewardOptions& o) {
  nlohmann::json map;
  switch (o.lm_map.kind()) {
    case LmMap::Kind::identity:
      break;
    case LmMap::Kind::offset:
      map = {{"offset", o.lm_map.offset_value()}};
      break;
    case LmMap::Kind::from_end:
      map = {{"from_end", o.lm_map.vocab_size()}, {"skip", o.lm_map.skip()}};
      break;
    case LmMap::Kind::table:
      map = {{"table", o.lm_map.table_values()}};
      break;
  }
  auto dims = [](const std::optional<std::vector<core::Index>>& d) {
    return d ? nlohmann::json(*d) : nlohmann::json();
  };
  return nlohmann::json{{"alpha", o.alpha},
                        {"beta", o.beta},
                        {"omega", o.omega},
                        {"lambda", o.lambda},
                        {"pose_dims", dims(o.pose_dims)},
                        {"gripper_dims", dims(o.gripper_dims)},
                        {"gripper_threshold", o.gripper_threshold},
                        {"lm_map", map},
                        {"eos_id", o.eos_id ? nlohmann::json(*o.eos_id) : nlohmann::json()},
                        {"strict_utf8", o.strict_utf8},
                        {"decode", std::string(to_string(o.decode))}};
}

}  // namespace lrft::reward
