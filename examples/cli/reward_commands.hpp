#pragma once
// The logic of `lrft score`, `lrft grpo` and `lrft metrics`: functions of the arguments and the
// streams, so that tests can run them on string streams. Registration is in the _command.cpp files.

#include "cli/args.hpp"
#include "cli/command.hpp"
#include "cli/io.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/metrics/continual.hpp>
#include <lrft/reward/fast_decoder.hpp>
#include <lrft/reward/process_reward.hpp>
#include <lrft/rl/advantages.hpp>
#include <lrft/rl/grpo_loss.hpp>
#include <lrft/rl/grpo_options.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <iterator>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace lrft::cli {

inline constexpr std::string_view kScoreUsage =
    "usage: lrft score --tokenizer DIR [--config reward.json] [--decode strict|pad_or_truncate]\n"
    "                  < completions.jsonl > rewards.jsonl\n"
    "\n"
    "Scores completions with the process reward r = omega * QACR + (1 - omega) * CTAR + lambda * "
    "FCR.\n"
    "Each input line is {\"pred\": [ids], \"target\": [ids], \"horizon\": H, \"dim\": D}, or\n"
    "{\"pred\": [ids], \"target_actions\": [[D numbers] x H]} (the target is then encoded with "
    "the\n"
    "tokenizer). Each output line is {\"valid\", \"fcr\", \"qacr\", \"ctar\", \"reward\", "
    "\"error\",\n"
    "\"coefficients\"} (the coefficient count the completion held; null when it did not decode "
    "that far).\n"
    "reward.json keys (defaults): alpha 5, beta 0.8, omega 0.7, lambda 0.1, pose_dims (all but "
    "the\n"
    "last), gripper_dims ([last]), gripper_threshold 0, lm_map null ({\"offset\": N},\n"
    "{\"from_end\": V, \"skip\": 128}, {\"table\": [...]}), eos_id null, strict_utf8 true, decode\n"
    "\"strict\" (\"pad_or_truncate\": QACR and CTAR read a wrong coefficient count padded or cut, "
    "as a\n"
    "FAST policy executes it; FCR stays the strict check). --decode overrides the file's decode.\n";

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

inline constexpr std::string_view kMetricsUsage =
    "usage: lrft metrics --success FILE\n"
    "\n"
    "Reads {\"success\": [[s for each task] for each stage]} with null before a task is learned "
    "and\n"
    "prints {\"fwt\", \"nbt\", \"auc\", \"tasks\": [{\"task\", \"learned_stage\", \"fwt\", "
    "\"nbt\", \"auc\"}]}\n"
    "(LIBERO's per-task definitions, averaged over tasks).\n";

namespace detail {

/// Runs `body`, turning exceptions into a message on io.err and an exit status (2 for usage).
template <typename Body>
int guarded(std::string_view command, Io io, Body&& body) {
  try {
    return body();
  } catch (const UsageError& e) {
    io.err << "lrft " << command << ": " << e.what() << "\n(see lrft " << command << " --help)\n";
    return 2;
  } catch (const std::exception& e) {
    io.err << "lrft " << command << ": error: " << e.what() << "\n";
    return 1;
  }
}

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

inline core::TokenIds ids_from_json(const nlohmann::json& line, const char* field,
                                    std::size_t number) {
  if (!line.contains(field))
    throw LineError(number, std::string("missing field \"") + field + "\"");
  const auto& v = line.at(field);
  if (!v.is_array())
    throw LineError(number, std::string("\"") + field + "\" is not an array of ids");
  core::TokenIds ids;
  ids.reserve(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_number_integer() || v[i].get<std::int64_t>() < INT32_MIN ||
        v[i].get<std::int64_t>() > INT32_MAX) {
      throw LineError(number, std::string("\"") + field + "\"[" + std::to_string(i) +
                                  "] is not a 32-bit integer id");
    }
    ids.push_back(static_cast<core::TokenId>(v[i].get<std::int64_t>()));
  }
  return ids;
}

inline core::Index positive_from_json(const nlohmann::json& line, const char* field,
                                      std::size_t number) {
  if (!line.contains(field) || !line.at(field).is_number_integer() ||
      line.at(field).get<std::int64_t>() <= 0 || line.at(field).get<std::int64_t>() > 1'000'000) {
    throw LineError(number, std::string("\"") + field + "\" must be a positive integer");
  }
  return static_cast<core::Index>(line.at(field).get<std::int64_t>());
}

}  // namespace detail

/// `lrft grpo`: one JSON batch on io.in -> advantages, loss and d loss / d logp on io.out.
inline int run_grpo(std::span<const std::string> argv, Io io) {
  return detail::guarded("grpo", io, [&] {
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
    const std::string text((std::istreambuf_iterator<char>(io.in)),
                           std::istreambuf_iterator<char>());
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
    const auto loss = rl::grpo_loss(
        rl::GrpoBatch<double>{logp, old_logp, ref_logp, mask, advantages}, options, grad);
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
  });
}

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

/// `lrft metrics --success FILE`: FWT, NBT, AUC and the per-task terms.
inline int run_metrics(std::span<const std::string> argv, Io io) {
  return detail::guarded("metrics", io, [&] {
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
    io.out
        << nlohmann::json{{"fwt", m.fwt}, {"nbt", m.nbt}, {"auc", m.auc}, {"tasks", tasks}}.dump()
        << "\n";
    return 0;
  });
}

/// `lrft score --tokenizer DIR [--config reward.json]`: JSON Lines of completions -> rewards.
inline int run_score(std::span<const std::string> argv, Io io) {
  return detail::guarded("score", io, [&] {
    const Args args(argv, {"tokenizer", "config", "decode"}, {"help"});
    if (args.flag("help")) {
      io.out << kScoreUsage;
      return 0;
    }
    reward::ProcessRewardOptions options;
    if (args.has("config")) {
      const auto path = args.required("config");
      options = reward::process_reward_options_from_json(core::read_json_file(path), path);
    }
    if (args.has("decode")) {
      try {
        options.decode = reward::reward_decode_from_string(args.required("decode"));
        options.validate();
      } catch (const core::InvalidArgument& e) {
        throw UsageError(std::string("--decode: ") + e.what());
      }
    }
    const auto tokenizer = tokenizer::FastTokenizer::load(args.required("tokenizer"));
    using Reward = reward::ProcessReward<tokenizer::FastTokenizer>;
    const Reward process_reward(tokenizer, options);
    Reward::Workspace workspace;
    tokenizer::FastTokenizer::Scratch encode_scratch;
    return for_each_json_line(io, [&](const nlohmann::json& line, std::size_t number) {
      if (!line.is_object()) throw LineError(number, "expected a JSON object");
      for (const auto& item : line.items()) {
        const auto& key = item.key();
        if (key != "pred" && key != "target" && key != "target_actions" && key != "horizon" &&
            key != "dim") {
          throw LineError(number, "unknown field \"" + key + "\"");
        }
      }
      const auto pred = detail::ids_from_json(line, "pred", number);
      std::optional<Reward::Target> target;
      if (line.contains("target_actions")) {
        if (line.contains("target"))
          throw LineError(number, "give \"target\" or \"target_actions\", not both");
        auto chunk = chunk_from_json(line, number, "target_actions");
        if (line.contains("horizon") &&
            detail::positive_from_json(line, "horizon", number) != chunk.rows()) {
          throw LineError(number, "\"horizon\" disagrees with target_actions");
        }
        if (line.contains("dim") &&
            detail::positive_from_json(line, "dim", number) != chunk.cols()) {
          throw LineError(number, "\"dim\" disagrees with target_actions");
        }
        core::TokenIds ids;
        if (auto encoded = tokenizer.encode_into(chunk, ids, encode_scratch); !encoded) {
          throw LineError(number, "target_actions: " + encoded.error().message);
        }
        target = process_reward.make_target(std::move(ids), std::move(chunk));
      } else {
        const auto ids = detail::ids_from_json(line, "target", number);
        const core::ChunkShape shape{detail::positive_from_json(line, "horizon", number),
                                     detail::positive_from_json(line, "dim", number)};
        auto decoded = process_reward.decode_target(ids, shape, workspace);
        if (!decoded) throw LineError(number, decoded.error().message);
        target = std::move(*decoded);
      }
      const auto b = process_reward.score(pred, *target, workspace);
      return nlohmann::json{
          {"valid", b.valid},
          {"fcr", b.fcr},
          {"qacr", b.qacr},
          {"ctar", b.ctar},
          {"reward", b.total},
          {"error", b.error ? nlohmann::json(core::to_string(*b.error)) : nlohmann::json()},
          {"coefficients",
           b.coefficients >= 0 ? nlohmann::json(b.coefficients) : nlohmann::json()}};
    });
  });
}

}  // namespace lrft::cli
