#pragma once
/// \file
/// The LIBERO-10 (LIBERO-Long) suite of the task catalogue (lrft/sim/tasks.hpp): ten two-step
/// tasks over the grocery, kitchen, plate, caddy and microwave scenes. Instructions are LIBERO's
/// Task.language, goals its BDDL (:goal ...) predicates in kinematic form (both kept in
/// data/libero/task_suites.json in the repository); workspace and episode limit follow LIBERO
/// (docs/sim.md); object sizes are simulator choices of typical size.
#include "lrft/sim/detail/task_builders.hpp"
#include "lrft/sim/scene.hpp"
#include "lrft/sim/task_spec.hpp"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace lrft::sim::detail {

/// A moka pot named `name`.
inline Object moka_pot(std::string name) {
  return {.name = std::move(name),
          .shape = Shape::cylinder,
          .half_extents = {0.04, 0.04, 0.06},
          .grip = 0.05,
          .color = {160, 160, 170}};
}

/// A mug named `name`, coloured `color`.
inline Object mug(std::string name, std::array<std::uint8_t, 3> color) {
  return {.name = std::move(name),
          .shape = Shape::cylinder,
          .half_extents = {0.04, 0.04, 0.045},
          .grip = 0.05,
          .color = color};
}

/// The LIBERO-10 tasks, in the suite's order.
inline std::vector<TaskSpec> libero_10() {
  const std::array<std::uint8_t, 3> white = {245, 245, 245};
  const std::array<std::uint8_t, 3> yellow_and_white = {240, 220, 120};
  // The microwave's door is modelled as a drawer-like joint whose interior does not move.
  const Drawer microwave_door{.name = "microwave door",
                              .closed_handle = {0.50, -0.22, kLiberoTable + 0.10},
                              .axis = -Eigen::Vector3d::UnitX(),
                              .opening = 0.12,
                              .max_opening = 0.15,
                              .half_extents = {0.1, 0.12, 0.08},
                              .interior = "microwave interior",
                              .interior_moves = false};
  const std::vector<TaskVariant> variants = {
      {.instruction = "put both the alphabet soup and the tomato sauce in the basket",
       .objects = grocery_scene({.wanted = {"alphabet soup", "tomato sauce"}, .distractors = 3}),
       .goals = {in_basket("alphabet soup"), in_basket("tomato sauce")}},
      {.instruction = "put both the cream cheese box and the butter in the basket",
       .objects = grocery_scene({.wanted = {"cream cheese", "butter"}, .distractors = 3}),
       .goals = {in_basket("cream cheese"), in_basket("butter")}},
      {.instruction = "turn on the stove and put the moka pot on it",
       .objects = kitchen({scattered(moka_pot("moka pot"), {.center = {0.45, 0.0}})}),
       .drawers = cabinet_drawers(),
       .goals = {{.kind = Goal::Kind::switch_on, .source = "stove knob"},
                 {.kind = Goal::Kind::on, .source = "moka pot", .target = "flat stove"}}},
      {.instruction = "put the black bowl in the bottom drawer of the cabinet and close it",
       .objects = kitchen({scattered(black_bowl(), {.center = {0.45, 0.05}})}),
       .drawers = cabinet_drawers({.bottom = 0.14}),
       .goals = {{.kind = Goal::Kind::on, .source = "black bowl", .target = "bottom drawer region"},
                 {.kind = Goal::Kind::drawer_closed,
                  .target = "bottom drawer",
                  .threshold = 0.02}}},
      {.instruction = "put the white mug on the left plate and put the yellow and white mug on "
                      "the right plate",
       .objects = {scattered(plate("left plate"), {.center = {0.60, 0.18}}),
                   scattered(plate("right plate"), {.center = {0.60, -0.12}}),
                   scattered(mug("white mug", white), {.center = {0.44, 0.10}}),
                   scattered(mug("yellow and white mug", yellow_and_white),
                             {.center = {0.44, -0.08}})},
       .goals = {{.kind = Goal::Kind::on, .source = "white mug", .target = "left plate"},
                 {.kind = Goal::Kind::on,
                  .source = "yellow and white mug",
                  .target = "right plate"}}},
      {.instruction = "pick up the book and place it in the back compartment of the caddy",
       .objects = {{.object = {.name = "caddy back compartment",
                               .shape = Shape::box,
                               .half_extents = {0.04, 0.09, 0.05},
                               .graspable = false,
                               .support = true,
                               .support_depth = 0.04,
                               .color = {130, 90, 60}},
                    .center = {0.66, -0.05},
                    .height = kLiberoTable},
                   {.object = {.name = "caddy front compartment",
                               .shape = Shape::box,
                               .half_extents = {0.04, 0.09, 0.03},
                               .graspable = false,
                               .support = true,
                               .support_depth = 0.025,
                               .color = {150, 110, 80}},
                    .center = {0.58, -0.05},
                    .height = kLiberoTable},
                   scattered({.name = "book",
                              .shape = Shape::box,
                              .half_extents = {0.07, 0.015, 0.05},
                              .color = {30, 30, 90}},
                             {.center = {0.46, 0.15}})},
       .goals = {{.kind = Goal::Kind::on,
                  .source = "book",
                  .target = "caddy back compartment",
                  .z_tolerance = 0.05}}},
      {.instruction = "put the white mug on the plate and put the chocolate pudding to the right "
                      "of the plate",
       .objects = {scattered(plate(), {.center = {0.58, 0.05}}),
                   {.object = {.name = "plate right region",
                               .shape = Shape::box,
                               .half_extents = {0.05, 0.05, 0.001},
                               .graspable = false,
                               .support = true,
                               .color = {220, 220, 160}},
                    .center = {0.58, -0.14},
                    .height = kLiberoTable},
                   scattered(mug("white mug", white), {.center = {0.44, 0.18}}),
                   scattered(grocery(grocery_index("chocolate pudding")),
                             {.center = {0.44, -0.08}})},
       .goals = {{.kind = Goal::Kind::on, .source = "white mug", .target = "plate"},
                 {.kind = Goal::Kind::on,
                  .source = "chocolate pudding",
                  .target = "plate right region"}}},
      {.instruction = "put both the alphabet soup and the cream cheese box in the basket",
       .objects = grocery_scene({.wanted = {"alphabet soup", "cream cheese"}, .distractors = 3}),
       .goals = {in_basket("alphabet soup"), in_basket("cream cheese")}},
      {.instruction = "put both moka pots on the stove",
       .objects = kitchen({scattered(moka_pot("moka pot"), {.center = {0.45, 0.02}}),
                           scattered(moka_pot("second moka pot"), {.center = {0.45, -0.10}})}),
       .drawers = cabinet_drawers(),
       .goals = {{.kind = Goal::Kind::on, .source = "moka pot", .target = "flat stove"},
                 {.kind = Goal::Kind::on, .source = "second moka pot", .target = "flat stove"},
                 {.kind = Goal::Kind::switch_on, .source = "stove knob"}}},
      {.instruction = "put the yellow and white mug in the microwave and close it",
       .objects = {{.object = {.name = "microwave interior",
                               .shape = Shape::box,
                               .half_extents = {0.07, 0.08, 0.004},
                               .graspable = false,
                               .support = true,
                               .color = {60, 60, 60}},
                    .center = {0.62, -0.22},
                    .height = kLiberoTable + 0.04},
                   scattered(mug("yellow and white mug", yellow_and_white),
                             {.center = {0.45, 0.10}})},
       .drawers = {microwave_door},
       .goals = {{.kind = Goal::Kind::on,
                  .source = "yellow and white mug",
                  .target = "microwave interior"},
                 {.kind = Goal::Kind::drawer_closed,
                  .target = "microwave door",
                  .threshold = 0.02}}},
  };
  std::vector<TaskSpec> tasks;
  for (const auto& variant : variants) {
    tasks.push_back({.name = "libero_10_" + std::to_string(tasks.size()),
                     .suite = "libero_10",
                     .robot = "franka_panda",
                     .max_steps = 600,
                     .table_height = kLiberoTable,
                     .variants = {variant}});
  }
  return tasks;
}

}  // namespace lrft::sim::detail
