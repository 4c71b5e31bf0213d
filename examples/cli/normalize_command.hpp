#pragma once
// `lrft normalize`: fits quantile statistics to actions, or applies saved ones to chunks.

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"

#include <lrft/core/normalizer.hpp>

#include <nlohmann/json.hpp>

#include <span>
#include <string>
#include <string_view>

namespace lrft::cli {

inline constexpr std::string_view kNormalizeUsage =
    "usage: lrft normalize --actions FILE --stats OUT.json\n"
    "       lrft normalize --stats STATS.json [--inverse] < chunks.jsonl > normalized.jsonl\n"
    "\n"
    "With --actions (a .npy of shape N x H x D or N x D, or JSON Lines {\"actions\": [[...]]}),\n"
    "computes per-dimension q01/q99 and writes them to --stats. Without it, reads JSON Lines\n"
    "chunks on stdin and writes them normalized ((x - q01) / (q99 - q01 + 1e-6) * 2 - 1), or\n"
    "mapped back with --inverse.\n";

/// `lrft normalize`: --actions FILE --stats OUT.json fits, --stats FILE alone maps io.in's chunks.
/// Throws UsageError for a bad command line, other exceptions for bad files.
inline int normalize_main(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"actions", "stats"}, {"inverse", "help"});
  if (args.flag("help")) {
    io.out << kNormalizeUsage;
    return 0;
  }
  const std::string stats_path = args.required("stats");
  if (args.has("actions")) {
    const auto chunks = read_action_chunks(args.required("actions"));
    Eigen::MatrixXd rows(static_cast<core::Index>(chunks.size()) * chunks.front().rows(),
                         chunks.front().cols());
    core::Index r = 0;
    for (const auto& chunk : chunks) {
      rows.middleRows(r, chunk.rows()) = chunk;
      r += chunk.rows();
    }
    const auto normalizer = core::QuantileNormalizer::fit(rows);
    normalizer.save(stats_path);
    io.out << normalizer.to_json().dump() << "\n";
    return 0;
  }
  const auto normalizer = core::QuantileNormalizer::load(stats_path);
  return for_each_json_line(io, [&](const nlohmann::json& line, std::size_t number) {
    const auto chunk = chunk_from_json(line, number);
    const auto mapped = args.flag("inverse") ? normalizer.unnormalize<double>(chunk)
                                             : normalizer.normalize<double>(chunk);
    if (!mapped) throw LineError(number, mapped.error().message);
    return nlohmann::json{{"actions", chunk_to_json(*mapped)}};
  });
}

/// The `lrft normalize` subcommand.
[[nodiscard]] inline Command normalize_command() {
  return {"normalize", "fit quantile statistics, or normalize action chunks with them",
          normalize_main, "(see lrft normalize --help)\n"};
}

/// `lrft normalize` as main runs it: a usage error prints the message and a pointer to --help (exit
/// status 2), any other error the message (1).
inline int run_normalize(std::span<const std::string> argv, Io io) {
  return run_command(normalize_command(), argv, io);
}

}  // namespace lrft::cli
