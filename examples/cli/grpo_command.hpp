#pragma once
// `lrft grpo`: the GRPO advantages, loss and d loss / d logp of one batch (the math of TRL and
// verl), to check a Python trainer against.

#include "cli/args.hpp"
#include "cli/command.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/rl/advantages.hpp>
#include <lrft/rl/grpo_loss.hpp>
#include <lrft/rl/grpo_options.hpp>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <iterator>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

inline constexpr std::string_view kGrpoUsage =
    "usage: lrft grpo [--config grpo.json] < batch.json > result.json\n"
    "\n"
    "Reads one JSON batch {\"rewards\": [N], \"group\": [N group ids], \"logp\": [[T] x N],\n"
    "\"old_logp\": (default logp), \"ref_logp\": (needed when kl_coef > 0), \"mask\": (default all "
    "1)}\n"
    "and prints {\"advantages\", \"loss\", \"policy_loss\", \"kl\", \"clip_fraction\", "
    "\"tokens\",\n"
    "\"grad_logp\"}: the GRPO math of TRL / verl, to check a Python trainer against.\n"
    "grpo.json keys (defaults): std \"sample\" | \"population\", adv_eps 1e-4, scale \"group\" |\n"
    "\"batch\" | \"none\", clip_low 0.2, clip_high 0.2, kl_coef 0.001, kl \"k3\" | \"k1\" | \"k2\" "
    "|\n"
    "\"low_var_kl\" | \"abs\", loss_type \"grpo\" | \"bnpo\" | \"dr_grpo\" | \"dapo\", max_len "
    "(mask width),\n"
    "importance \"token\" | \"sequence_sum\" | \"sequence_mean\" (\"sequence\": TRL's, the mean),\n"
    "clip_ratio_c (verl's dual clip, e.g. 3; unset: off), log_ratio_clamp (verl: 20; unset: "
    "off).\n";

namespace detail {

/// An N x T matrix from a JSON array of N rows of T numbers; `rows` is the expected N.
inline rl::TokenMatrix<double> token_matrix(const nlohmann::json& doc, const char* field,
                                            std::size_t rows, std::optional<std::size_t> cols,
                                            const std::string& source) {
  const auto& value = doc.at(field);
  if (!value.is_array()) throw core::FileError(source, field, "expected an array of rows");
  if (value.size() != rows) {
    throw core::FileError(
        source, field,
        "has " + std::to_string(value.size()) + " rows for " + std::to_string(rows) + " rewards");
  }
  std::size_t width = cols.value_or(rows > 0 && value[0].is_array() ? value[0].size() : 0);
  rl::TokenMatrix<double> m(static_cast<core::Index>(rows), static_cast<core::Index>(width));
  for (std::size_t i = 0; i < rows; ++i) {
    const auto& row = value[i];
    const std::string where = std::string(field) + "[" + std::to_string(i) + "]";
    if (!row.is_array()) throw core::FileError(source, where, "expected an array of numbers");
    if (row.size() != width) {
      throw core::FileError(source, where,
                            "has " + std::to_string(row.size()) + " values, expected " +
                                std::to_string(width) + " (the width of logp)");
    }
    for (std::size_t t = 0; t < width; ++t) {
      if (!row[t].is_number()) {
        throw core::FileError(source, where + "[" + std::to_string(t) + "]",
                              "expected a number, got " + core::describe_json(row[t]));
      }
      m(static_cast<core::Index>(i), static_cast<core::Index>(t)) = row[t].get<double>();
    }
  }
  return m;
}

}  // namespace detail

/// `lrft grpo`: one JSON batch on io.in -> advantages, loss and d loss / d logp on io.out.
/// Throws UsageError for a bad command line, FileError naming the field at fault.
inline int grpo_main(std::span<const std::string> argv, Io io) {
  const Args args(argv, {"config"}, {"help"});
  if (args.flag("help")) {
    io.out << kGrpoUsage;
    return 0;
  }
  rl::GrpoOptions options;
  if (args.has("config")) {
    const auto path = args.required("config");
    options = rl::grpo_options_from_json(core::read_json_file(path), path);
  }
  const std::string source = "<stdin>";
  const std::string text((std::istreambuf_iterator<char>(io.in)), std::istreambuf_iterator<char>());
  const auto doc = core::parse_json(text, source);
  core::JsonObjectReader reader(doc, source);
  const auto rewards = reader.required<std::vector<double>>("rewards");
  if (rewards.empty()) throw core::FileError(source, "rewards", "empty batch");
  const auto group = reader.required<std::vector<std::int64_t>>("group");
  if (group.size() != rewards.size()) {
    throw core::FileError(source, "group",
                          "has " + std::to_string(group.size()) + " ids for " +
                              std::to_string(rewards.size()) + " rewards");
  }
  reader.ignore({"logp", "old_logp", "ref_logp", "mask"});
  reader.reject_unknown();
  if (!doc.contains("logp")) throw core::FileError(source, "logp", "missing");
  const auto logp = detail::token_matrix(doc, "logp", rewards.size(), std::nullopt, source);
  const auto width = static_cast<std::size_t>(logp.cols());
  const auto old_logp = doc.contains("old_logp")
                            ? detail::token_matrix(doc, "old_logp", rewards.size(), width, source)
                            : logp;
  const auto ref_logp = doc.contains("ref_logp")
                            ? detail::token_matrix(doc, "ref_logp", rewards.size(), width, source)
                            : rl::TokenMatrix<double>(0, 0);
  const auto mask = doc.contains("mask")
                        ? detail::token_matrix(doc, "mask", rewards.size(), width, source)
                        : rl::TokenMatrix<double>::Ones(logp.rows(), logp.cols());
  if (options.kl_coef != 0.0 && ref_logp.size() == 0) {
    throw core::FileError(source, "ref_logp",
                          "missing, and kl_coef is " + std::to_string(options.kl_coef));
  }
  std::vector<double> advantages(rewards.size());
  if (auto done = rl::group_advantages<double>(rewards, group, advantages, options); !done) {
    throw core::FileError(source, "rewards", done.error().message);
  }
  rl::TokenMatrix<double> grad(logp.rows(), logp.cols());
  const auto loss = rl::grpo_loss(rl::GrpoBatch<double>{logp, old_logp, ref_logp, mask, advantages},
                                  options, grad);
  if (!loss) throw core::FileError(source, "", loss.error().message);
  nlohmann::json grad_json = nlohmann::json::array();
  for (core::Index i = 0; i < grad.rows(); ++i) {
    grad_json.push_back(std::vector<double>(grad.row(i).begin(), grad.row(i).end()));
  }
  io.out << nlohmann::json{{"advantages", advantages},
                           {"loss", loss->loss},
                           {"policy_loss", loss->policy_loss},
                           {"kl", loss->kl},
                           {"clip_fraction", loss->clip_fraction},
                           {"tokens", loss->tokens},
                           {"grad_logp", grad_json}}
                .dump()
         << "\n";
  return 0;
}

/// The `lrft grpo` subcommand.
[[nodiscard]] inline Command grpo_command() {
  return {"grpo", "GRPO advantages, loss and d loss / d logp of a batch (TRL / verl math)",
          grpo_main, "(see lrft grpo --help)\n"};
}

/// `lrft grpo` as main runs it: a usage error prints the message and a pointer to --help (exit
/// status 2), any other error the message (1).
inline int run_grpo(std::span<const std::string> argv, Io io) {
  return run_command(grpo_command(), argv, io);
}

}  // namespace lrft::cli
