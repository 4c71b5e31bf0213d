#pragma once
/// \file
/// The LIBERO-Goal suite of the task catalogue (lrft/sim/tasks.hpp): ten goals in one kitchen
/// scene (open a drawer, put the bowl on the stove, turn on the stove, ...). Instructions are
/// LIBERO's Task.language, goals its BDDL (:goal ...) predicates in kinematic form (both kept in
/// data/libero/task_suites.json in the repository); workspace and episode limit follow LIBERO
/// (docs/sim.md); object sizes are simulator choices of typical size.
#include "lrft/sim/detail/task_builders.hpp"
#include "lrft/sim/scene.hpp"
#include "lrft/sim/task_spec.hpp"

#include <string>
#include <utility>
#include <vector>

namespace lrft::sim::detail {

/// The LIBERO-Goal scene with its plate as `plate_object`: the bowl, the plate, the wine
/// bottle, the cream cheese, the wine rack and the region in front of the stove, in the kitchen.
inline std::vector<ObjectSpawn> libero_goal_scene(Object plate_object) {
  return kitchen({
      scattered(black_bowl(), {.center = {0.42, -0.04}}),
      scattered(std::move(plate_object), {.center = {0.55, 0.05}}),
      scattered({.name = "wine bottle",
                 .shape = Shape::cylinder,
                 .half_extents = {0.035, 0.035, 0.10},
                 .grip = 0.05,
                 .color = {60, 20, 30}},
                {.center = {0.47, -0.16}}),
      scattered(grocery(grocery_index("cream cheese")), {.center = {0.42, 0.14}}),
      {.object = {.name = "wine rack",
                  .shape = Shape::box,
                  .half_extents = {0.05, 0.08, 0.06},
                  .graspable = false,
                  .support = true,
                  .support_depth = 0.03,
                  .color = {120, 80, 40}},
       .center = {0.68, 0.0},
       .height = kLiberoTable},
      {.object = {.name = "stove front region",
                  .shape = Shape::box,
                  .half_extents = {0.06, 0.08, 0.001},
                  .graspable = false,
                  .support = true,
                  .color = {220, 220, 160}},
       .center = {0.45, 0.22},
       .height = kLiberoTable},
  });
}

/// The LIBERO-Goal tasks, in the suite's order; every one starts with the drawers closed.
inline std::vector<TaskSpec> libero_goal() {
  // The plate is picked by its rim in this kinematic form (LIBERO pushes it).
  Object pushed_plate = plate();
  pushed_plate.graspable = true;
  pushed_plate.grip = 0.02;
  struct Entry {
    const char* instruction;
    std::vector<Goal> goals;
    Object plate_object = plate();
  };
  const std::vector<Entry> entries = {
      {.instruction = "open the middle drawer of the cabinet",
       .goals = {{.kind = Goal::Kind::drawer_open, .target = "middle drawer", .threshold = 0.10}}},
      {.instruction = "put the bowl on the stove",
       .goals = {{.kind = Goal::Kind::on, .source = "black bowl", .target = "flat stove"}}},
      {.instruction = "put the wine bottle on top of the cabinet",
       .goals = {{.kind = Goal::Kind::on, .source = "wine bottle", .target = "wooden cabinet"}}},
      {.instruction = "open the top drawer and put the bowl inside",
       .goals = {{.kind = Goal::Kind::drawer_open, .target = "top drawer", .threshold = 0.10},
                 {.kind = Goal::Kind::on, .source = "black bowl", .target = "top drawer region"}}},
      {.instruction = "put the bowl on top of the cabinet",
       .goals = {{.kind = Goal::Kind::on, .source = "black bowl", .target = "wooden cabinet"}}},
      {.instruction = "push the plate to the front of the stove",
       .goals = {{.kind = Goal::Kind::on, .source = "plate", .target = "stove front region"}},
       .plate_object = pushed_plate},
      {.instruction = "put the cream cheese in the bowl",
       .goals = {{.kind = Goal::Kind::on, .source = "cream cheese", .target = "black bowl"}}},
      {.instruction = "turn on the stove",
       .goals = {{.kind = Goal::Kind::switch_on, .source = "stove knob"}}},
      {.instruction = "put the bowl on the plate",
       .goals = {{.kind = Goal::Kind::on, .source = "black bowl", .target = "plate"}}},
      {.instruction = "put the wine bottle on the rack",
       .goals = {{.kind = Goal::Kind::on,
                  .source = "wine bottle",
                  .target = "wine rack",
                  .z_tolerance = 0.05}}},
  };
  std::vector<TaskSpec> tasks;
  for (const auto& entry : entries) {
    tasks.push_back({.name = "libero_goal_" + std::to_string(tasks.size()),
                     .suite = "libero_goal",
                     .robot = "franka_panda",
                     .max_steps = 300,
                     .table_height = kLiberoTable,
                     .variants = {{.instruction = entry.instruction,
                                   .objects = libero_goal_scene(entry.plate_object),
                                   .drawers = cabinet_drawers(),
                                   .goals = entry.goals}}});
  }
  return tasks;
}

}  // namespace lrft::sim::detail
