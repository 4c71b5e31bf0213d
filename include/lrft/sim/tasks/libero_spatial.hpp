#pragma once
/// \file
/// The LIBERO-Spatial suite of the task catalogue (lrft/sim/tasks.hpp): pick up the black bowl
/// from one of ten places of one scene and place it on the plate. Instructions are LIBERO's
/// Task.language, goals its BDDL (:goal ...) predicates in kinematic form (both kept in
/// data/libero/task_suites.json in the repository); workspace and episode limit follow LIBERO
/// (docs/sim.md); object sizes are simulator choices of typical size.
#include "lrft/sim/detail/task_builders.hpp"
#include "lrft/sim/scene.hpp"
#include "lrft/sim/task_spec.hpp"

#include <Eigen/Core>

#include <array>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::sim::detail {

/// The LIBERO-Spatial scene with the black bowl spawned as `bowl`. The bowl spawns first, unless
/// it starts on another object, which must then spawn before it.
inline std::vector<ObjectSpawn> libero_spatial_scene(ObjectSpawn bowl) {
  const bool bowl_first = bowl.on.empty();
  std::vector<ObjectSpawn> objects;
  objects.push_back(scattered(plate(), {.center = {0.55, 0.22}}));
  objects.push_back(scattered({.name = "ramekin",
                               .shape = Shape::cylinder,
                               .half_extents = {0.035, 0.035, 0.02},
                               .graspable = false,
                               .support = true,
                               .color = {200, 170, 130}},
                              {.center = {0.64, -0.08}}));
  objects.push_back(scattered({.name = "cookie box",
                               .shape = Shape::box,
                               .half_extents = {0.04, 0.06, 0.025},
                               .graspable = false,
                               .support = true,
                               .color = {200, 60, 60}},
                              {.center = {0.45, -0.14}}));
  objects.push_back(scattered({.name = "flat stove",
                               .shape = Shape::box,
                               .half_extents = {0.07, 0.07, 0.01},
                               .graspable = false,
                               .support = true,
                               .color = {90, 90, 90}},
                              {.center = {0.72, 0.10}, .noise = 0.0}));
  objects.push_back({.object = {.name = "wooden cabinet",
                                .shape = Shape::box,
                                .half_extents = {0.08, 0.10, 0.10},
                                .graspable = false,
                                .support = true,
                                .color = {150, 100, 50}},
                     .center = {0.66, -0.30},
                     .height = kLiberoTable});
  objects.push_back({.object = {.name = "top drawer",
                                .shape = Shape::box,
                                .half_extents = {0.06, 0.08, 0.005},
                                .graspable = false,
                                .support = true,
                                .color = {170, 120, 70}},
                     .center = {0.50, -0.30},
                     .height = kLiberoTable + 0.12});
  if (bowl_first)
    objects.insert(objects.begin(), std::move(bowl));
  else
    objects.push_back(std::move(bowl));
  return objects;
}

/// The LIBERO-Spatial tasks, in the suite's order.
inline std::vector<TaskSpec> libero_spatial() {
  // Where the bowl starts: on the table around `center`, or on the object `on`.
  struct Start {
    const char* where;  // As the instruction says it.
    Eigen::Vector2d center = Eigen::Vector2d::Zero();
    const char* on = "";
  };
  const std::array<Start, 10> starts = {{
      {.where = "between the plate and the ramekin", .center = {0.59, 0.07}},
      {.where = "next to the ramekin", .center = {0.53, 0.0}},
      {.where = "from table center", .center = {0.48, 0.05}},
      {.where = "on the cookie box", .on = "cookie box"},
      {.where = "in the top drawer of the wooden cabinet", .on = "top drawer"},
      {.where = "on the ramekin", .on = "ramekin"},
      {.where = "next to the cookie box", .center = {0.45, 0.01}},
      {.where = "on the stove", .on = "flat stove"},
      {.where = "next to the plate", .center = {0.41, 0.12}},
      {.where = "on the wooden cabinet", .on = "wooden cabinet"},
  }};
  std::vector<TaskSpec> tasks;
  for (const auto& start : starts) {
    const bool on_object = !std::string_view(start.on).empty();
    ObjectSpawn bowl = on_object ? scattered(black_bowl(), {.noise = 0.005, .on = start.on})
                                 : scattered(black_bowl(), {.center = start.center});
    tasks.push_back(
        {.name = "libero_spatial_" + std::to_string(tasks.size()),
         .suite = "libero_spatial",
         .robot = "franka_panda",
         .max_steps = 300,
         .table_height = kLiberoTable,
         .variants = {
             {.instruction = std::string("pick up the black bowl ") + start.where +
                             " and place it on the plate",
              .objects = libero_spatial_scene(std::move(bowl)),
              .goals = {{.kind = Goal::Kind::on, .source = "black bowl", .target = "plate"}}}}});
  }
  return tasks;
}

}  // namespace lrft::sim::detail
