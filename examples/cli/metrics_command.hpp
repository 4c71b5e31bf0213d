#pragma once
// `lrft metrics`: the continual-learning metrics FWT, NBT and AUC of a success matrix.

#include "cli/args.hpp"
#include "cli/command.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/metrics/continual.hpp>

#include <nlohmann/json.hpp>

#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace lrft::cli {

inline constexpr std::string_view kMetricsUsage =
    "usage: lrft metrics --success FILE\n"
    "\n"
    "Reads {\"success\": [[s for each task] for each stage]} with null before a task is learned "
    "and\n"
    "prints {\"fwt\", \"nbt\", \"auc\", \"tasks\": [{\"task\", \"learned_stage\", \"fwt\", "
    "\"nbt\", \"auc\"}]}\n"
    "(LIBERO's per-task definitions, averaged over tasks).\n";

/// Reads {"success": [[...]]} (null before a task is learned); FileError names the cell at fault.
inline metrics::SuccessMatrix success_matrix_from_json(const nlohmann::json& doc,
                                                       const std::string& source) {
  core::JsonObjectReader reader(doc, source);
  const auto& rows = reader.at("success");
  reader.reject_unknown();
  if (!rows.is_array()) throw core::FileError(source, "success", "expected an array of stages");
  metrics::SuccessMatrix s;
  for (std::size_t st = 0; st < rows.size(); ++st) {
    const std::string where = "success[" + std::to_string(st) + "]";
    if (!rows[st].is_array()) throw core::FileError(source, where, "expected an array of tasks");
    auto& row = s.emplace_back();
    for (std::size_t k = 0; k < rows[st].size(); ++k) {
      const auto& v = rows[st][k];
      if (v.is_null()) {
        row.emplace_back(std::nullopt);
      } else if (v.is_number()) {
        row.emplace_back(v.get<double>());
      } else {
        throw core::FileError(source, where + "[" + std::to_string(k) + "]",
                              "expected a number or null, got " + core::describe_json(v));
      }
    }
  }
  return s;
}

/// `lrft metrics --success FILE`: FWT, NBT, AUC and the per-task terms. Throws UsageError for a
/// bad command line, FileError naming the cell at fault.
inline int metrics_main(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"success"}, {"help"});
  if (args.flag("help")) {
    io.out << kMetricsUsage;
    return 0;
  }
  const auto path = args.required("success");
  const auto s = success_matrix_from_json(core::read_json_file(path), path);
  metrics::ContinualMetrics m;
  try {
    m = metrics::continual_metrics(s);
  } catch (const core::InvalidArgument& e) {
    throw core::FileError(path, "success", e.what());
  }
  nlohmann::json tasks = nlohmann::json::array();
  for (std::size_t k = 0; k < m.tasks.size(); ++k) {
    tasks.push_back({{"task", k},
                     {"learned_stage", m.tasks[k].learned_stage},
                     {"fwt", m.tasks[k].fwt},
                     {"nbt", m.tasks[k].nbt},
                     {"auc", m.tasks[k].auc}});
  }
  io.out << nlohmann::json{{"fwt", m.fwt}, {"nbt", m.nbt}, {"auc", m.auc}, {"tasks", tasks}}.dump()
         << "\n";
  return 0;
}

/// The `lrft metrics` subcommand.
[[nodiscard]] inline Command metrics_command() {
  return {"metrics", "continual-learning metrics FWT, NBT, AUC of a success matrix", metrics_main,
          "(see lrft metrics --help)\n"};
}

/// `lrft metrics` as main runs it: a usage error prints the message and a pointer to --help (exit
/// status 2), any other error the message (1).
inline int run_metrics(std::span<const std::string> argv, Io io) {
  return run_command(metrics_command(), argv, io);
}

}  // namespace lrft::cli
