#pragma once
/// \file
/// An experiment's results from its units' records: results.json's content (the per-task
/// success of every method, the continual-learning matrices with FWT, NBT and AUC, the reward
/// curves, the forgetting and diagnosis statistics), and the files written from it: the CSV
/// tables, success_<method>.json and the SVG plots.
#include "trainer/options.hpp"
#include "trainer/plan.hpp"
#include "trainer/plot.hpp"
#include "trainer/stages.hpp"

#include <lrft/core/json_io.hpp>
#include <lrft/metrics/continual.hpp>
#include <lrft/sim.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace lrft::examples::trainer {

/// The units' records (UnitRunner::records) by unit name.
using UnitRecords = std::map<std::string, nlohmann::json>;

/// The success rate per task of evaluation unit `unit`.
[[nodiscard]] inline std::map<std::string, double> unit_rates(const UnitRecords& records,
                                                              const std::string& unit) {
  std::map<std::string, double> out;
  for (const auto& row : records.at(unit).at("eval"))
    out[row.at("task").get<std::string>()] = row.at("rate").get<double>();
  return out;
}

/// Mean success over the base tasks and over the new ones of a forgetting unit.
[[nodiscard]] inline std::pair<double, double> base_and_new_success(const TrainerOptions& options,
                                                                    const Plan& plan,
                                                                    const UnitRecords& records,
                                                                    const std::string& unit) {
  const auto& suite = plan.suite();
  const auto r = unit_rates(records, unit);
  double base = 0;
  double fresh = 0;
  const auto n_base = static_cast<std::size_t>(options.cl_base_tasks);
  for (std::size_t k = 0; k < suite.size(); ++k)
    (k < n_base ? base : fresh) += r.at(suite[k]->name);
  return {base / static_cast<double>(n_base), fresh / static_cast<double>(suite.size() - n_base)};
}

/// results.json's content from the records of every unit of `plan`.
[[nodiscard]] inline nlohmann::json assemble_results(const TrainerOptions& options,
                                                     const Plan& plan, const UnitRecords& records) {
  const auto& suite = plan.suite();
  auto rates = [&](const std::string& unit) { return unit_rates(records, unit); };
  nlohmann::json results;
  nlohmann::json names = nlohmann::json::array();
  for (const auto* t : suite) names.push_back(t->name);
  results["suite"] = options.suite;
  results["tasks"] = names;
  results["options"] = options.to_json();
  nlohmann::json methods = nlohmann::json::object();
  const auto pre_rates = rates("eval_pretrained");
  if (options.runs("multitask")) {
    nlohmann::json mt;
    mt["tasks"] = names;
    std::vector<std::pair<std::string, std::string>> rows = {{"pretrained", "eval_pretrained"},
                                                             {"sft", "mt_sft"}};
    for (const auto& v : plan.rft_variants()) rows.emplace_back(v, "mt_" + v);
    for (const auto& [method, unit] : rows) {
      const auto r = rates(unit);
      nlohmann::json per = nlohmann::json::array();
      double mean = 0;
      for (const auto* t : suite) {
        per.push_back(r.at(t->name));
        mean += r.at(t->name) / static_cast<double>(suite.size());
      }
      mt["success"][method] = per;
      mt["mean"][method] = mean;
      // The mean's standard error over the evaluation episodes (binomial per task, tasks
      // independent): sqrt(sum_k p_k (1 - p_k) / n_k) / K. Seeds add their own spread.
      double variance = 0;
      for (const auto* t : suite) {
        const double p = r.at(t->name);
        variance += p * (1.0 - p) / static_cast<double>(options.episodes);
      }
      mt["standard_error"][method] = std::sqrt(variance) / static_cast<double>(suite.size());
    }
    for (const auto& v : plan.rft_variants())
      mt["reward_curve"][v] = records.at("mt_" + v).at("log");
    results["multitask"] = mt;
  }
  if (options.runs("continual")) {
    nlohmann::json stages = nlohmann::json::array();
    for (std::size_t s = 0; s < plan.stage_count(); ++s) {
      nlohmann::json learned = nlohmann::json::array();
      const std::size_t first = s == 0 ? 0 : plan.learned_tasks(s) - 1;
      for (std::size_t k = first; k < plan.learned_tasks(s); ++k) learned.push_back(suite[k]->name);
      stages.push_back(learned);
    }
    results["continual"]["stages"] = stages;
    std::vector<std::string> list = {"pretrained", "sft"};
    for (const auto& v : plan.rft_variants()) list.push_back(v);
    for (const auto& method : list) {
      metrics::SuccessMatrix s;
      nlohmann::json matrix = nlohmann::json::array();
      for (std::size_t st = 0; st < plan.stage_count(); ++st) {
        const auto r =
            method == "pretrained" ? pre_rates : rates("cl_" + method + "_" + std::to_string(st));
        std::vector<std::optional<double>> row(suite.size());
        nlohmann::json jrow = nlohmann::json::array();
        for (std::size_t k = 0; k < suite.size(); ++k) {
          if (k < plan.learned_tasks(st)) {
            row[k] = r.at(suite[k]->name);
            jrow.push_back(*row[k]);
          } else {
            jrow.push_back(nullptr);
          }
        }
        s.push_back(row);
        matrix.push_back(jrow);
      }
      const auto m = metrics::continual_metrics(s);
      methods[method] = {{"success", matrix}, {"fwt", m.fwt}, {"nbt", m.nbt}, {"auc", m.auc}};
      if (method != "pretrained" && method != "sft") {
        nlohmann::json curve = nlohmann::json::array();
        for (std::size_t st = 0; st < plan.stage_count(); ++st) {
          for (const auto& row : records.at("cl_" + method + "_" + std::to_string(st)).at("log"))
            curve.push_back(row);
        }
        results["continual"]["reward_curve"][method] = curve;
      }
    }
  }
  if (options.runs("forgetting")) {
    const auto [base_old, base_new] = base_and_new_success(options, plan, records, "fg_base");
    nlohmann::json fg;
    fg["base"] = {{"base_tasks", base_old}, {"new_tasks", base_new}};
    fg["runs"] = nlohmann::json::array();
    for (const auto& u : plan.forgetting_units()) {
      const auto [old_tasks, new_tasks] = base_and_new_success(options, plan, records, u.unit);
      fg["runs"].push_back({{"unit", u.unit},
                            {"method", u.method},
                            {"setting", u.setting},
                            {"base_tasks", old_tasks},
                            {"new_tasks", new_tasks},
                            {"base_drop", base_old - old_tasks},
                            {"success", rates(u.unit)}});
    }
    results["forgetting"] = fg;
  }
  if (options.runs("diagnosis")) {
    for (const auto& [model_name, decode] : plan.diagnosis_units()) {
      results["diagnosis"][model_name][decode] =
          records.at("diag_" + model_name + "_" + decode).at("stats");
    }
  }
  results["methods"] = methods;
  return results;
}

/// Writes `results` (assemble_results) to `root`: results.json, and for each experiment in it
/// its CSV tables, JSON matrices and SVG plots. `suite_name` and `suite` are the suite's name
/// and tasks.
inline void write_results(const std::filesystem::path& root, const std::string& suite_name,
                          const std::vector<const sim::TaskSpec*>& suite,
                          const nlohmann::json& results) {
  core::write_json_file(root / "results.json", results);
  std::vector<std::string> task_names;
  for (const auto* t : suite) task_names.push_back(t->name);
  auto curve_csv = [&](const nlohmann::json& curve, const std::filesystem::path& path) {
    std::ostringstream csv;
    csv << "step";
    for (const char* field : kRftLogFields) csv << ',' << field;
    csv << '\n';
    std::size_t step = 0;
    for (const auto& r : curve) {
      csv << ++step;
      for (const char* field : kRftLogFields) csv << ',' << r.at(field).get<double>();
      csv << '\n';
    }
    core::write_file_atomic(path, csv.str());
  };
  if (results.contains("multitask")) {
    const auto& mt = results.at("multitask");
    std::ostringstream csv;
    csv << "task";
    std::vector<std::string> methods;
    for (const auto& [m, v] : mt.at("success").items()) methods.push_back(m);
    std::sort(methods.begin(), methods.end(), [](const std::string& a, const std::string& b) {
      auto rank = [](const std::string& x) {
        return x == "pretrained" ? 0 : x == "sft" ? 1 : x == "rft" ? 2 : 3;
      };
      return rank(a) != rank(b) ? rank(a) < rank(b) : a < b;
    });
    for (const auto& m : methods) csv << ',' << m;
    csv << '\n';
    for (std::size_t k = 0; k < task_names.size(); ++k) {
      csv << task_names[k];
      for (const auto& m : methods) csv << ',' << mt.at("success").at(m).at(k).get<double>();
      csv << '\n';
    }
    core::write_file_atomic(root / "multitask_success.csv", csv.str());
    std::vector<BarSeries> bars;
    for (const auto& m : methods) {
      BarSeries b{m, {}};
      for (const auto& v : mt.at("success").at(m)) b.values.push_back(v.get<double>());
      bars.push_back(b);
    }
    core::write_file_atomic(
        root / "multitask_success.svg",
        bar_chart_svg("Multi-task success rate per task (" + suite_name + ")", task_names, bars));
    for (const auto& [name, curve] : mt.at("reward_curve").items()) {
      curve_csv(curve, root / ("rewards_mt_" + name + ".csv"));
      core::write_file_atomic(
          root / ("rewards_mt_" + name + ".svg"),
          reward_curve_svg("Multi-task " + name + ": reward per GRPO step", curve));
    }
  }
  if (results.contains("continual")) {
    for (const auto& [method, entry] : results.at("methods").items()) {
      std::ostringstream csv;
      csv << "stage";
      for (const auto& n : task_names) csv << ',' << n;
      csv << '\n';
      std::size_t st = 0;
      for (const auto& row : entry.at("success")) {
        csv << st++;
        for (const auto& v : row) {
          csv << ',';
          if (!v.is_null()) csv << v.get<double>();
        }
        csv << '\n';
      }
      core::write_file_atomic(root / ("success_" + method + ".csv"), csv.str());
      core::write_json_file(root / ("success_" + method + ".json"),
                            {{"success", entry.at("success")}});
      char title[200];
      std::snprintf(title, sizeof title,
                    "Continual learning, %s: success[stage][task]  FWT %.2f  NBT %.2f  AUC %.2f",
                    method.c_str(), entry.at("fwt").get<double>(), entry.at("nbt").get<double>(),
                    entry.at("auc").get<double>());
      core::write_file_atomic(root / ("success_" + method + ".svg"),
                              matrix_svg(title, task_names, entry.at("success")));
    }
    if (results.at("continual").contains("reward_curve")) {
      for (const auto& [name, curve] : results.at("continual").at("reward_curve").items()) {
        curve_csv(curve, root / ("rewards_cl_" + name + ".csv"));
        core::write_file_atomic(
            root / ("rewards_cl_" + name + ".svg"),
            reward_curve_svg("Continual " + name + ": reward per GRPO step (stages in turn)",
                             curve));
      }
    }
  }
  if (results.contains("forgetting")) {
    const auto& fg = results.at("forgetting");
    std::ostringstream csv;
    csv << "unit,method,setting,base_tasks,new_tasks,base_drop\n";
    std::vector<ScatterPoint> points;
    points.push_back({"base", "base", 0.0, fg.at("base").at("new_tasks").get<double>()});
    for (const auto& run : fg.at("runs")) {
      csv << run.at("unit").get<std::string>() << ',' << run.at("method").get<std::string>() << ','
          << run.at("setting").get<std::string>() << ',' << run.at("base_tasks").get<double>()
          << ',' << run.at("new_tasks").get<double>() << ',' << run.at("base_drop").get<double>()
          << '\n';
      points.push_back({run.at("method").get<std::string>(), run.at("setting").get<std::string>(),
                        run.at("base_drop").get<double>(), run.at("new_tasks").get<double>()});
    }
    core::write_file_atomic(root / "forgetting.csv", csv.str());
    core::write_file_atomic(
        root / "forgetting.svg",
        scatter_svg("Forgetting: new-task success against the drop on the base tasks",
                    "drop of the base tasks' mean success (lower is better)",
                    "new tasks' mean success", points));
  }
}

}  // namespace lrft::examples::trainer
