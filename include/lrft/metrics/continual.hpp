#pragma once
/// \file
/// Continual-learning metrics from a success matrix s[stage][task] (LIBERO's per-task
/// definitions). Task k appears (is non-null) from the stage l_k that learns it on:
///
///     FWT_k = s[l_k][k]
///     NBT_k = mean over stages tau > l_k of (s[l_k][k] - s[tau][k])   (0 when l_k is the last
///     stage) AUC_k = mean of s[l_k][k] and every s[tau][k], tau > l_k
///
/// and FWT, NBT, AUC are the means of the per-task values over all tasks.

#include "lrft/core/errors.hpp"

#include <cmath>
#include <optional>
#include <string>
#include <vector>

namespace lrft::metrics {

/// s[stage][task]: a success rate, or std::nullopt before the task is learned.
using SuccessMatrix = std::vector<std::vector<std::optional<double>>>;

/// One task's terms.
struct TaskMetrics {
  std::size_t learned_stage = 0;  ///< l_k, the first stage with a value.
  double fwt = 0;                 ///< s[l_k][k].
  double nbt = 0;                 ///< Mean drop over later stages (0 with none).
  double auc = 0;                 ///< Mean of s[l_k][k] and all later values.
};

/// The averages and the per-task terms.
struct ContinualMetrics {
  double fwt = 0;                  ///< Mean FWT_k over tasks.
  double nbt = 0;                  ///< Mean NBT_k over tasks.
  double auc = 0;                  ///< Mean AUC_k over tasks.
  std::vector<TaskMetrics> tasks;  ///< Per task, in column order.
};

/// FWT, NBT and AUC of `s` (see the file comment). Throws core::InvalidArgument, naming the
/// stage and task, when `s` is empty, its rows differ in length, a value is not finite, a task
/// is never learned, or a task has a null after it was learned.
[[nodiscard]] inline ContinualMetrics continual_metrics(const SuccessMatrix& s) {
  if (s.empty() || s.front().empty())
    throw core::InvalidArgument("continual_metrics: empty success matrix");
  const std::size_t stages = s.size();
  const std::size_t tasks = s.front().size();
  for (std::size_t st = 0; st < stages; ++st) {
    if (s[st].size() != tasks) {
      throw core::InvalidArgument("continual_metrics: stage " + std::to_string(st) + " has " +
                                  std::to_string(s[st].size()) + " tasks, stage 0 has " +
                                  std::to_string(tasks));
    }
  }
  ContinualMetrics out;
  out.tasks.resize(tasks);
  for (std::size_t k = 0; k < tasks; ++k) {
    std::size_t first = stages;
    for (std::size_t st = 0; st < stages; ++st) {
      const auto& v = s[st][k];
      if (!v) {
        if (first < stages) {
          throw core::InvalidArgument("continual_metrics: task " + std::to_string(k) +
                                      " is null at stage " + std::to_string(st) +
                                      " after being learned at stage " + std::to_string(first));
        }
        continue;
      }
      if (!std::isfinite(*v)) {
        throw core::InvalidArgument("continual_metrics: s[" + std::to_string(st) + "][" +
                                    std::to_string(k) + "] is not finite");
      }
      if (first == stages) first = st;
    }
    if (first == stages)
      throw core::InvalidArgument("continual_metrics: task " + std::to_string(k) +
                                  " is never learned");
    TaskMetrics& m = out.tasks[k];
    m.learned_stage = first;
    m.fwt = *s[first][k];
    double drop = 0;
    double later = 0;
    for (std::size_t st = first + 1; st < stages; ++st) {
      drop += m.fwt - *s[st][k];
      later += *s[st][k];
    }
    const auto count = static_cast<double>(stages - first - 1);
    m.nbt = count > 0 ? drop / count : 0.0;
    m.auc = (m.fwt + later) / (count + 1.0);
    out.fwt += m.fwt;
    out.nbt += m.nbt;
    out.auc += m.auc;
  }
  out.fwt /= static_cast<double>(tasks);
  out.nbt /= static_cast<double>(tasks);
  out.auc /= static_cast<double>(tasks);
  return out;
}

}  // namespace lrft::metrics
