#pragma once
/// \file
/// The built-in task catalogue, mirroring the paper's suites in kinematic form:
/// SimplerEnv WidowX (BridgeData V2) and Google Robot (Fractal) tasks; LIBERO-Spatial, -Object,
/// -Goal and -10 (instructions and goals from LIBERO's task suites, data/libero/task_suites.json
/// in the repository); the four real-world Franka tasks. Workspaces, episode limits and success
/// rules follow SimplerEnv, bridge_data_robot and LIBERO (docs/sim.md); object sizes are
/// simulator choices of typical size. Each suite is written in its own header under
/// lrft/sim/tasks/, the builders they share in lrft/sim/detail/task_builders.hpp; the types are
/// those of lrft/sim/task_spec.hpp.
#include "lrft/core/result.hpp"
#include "lrft/sim/task_spec.hpp"
#include "lrft/sim/tasks/franka_real.hpp"
#include "lrft/sim/tasks/libero_10.hpp"
#include "lrft/sim/tasks/libero_goal.hpp"
#include "lrft/sim/tasks/libero_object.hpp"
#include "lrft/sim/tasks/libero_spatial.hpp"
#include "lrft/sim/tasks/simpler_google.hpp"
#include "lrft/sim/tasks/simpler_widowx.hpp"

#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::sim {

/// Every built-in task, in suite order (built once).
[[nodiscard]] inline const std::vector<TaskSpec>& all_tasks() {
  static const std::vector<TaskSpec> tasks = [] {
    std::vector<TaskSpec> all = detail::widowx_tasks();
    for (auto* suite : {&detail::google_tasks, &detail::libero_spatial, &detail::libero_object,
                        &detail::libero_goal, &detail::libero_10, &detail::franka_real_tasks}) {
      for (auto& t : (*suite)()) all.push_back(std::move(t));
    }
    return all;
  }();
  return tasks;
}

/// The task named `name`, or an invalid_argument error.
[[nodiscard]] inline core::Result<const TaskSpec*> find_task(std::string_view name) {
  for (const auto& task : all_tasks()) {
    if (task.name == name) return &task;
  }
  return core::fail(core::Errc::invalid_argument,
                    "unknown task '" + std::string(name) + "' (see `lrft sim tasks`)");
}

}  // namespace lrft::sim
