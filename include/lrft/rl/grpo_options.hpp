#pragma once
/// \file
/// GrpoOptions: every setting of the GRPO advantages and loss, with the names and defaults of
/// grpo.json (docs/grpo.md lists the TRL / verl setting each one corresponds to).

#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"
#include "lrft/core/types.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <optional>
#include <string>
#include <string_view>

namespace lrft::rl {

/// Which standard deviation normalizes the advantages.
enum class StdKind {
  sample,      ///< Unbiased (divides by n - 1), as torch.std in TRL and verl.
  population,  ///< Biased (divides by n).
};

/// Over which rewards the advantage's standard deviation is taken (TRL's scale_rewards).
enum class AdvantageScale {
  group,  ///< The completion's own group (the original GRPO).
  batch,  ///< All rewards of the batch (TRL scale_rewards="batch"); the mean stays per group.
  none,   ///< No division: r - group mean (Dr. GRPO; verl norm_adv_by_std_in_grpo=False).
};

/// The per-token estimator of KL(pi || pi_ref) added to the loss (verl's kl_penalty names).
enum class KlEstimator {
  k1,          ///< logp - ref.
  k2,          ///< 0.5 (logp - ref)^2.
  k3,          ///< exp(ref - logp) - (ref - logp) - 1 (TRL's estimator).
  low_var_kl,  ///< k3 with ref - logp clamped to [-20, 20] and the result clamped to [-10, 10]
               ///< (verl).
  abs,         ///< |logp - ref| (verl "abs").
};

/// How the per-token losses are aggregated into one number (TRL's loss_type).
enum class LossType {
  grpo,     ///< Mean over each sequence's tokens, then over sequences.
  bnpo,     ///< Mean over all tokens of the batch.
  dr_grpo,  ///< Sum over tokens divided by (number of sequences * max_len).
  dapo,     ///< Sum over tokens divided by the token count of the whole generation batch.
};

/// How the importance ratio pi / pi_old is formed. grpo.json's "sequence" is TRL's
/// importance_sampling_level="sequence", the mean log-ratio: sequence_mean.
enum class ImportanceLevel {
  token,          ///< One ratio per token: exp(logp_t - old_logp_t) (TRL "token").
  sequence_sum,   ///< One ratio per completion from its summed log-ratio: exp(sum_t (logp_t -
                  ///< old_t)).
  sequence_mean,  ///< One ratio per completion from the mean log-ratio (TRL "sequence", GSPO).
};

/// Every setting of GRPO advantages and loss; field names and defaults are those of grpo.json.
struct GrpoOptions {
  StdKind std = StdKind::sample;  ///< Sample (unbiased) or population std.
  double adv_eps = 1e-4;          ///< eps in (r - mean) / (std + eps); TRL 1e-4, verl 1e-6.
  AdvantageScale scale = AdvantageScale::group;  ///< Per group, per batch, or no scaling.
  double clip_low = 0.2;                         ///< The ratio is clipped below at 1 - clip_low.
  double clip_high = 0.2;                        ///< The ratio is clipped above at 1 + clip_high.
  double kl_coef = 0.001;                ///< LifeLong-RFT's gamma (TRL beta, verl kl_loss_coef).
  KlEstimator kl = KlEstimator::k3;      ///< The KL estimator.
  LossType loss_type = LossType::grpo;   ///< The aggregation.
  ::std::optional<core::Index> max_len;  ///< dr_grpo's length; default: the mask's width.
  ImportanceLevel importance = ImportanceLevel::token;  ///< Token or sequence importance ratios.
  /// Dual clip (verl's clip_ratio_c, 3 there): for A < 0 the surrogate is capped at -A * c, so a
  /// ratio above c adds no gradient. Unset: off (TRL has none); when set, > 1.
  ::std::optional<double> clip_ratio_c;
  /// The log-ratio is clamped to [-L, L] before exp (verl clamps at 20), with no gradient
  /// outside. Unset: no clamp (TRL); when set, finite and > 0.
  ::std::optional<double> log_ratio_clamp;

  /// Throws core::InvalidArgument naming the first setting out of its domain.
  void validate() const;
};

/// The grpo.json spelling of a StdKind.
[[nodiscard]] constexpr std::string_view to_string(StdKind v) noexcept {
  return v == StdKind::sample ? "sample" : "population";
}
/// The grpo.json spelling of an AdvantageScale.
[[nodiscard]] constexpr std::string_view to_string(AdvantageScale v) noexcept {
  switch (v) {
    case AdvantageScale::group:
      return "group";
    case AdvantageScale::batch:
      return "batch";
    case AdvantageScale::none:
      return "none";
  }
  return "group";
}
/// The grpo.json spelling of a KlEstimator.
[[nodiscard]] constexpr std::string_view to_string(KlEstimator v) noexcept {
  switch (v) {
    case KlEstimator::k1:
      return "k1";
    case KlEstimator::k2:
      return "k2";
    case KlEstimator::k3:
      return "k3";
    case KlEstimator::low_var_kl:
      return "low_var_kl";
    case KlEstimator::abs:
      return "abs";
  }
  return "k3";
}
/// The grpo.json spelling of a LossType.
[[nodiscard]] constexpr std::string_view to_string(LossType v) noexcept {
  switch (v) {
    case LossType::grpo:
      return "grpo";
    case LossType::bnpo:
      return "bnpo";
    case LossType::dr_grpo:
      return "dr_grpo";
    case LossType::dapo:
      return "dapo";
  }
  return "grpo";
}
/// The grpo.json spelling of an ImportanceLevel.
[[nodiscard]] constexpr std::string_view to_string(ImportanceLevel v) noexcept {
  switch (v) {
    case ImportanceLevel::token:
      return "token";
    case ImportanceLevel::sequence_sum:
      return "sequence_sum";
    case ImportanceLevel::sequence_mean:
      return "sequence_mean";
  }
  return "token";
}

inline void GrpoOptions::validate() const {
  auto bad = [](const char* field, double value, const char* rule) {
    throw core::InvalidArgument("GrpoOptions::" + ::std::string(field) + " = " +
                                ::std::to_string(value) + ": " + rule);
  };
  if (!(adv_eps >= 0.0) || !::std::isfinite(adv_eps))
    bad("adv_eps", adv_eps, "must be finite and >= 0");
  if (!(clip_low >= 0.0 && clip_low <= 1.0)) bad("clip_low", clip_low, "must be in [0, 1]");
  if (!(clip_high >= 0.0) || !::std::isfinite(clip_high))
    bad("clip_high", clip_high, "must be finite and >= 0");
  if (!(kl_coef >= 0.0) || !::std::isfinite(kl_coef))
    bad("kl_coef", kl_coef, "must be finite and >= 0");
  if (max_len && *max_len <= 0) bad("max_len", static_cast<double>(*max_len), "must be positive");
  if (clip_ratio_c && !(*clip_ratio_c > 1.0 && ::std::isfinite(*clip_ratio_c))) {
    bad("clip_ratio_c", *clip_ratio_c,
        "must be finite and > 1 (verl: 3), or unset for no dual clip");
  }
  if (log_ratio_clamp && !(*log_ratio_clamp > 0.0 && ::std::isfinite(*log_ratio_clamp))) {
    bad("log_ratio_clamp", *log_ratio_clamp,
        "must be finite and > 0 (verl: 20), or unset for no clamp");
  }
}

namespace detail {

template <typename Enum, std::size_t N>
Enum parse_enum(core::JsonObjectReader& reader, std::string_view key, Enum fallback,
                const Enum (&values)[N]) {
  if (!reader.contains(key)) {
    reader.ignore({key});
    return fallback;
  }
  const auto text = reader.required<std::string>(key);
  std::string allowed;
  for (const Enum v : values) {
    if (to_string(v) == text) return v;
    allowed += (allowed.empty() ? "\"" : ", \"") + std::string(to_string(v)) + "\"";
  }
  throw core::FileError(reader.file(), reader.field_path(key),
                        "unknown value \"" + text + "\" (expected one of " + allowed + ")");
}

}  // namespace detail

/// Reads grpo.json: every key optional with GrpoOptions' defaults; an unknown key, a value of
/// the wrong type or out of its domain throws core::FileError naming `source` and the field.
[[nodiscard]] inline GrpoOptions grpo_options_from_json(const nlohmann::json& json,
                                                        const std::string& source) {
  core::JsonObjectReader reader(json, source);
  GrpoOptions o;
  o.std = detail::parse_enum(reader, "std", o.std, {StdKind::sample, StdKind::population});
  o.adv_eps = reader.get("adv_eps", o.adv_eps);
  o.scale =
      detail::parse_enum(reader, "scale", o.scale,
                         {AdvantageScale::group, AdvantageScale::batch, AdvantageScale::none});
  o.clip_low = reader.get("clip_low", o.clip_low);
  o.clip_high = reader.get("clip_high", o.clip_high);
  o.kl_coef = reader.get("kl_coef", o.kl_coef);
  o.kl = detail::parse_enum(reader, "kl", o.kl,
                            {KlEstimator::k1, KlEstimator::k2, KlEstimator::k3,
                             KlEstimator::low_var_kl, KlEstimator::abs});
  o.loss_type =
      detail::parse_enum(reader, "loss_type", o.loss_type,
                         {LossType::grpo, LossType::bnpo, LossType::dr_grpo, LossType::dapo});
  o.max_len = reader.maybe<core::Index>("max_len");
  if (reader.contains("importance") && json.at("importance") == "sequence") {
    // TRL's spelling (importance_sampling_level="sequence", GSPO): the mean log-ratio. Before
    // sequence_sum existed, lrft read "sequence" as the sum; grpo.json files meaning the sum
    // write "sequence_sum".
    o.importance = ImportanceLevel::sequence_mean;
    reader.ignore({"importance"});
  } else {
    o.importance = detail::parse_enum(
        reader, "importance", o.importance,
        {ImportanceLevel::token, ImportanceLevel::sequence_sum, ImportanceLevel::sequence_mean});
  }
  o.clip_ratio_c = reader.maybe<double>("clip_ratio_c");
  o.log_ratio_clamp = reader.maybe<double>("log_ratio_clamp");
  reader.finish([&] { o.validate(); });
  return o;
}

/// grpo.json for `options` (every key written; max_len, clip_ratio_c and log_ratio_clamp null
/// when unset).
[[nodiscard]] inline nlohmann::json to_json(const GrpoOptions& options) {
  return nlohmann::json{
      {"std", to_string(options.std)},
      {"adv_eps", options.adv_eps},
      {"scale", to_string(options.scale)},
      {"clip_low", options.clip_low},
      {"clip_high", options.clip_high},
      {"kl_coef", options.kl_coef},
      {"kl", to_string(options.kl)},
      {"loss_type", to_string(options.loss_type)},
      {"max_len", options.max_len ? nlohmann::json(*options.max_len) : nlohmann::json()},
      {"importance", to_string(options.importance)},
      {"clip_ratio_c",
       options.clip_ratio_c ? nlohmann::json(*options.clip_ratio_c) : nlohmann::json()},
      {"log_ratio_clamp",
       options.log_ratio_clamp ? nlohmann::json(*options.log_ratio_clamp) : nlohmann::json()}};
}

}  // namespace lrft::rl
