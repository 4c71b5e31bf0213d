#pragma once
/// \file
/// The SimplerEnv WidowX (BridgeData V2) suite of the task catalogue (lrft/sim/tasks.hpp): put
/// the carrot on the plate, stack the green block on the yellow block, put the spoon on the
/// towel, put the eggplant into the yellow basket. Workspace, episode limits and success rules
/// follow SimplerEnv and bridge_data_robot (docs/sim.md); object sizes are simulator choices of
/// typical size.
#include "lrft/sim/scene.hpp"
#include "lrft/sim/task_spec.hpp"

#include <Eigen/Core>

#include <vector>

namespace lrft::sim::detail {

/// The WidowX tasks. The table top lies at the base's height (SimplerEnv places the base at
/// 0.87 m, the table's height); objects lie 0.21-0.41 m forward, -0.07..+0.13 m lateral.
inline std::vector<TaskSpec> widowx_tasks() {
  // Centre of the objects' grid on the table, base frame xy.
  const Eigen::Vector2d grid(0.31, 0.03);
  return {
      {.name = "widowx_carrot_on_plate",
       .suite = "simpler_widowx",
       .robot = "widowx250",
       .max_steps = 60,
       .table_height = 0.0,
       .variants = {{.instruction = "put carrot on plate",
                     .objects = {{.object = {.name = "plate",
                                             .shape = Shape::cylinder,
                                             .half_extents = {0.07, 0.07, 0.008},
                                             .graspable = false,
                                             .support = true,
                                             .color = {230, 230, 230}},
                                  .center = grid + Eigen::Vector2d(0.0, 0.07),
                                  .half_range = {0.05, 0.02}},
                                 {.object = {.name = "carrot",
                                             .shape = Shape::box,
                                             .half_extents = {0.045, 0.012, 0.012},
                                             .color = {240, 120, 20}},
                                  .center = grid + Eigen::Vector2d(0.0, -0.08),
                                  .half_range = {0.05, 0.02},
                                  .yaw_range = 0.6}},
                     .goals = {{.kind = Goal::Kind::on, .source = "carrot", .target = "plate"}}}}},
      {.name = "widowx_stack_cube",
       .suite = "simpler_widowx",
       .robot = "widowx250",
       .max_steps = 60,
       .table_height = 0.0,
       .variants = {{.instruction = "stack the green block on the yellow block",
                     .objects = {{.object = {.name = "yellow block",
                                             .shape = Shape::box,
                                             .half_extents = {0.015, 0.015, 0.015},
                                             .graspable = false,
                                             .color = {230, 210, 40}},
                                  .center = grid + Eigen::Vector2d(0.0, 0.05),
                                  .half_range = {0.05, 0.03}},
                                 {.object = {.name = "green block",
                                             .shape = Shape::box,
                                             .half_extents = {0.015, 0.015, 0.015},
                                             .color = {40, 170, 60}},
                                  .center = grid + Eigen::Vector2d(0.0, -0.06),
                                  .half_range = {0.05, 0.03},
                                  .yaw_range = 0.4}},
                     .goals = {{.kind = Goal::Kind::on,
                                .source = "green block",
                                .target = "yellow block"}}}}},
      {.name = "widowx_spoon_on_towel",
       .suite = "simpler_widowx",
       .robot = "widowx250",
       .max_steps = 60,
       .table_height = 0.0,
       .variants = {{.instruction = "put the spoon on the towel",
                     .objects = {{.object = {.name = "towel",
                                             .shape = Shape::box,
                                             .half_extents = {0.06, 0.06, 0.002},
                                             .graspable = false,
                                             .support = true,
                                             .color = {90, 120, 200}},
                                  .center = grid + Eigen::Vector2d(0.0, 0.07),
                                  .half_range = {0.05, 0.02}},
                                 {.object = {.name = "spoon",
                                             .shape = Shape::box,
                                             .half_extents = {0.05, 0.01, 0.008},
                                             .color = {180, 180, 190}},
                                  .center = grid + Eigen::Vector2d(0.0, -0.08),
                                  .half_range = {0.05, 0.02},
                                  .yaw_range = 0.6}},
                     .goals = {{.kind = Goal::Kind::on, .source = "spoon", .target = "towel"}}}}},
      {.name = "widowx_put_eggplant_in_basket",
       .suite = "simpler_widowx",
       .robot = "widowx250",
       .max_steps = 120,
       .table_height = 0.0,
       .variants = {{.instruction = "put eggplant into yellow basket",
                     .objects = {{.object = {.name = "yellow basket",
                                             .shape = Shape::box,
                                             .half_extents = {0.09, 0.07, 0.04},
                                             .graspable = false,
                                             .support = true,
                                             .support_depth = 0.035,
                                             .color = {230, 200, 60}},
                                  .center = {0.25, 0.04},
                                  .half_range = {0.02, 0.02}},
                                 {.object = {.name = "eggplant",
                                             .shape = Shape::box,
                                             .half_extents = {0.055, 0.017, 0.017},
                                             .color = {110, 40, 140}},
                                  .center = {0.24, -0.13},
                                  .half_range = {0.03, 0.02},
                                  .yaw_range = 0.5}},
                     .goals = {{.kind = Goal::Kind::on,
                                .source = "eggplant",
                                .target = "yellow basket",
                                .z_tolerance = 0.06}}}}},
  };
}

}  // namespace lrft::sim::detail
