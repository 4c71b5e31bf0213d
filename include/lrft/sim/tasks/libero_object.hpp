#pragma once
/// \file
/// The LIBERO-Object suite of the task catalogue (lrft/sim/tasks.hpp): pick up one of ten
/// groceries among four others and place it in the basket. Instructions are LIBERO's
/// Task.language, goals its BDDL (:goal ...) predicates in kinematic form (both kept in
/// data/libero/task_suites.json in the repository); workspace and episode limit follow LIBERO
/// (docs/sim.md); object sizes are simulator choices of typical size.
#include "lrft/sim/detail/task_builders.hpp"
#include "lrft/sim/task_spec.hpp"

#include <cstddef>
#include <string>
#include <vector>

namespace lrft::sim::detail {

/// The LIBERO-Object tasks, in the suite's order (that of groceries()).
inline std::vector<TaskSpec> libero_object() {
  std::vector<TaskSpec> tasks;
  for (std::size_t i = 0; i < groceries().size(); ++i) {
    const std::string name = groceries()[i].name;
    tasks.push_back(
        {.name = "libero_object_" + std::to_string(i),
         .suite = "libero_object",
         .robot = "franka_panda",
         .max_steps = 300,
         .table_height = kLiberoTable,
         .variants = {{.instruction = "pick up the " + name + " and place it in the basket",
                       .objects = grocery_scene({.wanted = {name}, .distractors = 4}),
                       .goals = {in_basket(name)}}}});
  }
  return tasks;
}

}  // namespace lrft::sim::detail
