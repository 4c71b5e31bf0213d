#pragma once
// The options of `lrft fit --tune-scales` (cli/scale_tuning.hpp) by name, and their usage
// text: what every `lrft fit` knows of scale tuning, with Ceres or without it (a program
// without it hands the command to one with it: cli/companion.hpp).

#include "cli/args.hpp"

#include <set>
#include <string>
#include <string_view>

namespace lrft::cli {

/// The usage text of the scale-tuning options, appended to `lrft fit`'s.
inline constexpr std::string_view kScaleTuningUsage =
    "\n"
    "Per-dimension scales (tuned with Ceres; only lrft reads a scale list, not the Python FAST):\n"
    "  --tune-scales                  tune one scale per dimension instead of --scale, with\n"
    "  --max-error E|E1,E2,...        the largest error per dimension (normalized units), or\n"
    "  --token-budget T               the most tokens per chunk on average\n"
    "  --error-metric rmse|max-abs    what --max-error bounds (default rmse)\n"
    "  --state-dims i,j               dimensions (a gripper) whose state, the side of\n"
    "  --state-threshold V            V (default 0), must be reproduced at every step\n"
    "  --compare-scalar               also fit scale 10 and compare, and report the tuned tokens\n"
    "                                 at the largest per-dimension RMSE that scale 10 reaches\n";

/// The valued options of scale tuning.
inline std::set<std::string, std::less<>> scale_tuning_valued_options() {
  return {"max-error", "token-budget", "error-metric", "state-dims", "state-threshold"};
}

/// The flags of scale tuning.
inline std::set<std::string, std::less<>> scale_tuning_flag_options() {
  return {"tune-scales", "compare-scalar"};
}

/// Whether the command line asks for scale tuning: --tune-scales or any option of it (which,
/// without --tune-scales, parse_scale_tuning_options rejects).
inline bool scale_tuning_requested(const Args& args) {
  for (const auto& name : scale_tuning_valued_options()) {
    if (args.has(name)) return true;
  }
  for (const auto& name : scale_tuning_flag_options()) {
    if (args.flag(name)) return true;
  }
  return false;
}

}  // namespace lrft::cli
