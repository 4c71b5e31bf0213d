#pragma once
/// \file
/// Builders shared by the suites of the task catalogue (lrft/sim/tasks.hpp): the LIBERO table
/// height and object placement, the objects several suites use (the black bowl, plates), LIBERO's
/// groceries and their basket scene, and the kitchen of LIBERO-Goal / LIBERO-10 (a cabinet with
/// three drawers, a flat stove with a knob). Workspaces follow LIBERO (docs/sim.md); object sizes
/// and colours are simulator choices of typical size.
#include "lrft/sim/scene.hpp"
#include "lrft/sim/task_spec.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::sim::detail {

/// Franka Panda / LIBERO: the table top lies 1.2 cm below the base (LIBERO's table_offset 0.90 m,
/// the MountedPanda base at 0.912 m); objects stand 0.4-0.7 m in front of it.
inline constexpr double kLiberoTable = 0.900 - 0.912;

/// Where a loose object of a LIBERO-style scene starts: uniformly in a square of half side
/// `noise` around `center`, with a yaw uniform within +-0.2 rad.
struct Scatter {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();  ///< xy, relative to `on` when that is set.
  double noise = 0.01;                               ///< Half side of the square, m.
  std::string on{};  ///< The object it starts on (empty: the table).
};

/// `object` spawned as `where` says.
inline ObjectSpawn scattered(Object object, Scatter where) {
  return {.object = std::move(object),
          .center = where.center,
          .half_range = {where.noise, where.noise},
          .yaw_range = 0.2,
          .on = std::move(where.on)};
}

/// LIBERO's black bowl: a support that is also grasped (by its rim).
inline Object black_bowl() {
  return {.name = "black bowl",
          .shape = Shape::cylinder,
          .half_extents = {0.055, 0.055, 0.025},
          .support = true,
          .grip = 0.05,
          .color = {30, 30, 30}};
}

/// A LIBERO plate: a flat support the gripper does not pick.
inline Object plate(std::string name = "plate",
                    std::array<std::uint8_t, 3> color = {235, 235, 235}) {
  return {.name = std::move(name),
          .shape = Shape::cylinder,
          .half_extents = {0.085, 0.085, 0.008},
          .graspable = false,
          .support = true,
          .color = color};
}

/// LIBERO-Object's ten groceries, in the suite's task order.
inline const std::array<Object, 10>& groceries() {
  static const std::array<Object, 10> items = {{
      {.name = "alphabet soup",
       .shape = Shape::cylinder,
       .half_extents = {0.033, 0.033, 0.05},
       .color = {200, 40, 40}},
      {.name = "cream cheese",
       .shape = Shape::box,
       .half_extents = {0.035, 0.025, 0.015},
       .color = {230, 230, 250}},
      {.name = "salad dressing",
       .shape = Shape::cylinder,
       .half_extents = {0.028, 0.028, 0.075},
       .color = {240, 200, 120}},
      {.name = "bbq sauce",
       .shape = Shape::cylinder,
       .half_extents = {0.028, 0.028, 0.075},
       .color = {120, 50, 20}},
      {.name = "ketchup",
       .shape = Shape::cylinder,
       .half_extents = {0.028, 0.028, 0.075},
       .color = {220, 20, 20}},
      {.name = "tomato sauce",
       .shape = Shape::cylinder,
       .half_extents = {0.033, 0.033, 0.05},
       .color = {200, 60, 30}},
      {.name = "butter",
       .shape = Shape::box,
       .half_extents = {0.04, 0.02, 0.015},
       .color = {250, 230, 120}},
      {.name = "milk",
       .shape = Shape::box,
       .half_extents = {0.03, 0.03, 0.07},
       .color = {250, 250, 250}},
      {.name = "chocolate pudding",
       .shape = Shape::box,
       .half_extents = {0.035, 0.025, 0.015},
       .color = {100, 60, 30}},
      {.name = "orange juice",
       .shape = Shape::box,
       .half_extents = {0.03, 0.03, 0.07},
       .color = {250, 160, 30}},
  }};
  return items;
}

/// The grocery at `index` of groceries().
inline Object grocery(std::size_t index) {
  return groceries()[index];
}

/// The index of the grocery named `name` in groceries() (0 when there is none).
inline std::size_t grocery_index(std::string_view name) {
  for (std::size_t i = 0; i < groceries().size(); ++i) {
    if (groceries()[i].name == name) return i;
  }
  return 0;
}

/// The basket of LIBERO-Object and LIBERO-10: a container with its floor 4 cm below the rim.
inline Object basket() {
  return {.name = "basket",
          .shape = Shape::box,
          .half_extents = {0.09, 0.09, 0.045},
          .graspable = false,
          .support = true,
          .support_depth = 0.04,
          .color = {190, 150, 90}};
}

/// The goal that `source` rests in the basket(), within 5 cm of its floor.
inline Goal in_basket(std::string source) {
  return {
      .kind = Goal::Kind::on, .source = std::move(source), .target = "basket", .z_tolerance = 0.05};
}

/// What a grocery scene holds besides the basket.
struct GroceryScene {
  std::vector<std::string_view> wanted{};  ///< The groceries the instruction names.
  std::size_t distractors = 0;             ///< How many other groceries join them.
};

/// The basket, then the wanted groceries and the distractors (every third grocery after the
/// first wanted one, skipping those already chosen), spawned over the table's right half.
inline std::vector<ObjectSpawn> grocery_scene(const GroceryScene& scene) {
  std::vector<ObjectSpawn> objects;
  objects.push_back(scattered(basket(), {.center = {0.55, 0.20}, .noise = 0.02}));
  std::vector<std::size_t> chosen;
  for (const auto name : scene.wanted) chosen.push_back(grocery_index(name));
  for (std::size_t k = 1; chosen.size() < scene.wanted.size() + scene.distractors; ++k) {
    const std::size_t candidate = (chosen.front() + 3 * k) % groceries().size();
    if (std::find(chosen.begin(), chosen.end(), candidate) == chosen.end())
      chosen.push_back(candidate);
  }
  for (const auto i : chosen) {
    objects.push_back({.object = grocery(i),
                       .center = {0.54, -0.10},
                       .half_range = {0.10, 0.14},
                       .yaw_range = 0.3});
  }
  return objects;
}

/// How far each drawer of the kitchen cabinet starts open, m (all closed by default).
struct CabinetOpenings {
  double top = 0;     ///< The top drawer.
  double middle = 0;  ///< The middle drawer.
  double bottom = 0;  ///< The bottom drawer.
};

/// The three drawers of the kitchen cabinet ("top drawer", "middle drawer", "bottom drawer"),
/// each with the support region of kitchen() inside that slides with it.
inline std::vector<Drawer> cabinet_drawers(CabinetOpenings openings = {}) {
  struct Level {
    const char* name;
    double handle_height;  // Above the table, m.
    double opening;
  };
  const std::array<Level, 3> levels = {{
      {.name = "top", .handle_height = 0.17, .opening = openings.top},
      {.name = "middle", .handle_height = 0.11, .opening = openings.middle},
      {.name = "bottom", .handle_height = 0.05, .opening = openings.bottom},
  }};
  std::vector<Drawer> drawers;
  for (const auto& level : levels) {
    drawers.push_back({.name = std::string(level.name) + " drawer",
                       .closed_handle = {0.52, -0.28, kLiberoTable + level.handle_height},
                       .axis = -Eigen::Vector3d::UnitX(),
                       .opening = level.opening,
                       .max_opening = 0.16,
                       .half_extents = {0.09, 0.11, 0.025},
                       .interior = std::string(level.name) + " drawer region"});
  }
  return drawers;
}

/// The kitchen of LIBERO-Goal / LIBERO-10: `movable` first, then the fixed furniture: the
/// wooden cabinet, the support regions inside its drawers (cabinet_drawers()), the flat stove
/// and its knob.
inline std::vector<ObjectSpawn> kitchen(std::vector<ObjectSpawn> movable) {
  std::vector<ObjectSpawn> objects = std::move(movable);
  objects.push_back({.object = {.name = "wooden cabinet",
                                .shape = Shape::box,
                                .half_extents = {0.09, 0.11, 0.10},
                                .graspable = false,
                                .support = true,
                                .color = {150, 100, 50}},
                     .center = {0.62, -0.28},
                     .height = kLiberoTable});
  struct Region {
    const char* level;
    double floor_height;  // Above the table, m.
  };
  const std::array<Region, 3> regions = {{
      {.level = "top", .floor_height = 0.14},
      {.level = "middle", .floor_height = 0.08},
      {.level = "bottom", .floor_height = 0.02},
  }};
  for (const auto& region : regions) {
    objects.push_back({.object = {.name = std::string(region.level) + " drawer region",
                                  .shape = Shape::box,
                                  .half_extents = {0.06, 0.08, 0.004},
                                  .graspable = false,
                                  .support = true,
                                  .color = {170, 120, 70}},
                       .center = {0.62, -0.28},
                       .height = kLiberoTable + region.floor_height});
  }
  objects.push_back({.object = {.name = "flat stove",
                                .shape = Shape::box,
                                .half_extents = {0.10, 0.10, 0.01},
                                .graspable = false,
                                .support = true,
                                .color = {90, 90, 90}},
                     .center = {0.62, 0.22},
                     .height = kLiberoTable});
  objects.push_back({.object = {.name = "stove knob",
                                .shape = Shape::cylinder,
                                .half_extents = {0.015, 0.015, 0.015},
                                .graspable = false,
                                .support = false,
                                .color = {200, 40, 40}},
                     .center = {0.48, 0.30},
                     .height = kLiberoTable});
  return objects;
}

}  // namespace lrft::sim::detail
