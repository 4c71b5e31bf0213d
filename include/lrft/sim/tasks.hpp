#pragma once
/// \file
/// The built-in task catalogue, mirroring the paper's suites in kinematic form:
/// SimplerEnv WidowX (BridgeData V2) and Google Robot (Fractal) tasks; LIBERO-Spatial, -Object,
/// -Goal and -10 (instructions and goals from LIBERO's task suites, data/libero/task_suites.json
/// in the repository); the four real-world Franka tasks. Workspaces, episode limits and success
/// rules follow SimplerEnv, bridge_data_robot and LIBERO (docs/sim.md); object sizes are
/// simulator choices of typical size.
#include "lrft/core/result.hpp"
#include "lrft/sim/task.hpp"

#include <algorithm>
#include <array>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::sim {

namespace detail {
inline Object make_object(std::string name, Shape shape, Eigen::Vector3d half,
                          std::array<std::uint8_t, 3> color, bool graspable = true,
                          bool support = false, double depth = 0) {
  Object o;
  o.name = std::move(name);
  o.shape = shape;
  o.half_extents = half;
  o.color = color;
  o.graspable = graspable;
  o.support = support;
  o.support_depth = depth;
  return o;
}
inline ObjectSpawn spawn(Object object, Eigen::Vector2d center, Eigen::Vector2d half_range,
                         double yaw = 0, double yaw_range = 0, std::string on = "") {
  ObjectSpawn s;
  s.object = std::move(object);
  s.center = center;
  s.half_range = half_range;
  s.yaw = yaw;
  s.yaw_range = yaw_range;
  s.on = std::move(on);
  return s;
}
inline Goal on_goal(std::string source, std::string target, double z_tolerance = 0.02) {
  Goal g;
  g.kind = Goal::Kind::on;
  g.source = std::move(source);
  g.target = std::move(target);
  g.z_tolerance = z_tolerance;
  return g;
}
inline TaskVariant variant(std::string instruction, std::vector<ObjectSpawn> objects,
                           std::vector<Goal> goals, std::vector<Drawer> drawers = {}) {
  return {std::move(instruction), std::move(objects), std::move(drawers), std::move(goals)};
}

// WidowX / SimplerEnv Bridge: table top at the base height (SimplerEnv places the base at 0.87 m,
// the table's height), objects 0.21-0.41 m forward, -0.07..+0.13 m lateral.
inline std::vector<TaskSpec> widowx_tasks() {
  const Eigen::Vector2d grid(0.31, 0.03);
  std::vector<TaskSpec> tasks;
  auto task = [&](std::string name, int steps, TaskVariant v) {
    tasks.push_back({std::move(name), "simpler_widowx", "widowx250", steps, 0.0, {std::move(v)}});
  };
  task("widowx_carrot_on_plate", 60,
       variant("put carrot on plate",
               {spawn(make_object("plate", Shape::cylinder, {0.07, 0.07, 0.008}, {230, 230, 230},
                                  false, true),
                      grid + Eigen::Vector2d(0.0, 0.07), {0.05, 0.02}),
                spawn(make_object("carrot", Shape::box, {0.045, 0.012, 0.012}, {240, 120, 20}),
                      grid + Eigen::Vector2d(0.0, -0.08), {0.05, 0.02}, 0.0, 0.6)},
               {on_goal("carrot", "plate")}));
  task("widowx_stack_cube", 60,
       variant("stack the green block on the yellow block",
               {spawn(make_object("yellow block", Shape::box, {0.015, 0.015, 0.015}, {230, 210, 40},
                                  false),
                      grid + Eigen::Vector2d(0.0, 0.05), {0.05, 0.03}),
                spawn(make_object("green block", Shape::box, {0.015, 0.015, 0.015}, {40, 170, 60}),
                      grid + Eigen::Vector2d(0.0, -0.06), {0.05, 0.03}, 0.0, 0.4)},
               {on_goal("green block", "yellow block")}));
  task(
      "widowx_spoon_on_towel", 60,
      variant(
          "put the spoon on the towel",
          {spawn(make_object("towel", Shape::box, {0.06, 0.06, 0.002}, {90, 120, 200}, false, true),
                 grid + Eigen::Vector2d(0.0, 0.07), {0.05, 0.02}),
           spawn(make_object("spoon", Shape::box, {0.05, 0.01, 0.008}, {180, 180, 190}),
                 grid + Eigen::Vector2d(0.0, -0.08), {0.05, 0.02}, 0.0, 0.6)},
          {on_goal("spoon", "towel")}));
  task("widowx_put_eggplant_in_basket", 120,
       variant("put eggplant into yellow basket",
               {spawn(make_object("yellow basket", Shape::box, {0.09, 0.07, 0.04}, {230, 200, 60},
                                  false, true, 0.035),
                      {0.25, 0.04}, {0.02, 0.02}),
                spawn(make_object("eggplant", Shape::box, {0.055, 0.017, 0.017}, {110, 40, 140}),
                      {0.24, -0.13}, {0.03, 0.02}, 0.0, 0.5)},
               {on_goal("eggplant", "yellow basket", 0.06)}));
  return tasks;
}

// Google Robot / SimplerEnv: table top 0.79 m above link_base; pick-coke-can region 0.47-0.70 m
// forward, +-0.22 m lateral; move-near objects on a triangle at 0.48 / 0.68 m forward; the
// cabinet of the drawer tasks 0.6 m in front (SimplerEnv's scenes, in the base frame).
inline std::vector<TaskSpec> google_tasks() {
  const double table = 0.87 - 0.07905;
  std::vector<TaskSpec> tasks;
  const std::array<std::uint8_t, 3> red{200, 30, 30};
  auto can = [&](std::string name, std::string instruction, Shape shape, Eigen::Vector3d half,
                 double yaw) {
    tasks.push_back({std::move(name),
                     "simpler_google",
                     "google_robot",
                     80,
                     table,
                     {variant(std::move(instruction),
                              {spawn(make_object("coke can", shape, half, red), {0.585, 0.0},
                                     {0.10, 0.20}, yaw, 0.2)},
                              {Goal{Goal::Kind::lift, "coke can", "", 0, 0}})}});
  };
  can("google_robot_pick_horizontal_coke_can", "pick coke can", Shape::box, {0.061, 0.033, 0.033},
      1.5708);
  can("google_robot_pick_vertical_coke_can", "pick coke can", Shape::box, {0.061, 0.033, 0.033},
      0.0);
  can("google_robot_pick_standing_coke_can", "pick coke can", Shape::cylinder,
      {0.033, 0.033, 0.061}, 0.0);

  // Move near: three objects on a triangle (two layouts), every ordered (source, target) pair.
  struct Thing {
    const char* name;
    Shape shape;
    Eigen::Vector3d half;
    std::array<std::uint8_t, 3> color;
  };
  const std::vector<std::vector<Thing>> triplets = {
      {{"blue plastic bottle", Shape::box, {0.1, 0.03, 0.03}, {40, 90, 220}},  // lying on its side
       {"pepsi can", Shape::cylinder, {0.033, 0.033, 0.061}, {20, 40, 160}},
       {"orange", Shape::sphere, {0.035, 0.035, 0.035}, {250, 140, 0}}},
      {{"7up can", Shape::cylinder, {0.033, 0.033, 0.061}, {40, 180, 60}},
       {"apple", Shape::sphere, {0.035, 0.035, 0.035}, {220, 30, 40}},
       {"sponge", Shape::box, {0.045, 0.03, 0.02}, {240, 220, 60}}},
      {{"redbull can", Shape::cylinder, {0.027, 0.027, 0.065}, {30, 60, 150}},
       {"rxbar blueberry", Shape::box, {0.06, 0.02, 0.012}, {60, 60, 200}},
       {"green rice chip bag", Shape::box, {0.05, 0.035, 0.015}, {40, 160, 80}}}};
  const std::array<std::array<Eigen::Vector2d, 3>, 2> layouts = {
      {{Eigen::Vector2d(0.48, 0.17), Eigen::Vector2d(0.68, 0.02), Eigen::Vector2d(0.48, -0.13)},
       {Eigen::Vector2d(0.68, 0.17), Eigen::Vector2d(0.48, 0.02), Eigen::Vector2d(0.68, -0.13)}}};
  TaskSpec near{"google_robot_move_near", "simpler_google", "google_robot", 80, table, {}};
  for (const auto& triplet : triplets) {
    for (const auto& layout : layouts) {
      for (std::size_t s = 0; s < 3; ++s) {
        for (std::size_t t = 0; t < 3; ++t) {
          if (s == t) continue;
          std::vector<ObjectSpawn> objects;
          for (std::size_t i = 0; i < 3; ++i) {
            objects.push_back(spawn(
                make_object(triplet[i].name, triplet[i].shape, triplet[i].half, triplet[i].color),
                layout[i], {0.01, 0.01}, 0.0, 0.3));
          }
          near.variants.push_back(
              variant(std::string("move ") + triplet[s].name + " near " + triplet[t].name,
                      std::move(objects),
                      {Goal{Goal::Kind::near, triplet[s].name, triplet[t].name, 0, 0}}));
        }
      }
    }
  }
  tasks.push_back(std::move(near));

  // Drawers: a cabinet in front of the robot, handles facing it; SimplerEnv's success rules:
  // open >= 0.15 m; close tasks start at 0.2 m and need <= 0.05 m (113 steps).
  const std::array<std::pair<const char*, double>, 3> levels = {
      {{"top", 0.94}, {"middle", 0.78}, {"bottom", 0.62}}};
  for (const bool open : {true, false}) {
    for (const auto& [level, z] : levels) {
      std::vector<Drawer> drawers;
      for (const auto& [other, other_z] : levels) {
        Drawer d;
        d.name = other;
        d.closed_handle = Eigen::Vector3d(0.62, -0.2, other_z);
        d.axis = -Eigen::Vector3d::UnitX();
        d.opening = open ? 0.0 : (std::string_view(other) == level ? 0.2 : 0.0);
        d.max_opening = 0.3;
        d.half_extents = {0.2, 0.18, 0.08};
        drawers.push_back(d);
      }
      Goal g;
      g.kind = open ? Goal::Kind::drawer_open : Goal::Kind::drawer_closed;
      g.target = level;
      g.threshold = open ? 0.15 : 0.05;
      const std::string verb = open ? "open" : "close";
      tasks.push_back({"google_robot_" + verb + "_" + level + "_drawer",
                       "simpler_google",
                       "google_robot",
                       113,
                       table,
                       {variant(verb + " " + level + " drawer", {}, {g}, drawers)}});
    }
  }
  return tasks;
}

// Franka Panda / LIBERO: table top 1.2 cm below the base (LIBERO's table_offset 0.90 m, the
// MountedPanda base at 0.912 m), objects 0.4-0.7 m in front. Instructions: LIBERO's
// Task.language; goals: its BDDL (:goal ...) predicates, in kinematic form
// (data/libero/task_suites.json holds both).
inline constexpr double kLiberoTable = 0.900 - 0.912;

inline ObjectSpawn at(Object object, double x, double y, double noise = 0.01, std::string on = "") {
  return spawn(std::move(object), {x, y}, {noise, noise}, 0.0, 0.2, std::move(on));
}
inline ObjectSpawn fixed_at(Object object, double x, double y, double height) {
  ObjectSpawn s = spawn(std::move(object), {x, y}, {0.0, 0.0});
  s.height = height;
  return s;
}
inline Object with_grip(Object o, double grip) {
  o.grip = grip;
  return o;
}
inline TaskSpec franka_task(std::string name, std::string suite, int steps, TaskVariant v) {
  return {std::move(name), std::move(suite), "franka_panda", steps, kLiberoTable, {std::move(v)}};
}

inline Object black_bowl() {
  return with_grip(
      make_object("black bowl", Shape::cylinder, {0.055, 0.055, 0.025}, {30, 30, 30}, true, true),
      0.05);
}
inline Object plate(std::string name = "plate",
                    std::array<std::uint8_t, 3> color = {235, 235, 235}) {
  return make_object(std::move(name), Shape::cylinder, {0.085, 0.085, 0.008}, color, false, true);
}

inline std::vector<TaskSpec> libero_spatial() {
  // Nominal layout of the LIBERO-Spatial scene; the bowl's start differs per task.
  const auto scene_objects = [](ObjectSpawn bowl, bool bowl_first) {
    std::vector<ObjectSpawn> objects;
    objects.push_back(at(plate(), 0.55, 0.22));
    objects.push_back(at(
        make_object("ramekin", Shape::cylinder, {0.035, 0.035, 0.02}, {200, 170, 130}, false, true),
        0.64, -0.08));
    objects.push_back(
        at(make_object("cookie box", Shape::box, {0.04, 0.06, 0.025}, {200, 60, 60}, false, true),
           0.45, -0.14));
    objects.push_back(
        at(make_object("flat stove", Shape::box, {0.07, 0.07, 0.01}, {90, 90, 90}, false, true),
           0.72, 0.10, 0.0));
    objects.push_back(fixed_at(
        make_object("wooden cabinet", Shape::box, {0.08, 0.10, 0.10}, {150, 100, 50}, false, true),
        0.66, -0.30, kLiberoTable));
    objects.push_back(fixed_at(
        make_object("top drawer", Shape::box, {0.06, 0.08, 0.005}, {170, 120, 70}, false, true),
        0.50, -0.30, kLiberoTable + 0.12));
    if (bowl_first)
      objects.insert(objects.begin(), bowl);
    else
      objects.push_back(bowl);
    return objects;
  };
  struct Start {
    const char* where;
    double x, y;
    const char* on;
  };
  const std::array<Start, 10> starts = {
      {{"between the plate and the ramekin", 0.59, 0.07, ""},
       {"next to the ramekin", 0.53, 0.0, ""},
       {"from table center", 0.48, 0.05, ""},
       {"on the cookie box", 0.0, 0.0, "cookie box"},
       {"in the top drawer of the wooden cabinet", 0.0, 0.0, "top drawer"},
       {"on the ramekin", 0.0, 0.0, "ramekin"},
       {"next to the cookie box", 0.45, 0.01, ""},
       {"on the stove", 0.0, 0.0, "flat stove"},
       {"next to the plate", 0.41, 0.12, ""},
       {"on the wooden cabinet", 0.0, 0.0, "wooden cabinet"}}};
  std::vector<TaskSpec> tasks;
  int index = 0;
  for (const auto& start : starts) {
    const bool on = std::string_view(start.on).size() > 0;
    ObjectSpawn bowl =
        on ? at(black_bowl(), 0.0, 0.0, 0.005, start.on) : at(black_bowl(), start.x, start.y);
    const std::string instruction =
        std::string("pick up the black bowl ") + start.where + " and place it on the plate";
    tasks.push_back(franka_task(
        "libero_spatial_" + std::to_string(index++), "libero_spatial", 300,
        variant(instruction, scene_objects(bowl, !on), {on_goal("black bowl", "plate")})));
  }
  return tasks;
}

struct Grocery {
  const char* name;
  Shape shape;
  Eigen::Vector3d half;
  std::array<std::uint8_t, 3> color;
};
inline const std::array<Grocery, 10>& groceries() {
  static const std::array<Grocery, 10> items = {{
      {"alphabet soup", Shape::cylinder, {0.033, 0.033, 0.05}, {200, 40, 40}},
      {"cream cheese", Shape::box, {0.035, 0.025, 0.015}, {230, 230, 250}},
      {"salad dressing", Shape::cylinder, {0.028, 0.028, 0.075}, {240, 200, 120}},
      {"bbq sauce", Shape::cylinder, {0.028, 0.028, 0.075}, {120, 50, 20}},
      {"ketchup", Shape::cylinder, {0.028, 0.028, 0.075}, {220, 20, 20}},
      {"tomato sauce", Shape::cylinder, {0.033, 0.033, 0.05}, {200, 60, 30}},
      {"butter", Shape::box, {0.04, 0.02, 0.015}, {250, 230, 120}},
      {"milk", Shape::box, {0.03, 0.03, 0.07}, {250, 250, 250}},
      {"chocolate pudding", Shape::box, {0.035, 0.025, 0.015}, {100, 60, 30}},
      {"orange juice", Shape::box, {0.03, 0.03, 0.07}, {250, 160, 30}},
  }};
  return items;
}
inline Object grocery(std::size_t i) {
  const auto& g = groceries()[i];
  return make_object(g.name, g.shape, g.half, g.color);
}
inline Object basket() {
  return make_object("basket", Shape::box, {0.09, 0.09, 0.045}, {190, 150, 90}, false, true, 0.04);
}
inline std::size_t grocery_index(std::string_view name) {
  for (std::size_t i = 0; i < groceries().size(); ++i) {
    if (groceries()[i].name == name) return i;
  }
  return 0;
}
// The basket, the named groceries and distractors, spawned over the table's right half.
inline std::vector<ObjectSpawn> grocery_scene(const std::vector<std::string_view>& wanted,
                                              std::size_t distractors) {
  std::vector<ObjectSpawn> objects;
  objects.push_back(at(basket(), 0.55, 0.20, 0.02));
  std::vector<std::size_t> chosen;
  for (const auto name : wanted) chosen.push_back(grocery_index(name));
  for (std::size_t k = 1; chosen.size() < wanted.size() + distractors; ++k) {
    const std::size_t candidate = (chosen.front() + 3 * k) % groceries().size();
    if (std::find(chosen.begin(), chosen.end(), candidate) == chosen.end())
      chosen.push_back(candidate);
  }
  for (const auto i : chosen)
    objects.push_back(spawn(grocery(i), {0.54, -0.10}, {0.10, 0.14}, 0.0, 0.3));
  return objects;
}

inline std::vector<TaskSpec> libero_object() {
  std::vector<TaskSpec> tasks;
  for (std::size_t i = 0; i < groceries().size(); ++i) {
    const std::string name = groceries()[i].name;
    tasks.push_back(
        franka_task("libero_object_" + std::to_string(i), "libero_object", 300,
                    variant("pick up the " + name + " and place it in the basket",
                            grocery_scene({name}, 4), {on_goal(name, "basket", 0.05)})));
  }
  return tasks;
}

// The kitchen of LIBERO-Goal / LIBERO-10: a cabinet with three drawers (interiors slide with
// them), a flat stove with a knob, a wine rack.
inline std::vector<Drawer> cabinet_drawers(double top_opening, double middle_opening,
                                           double bottom_opening) {
  std::vector<Drawer> drawers;
  const std::array<std::pair<const char*, double>, 3> levels = {
      {{"top", 0.17}, {"middle", 0.11}, {"bottom", 0.05}}};
  const std::array<double, 3> openings = {top_opening, middle_opening, bottom_opening};
  for (std::size_t i = 0; i < 3; ++i) {
    Drawer d;
    d.name = std::string(levels[i].first) + " drawer";
    d.closed_handle = Eigen::Vector3d(0.52, -0.28, kLiberoTable + levels[i].second);
    d.axis = -Eigen::Vector3d::UnitX();
    d.opening = openings[i];
    d.max_opening = 0.16;
    d.half_extents = {0.09, 0.11, 0.025};
    d.interior = std::string(levels[i].first) + " drawer region";
    drawers.push_back(d);
  }
  return drawers;
}
inline std::vector<ObjectSpawn> kitchen(std::vector<ObjectSpawn> movable) {
  std::vector<ObjectSpawn> objects = std::move(movable);
  objects.push_back(fixed_at(
      make_object("wooden cabinet", Shape::box, {0.09, 0.11, 0.10}, {150, 100, 50}, false, true),
      0.62, -0.28, kLiberoTable));
  const std::array<std::pair<const char*, double>, 3> levels = {
      {{"top", 0.14}, {"middle", 0.08}, {"bottom", 0.02}}};
  for (const auto& [level, z] : levels) {
    objects.push_back(fixed_at(make_object(std::string(level) + " drawer region", Shape::box,
                                           {0.06, 0.08, 0.004}, {170, 120, 70}, false, true),
                               0.62, -0.28, kLiberoTable + z));
  }
  objects.push_back(
      fixed_at(make_object("flat stove", Shape::box, {0.10, 0.10, 0.01}, {90, 90, 90}, false, true),
               0.62, 0.22, kLiberoTable));
  objects.push_back(fixed_at(make_object("stove knob", Shape::cylinder, {0.015, 0.015, 0.015},
                                         {200, 40, 40}, false, false),
                             0.48, 0.30, kLiberoTable));
  return objects;
}
inline Goal goal_of(Goal::Kind kind, std::string source, std::string target, double threshold = 0) {
  Goal g;
  g.kind = kind;
  g.source = std::move(source);
  g.target = std::move(target);
  g.threshold = threshold;
  return g;
}

inline std::vector<TaskSpec> libero_goal() {
  const auto bowl = [] { return at(black_bowl(), 0.42, -0.04); };
  const auto plate_at = [] { return at(plate(), 0.55, 0.05); };
  const auto wine = [] {
    return at(
        with_grip(make_object("wine bottle", Shape::cylinder, {0.035, 0.035, 0.10}, {60, 20, 30}),
                  0.05),
        0.47, -0.16);
  };
  const auto cheese = [] { return at(grocery(grocery_index("cream cheese")), 0.42, 0.14); };
  const auto rack = [] {
    return fixed_at(
        make_object("wine rack", Shape::box, {0.05, 0.08, 0.06}, {120, 80, 40}, false, true, 0.03),
        0.68, 0.0, kLiberoTable);
  };
  const auto front = [] {
    return fixed_at(make_object("stove front region", Shape::box, {0.06, 0.08, 0.001},
                                {220, 220, 160}, false, true),
                    0.45, 0.22, kLiberoTable);
  };
  const auto scene = [&] {
    return kitchen({bowl(), plate_at(), wine(), cheese(), rack(), front()});
  };
  const auto closed = [] { return cabinet_drawers(0, 0, 0); };
  std::vector<TaskSpec> tasks;
  auto add = [&](const char* instruction, std::vector<Goal> goals) {
    tasks.push_back(franka_task("libero_goal_" + std::to_string(tasks.size()), "libero_goal", 300,
                                variant(instruction, scene(), std::move(goals), closed())));
  };
  add("open the middle drawer of the cabinet",
      {goal_of(Goal::Kind::drawer_open, "", "middle drawer", 0.10)});
  add("put the bowl on the stove", {on_goal("black bowl", "flat stove")});
  add("put the wine bottle on top of the cabinet", {on_goal("wine bottle", "wooden cabinet")});
  add("open the top drawer and put the bowl inside",
      {goal_of(Goal::Kind::drawer_open, "", "top drawer", 0.10),
       on_goal("black bowl", "top drawer region")});
  add("put the bowl on top of the cabinet", {on_goal("black bowl", "wooden cabinet")});
  add("push the plate to the front of the stove", {on_goal("plate", "stove front region")});
  add("put the cream cheese in the bowl", {on_goal("cream cheese", "black bowl")});
  add("turn on the stove", {goal_of(Goal::Kind::switch_on, "stove knob", "")});
  add("put the bowl on the plate", {on_goal("black bowl", "plate")});
  add("put the wine bottle on the rack", {on_goal("wine bottle", "wine rack", 0.05)});
  // The plate is picked by its rim in this kinematic form (LIBERO pushes it).
  tasks[5].variants[0].objects[1].object.graspable = true;
  tasks[5].variants[0].objects[1].object.grip = 0.02;
  return tasks;
}

inline std::vector<TaskSpec> libero_10() {
  std::vector<TaskSpec> tasks;
  auto add = [&](const char* instruction, std::vector<ObjectSpawn> objects, std::vector<Goal> goals,
                 std::vector<Drawer> drawers = {}) {
    tasks.push_back(franka_task(
        "libero_10_" + std::to_string(tasks.size()), "libero_10", 600,
        variant(instruction, std::move(objects), std::move(goals), std::move(drawers))));
  };
  const auto moka = [](const char* name, double x, double y) {
    return at(
        with_grip(make_object(name, Shape::cylinder, {0.04, 0.04, 0.06}, {160, 160, 170}), 0.05), x,
        y);
  };
  const auto mug = [](const char* name, double x, double y, std::array<std::uint8_t, 3> color) {
    return at(with_grip(make_object(name, Shape::cylinder, {0.04, 0.04, 0.045}, color), 0.05), x,
              y);
  };
  add("put both the alphabet soup and the tomato sauce in the basket",
      grocery_scene({"alphabet soup", "tomato sauce"}, 3),
      {on_goal("alphabet soup", "basket", 0.05), on_goal("tomato sauce", "basket", 0.05)});
  add("put both the cream cheese box and the butter in the basket",
      grocery_scene({"cream cheese", "butter"}, 3),
      {on_goal("cream cheese", "basket", 0.05), on_goal("butter", "basket", 0.05)});
  add("turn on the stove and put the moka pot on it", kitchen({moka("moka pot", 0.45, 0.0)}),
      {goal_of(Goal::Kind::switch_on, "stove knob", ""), on_goal("moka pot", "flat stove")},
      cabinet_drawers(0, 0, 0));
  add("put the black bowl in the bottom drawer of the cabinet and close it",
      kitchen({at(black_bowl(), 0.45, 0.05)}),
      {on_goal("black bowl", "bottom drawer region"),
       goal_of(Goal::Kind::drawer_closed, "", "bottom drawer", 0.02)},
      cabinet_drawers(0, 0, 0.14));
  add("put the white mug on the left plate and put the yellow and white mug on the right plate",
      {at(plate("left plate"), 0.60, 0.18), at(plate("right plate"), 0.60, -0.12),
       mug("white mug", 0.44, 0.10, {245, 245, 245}),
       mug("yellow and white mug", 0.44, -0.08, {240, 220, 120})},
      {on_goal("white mug", "left plate"), on_goal("yellow and white mug", "right plate")});
  add("pick up the book and place it in the back compartment of the caddy",
      {fixed_at(make_object("caddy back compartment", Shape::box, {0.04, 0.09, 0.05}, {130, 90, 60},
                            false, true, 0.04),
                0.66, -0.05, kLiberoTable),
       fixed_at(make_object("caddy front compartment", Shape::box, {0.04, 0.09, 0.03},
                            {150, 110, 80}, false, true, 0.025),
                0.58, -0.05, kLiberoTable),
       at(make_object("book", Shape::box, {0.07, 0.015, 0.05}, {30, 30, 90}), 0.46, 0.15)},
      {on_goal("book", "caddy back compartment", 0.05)});
  add("put the white mug on the plate and put the chocolate pudding to the right of the plate",
      {at(plate(), 0.58, 0.05),
       fixed_at(make_object("plate right region", Shape::box, {0.05, 0.05, 0.001}, {220, 220, 160},
                            false, true),
                0.58, -0.14, kLiberoTable),
       mug("white mug", 0.44, 0.18, {245, 245, 245}),
       at(grocery(grocery_index("chocolate pudding")), 0.44, -0.08)},
      {on_goal("white mug", "plate"), on_goal("chocolate pudding", "plate right region")});
  add("put both the alphabet soup and the cream cheese box in the basket",
      grocery_scene({"alphabet soup", "cream cheese"}, 3),
      {on_goal("alphabet soup", "basket", 0.05), on_goal("cream cheese", "basket", 0.05)});
  add("put both moka pots on the stove",
      kitchen({moka("moka pot", 0.45, 0.02), moka("second moka pot", 0.45, -0.10)}),
      {on_goal("moka pot", "flat stove"), on_goal("second moka pot", "flat stove"),
       goal_of(Goal::Kind::switch_on, "stove knob", "")},
      cabinet_drawers(0, 0, 0));
  // The microwave's door is modelled as a drawer-like joint whose interior does not move.
  std::vector<Drawer> microwave(1);
  microwave[0].name = "microwave door";
  microwave[0].closed_handle = Eigen::Vector3d(0.50, -0.22, kLiberoTable + 0.10);
  microwave[0].axis = -Eigen::Vector3d::UnitX();
  microwave[0].opening = 0.12;
  microwave[0].max_opening = 0.15;
  microwave[0].half_extents = {0.1, 0.12, 0.08};
  microwave[0].interior = "microwave interior";
  microwave[0].interior_moves = false;
  add("put the yellow and white mug in the microwave and close it",
      {fixed_at(make_object("microwave interior", Shape::box, {0.07, 0.08, 0.004}, {60, 60, 60},
                            false, true),
                0.62, -0.22, kLiberoTable + 0.04),
       mug("yellow and white mug", 0.45, 0.10, {240, 220, 120})},
      {on_goal("yellow and white mug", "microwave interior"),
       goal_of(Goal::Kind::drawer_closed, "", "microwave door", 0.02)},
      microwave);
  return tasks;
}

// The paper's four real-world Franka tasks, in the same tabletop frame.
inline std::vector<TaskSpec> franka_real_tasks() {
  std::vector<TaskSpec> tasks;
  tasks.push_back(franka_task(
      "franka_banana_on_blue_plate", "franka_real", 300,
      variant("pick the banana and place it on the blue plate",
              {at(plate("blue plate", {60, 90, 220}), 0.58, 0.18, 0.02),
               spawn(make_object("banana", Shape::box, {0.08, 0.018, 0.018}, {250, 220, 40}),
                     {0.50, -0.08}, {0.06, 0.10}, 0.0, 0.5),
               spawn(make_object("apple", Shape::sphere, {0.035, 0.035, 0.035}, {220, 30, 40}),
                     {0.50, -0.08}, {0.06, 0.10}),
               spawn(make_object("orange", Shape::sphere, {0.035, 0.035, 0.035}, {250, 140, 0}),
                     {0.50, -0.08}, {0.06, 0.10}),
               spawn(make_object("peach", Shape::sphere, {0.032, 0.032, 0.032}, {250, 180, 150}),
                     {0.50, -0.08}, {0.06, 0.10})},
              {on_goal("banana", "blue plate")})));
  tasks.push_back(franka_task(
      "franka_bread_in_toaster", "franka_real", 300,
      variant(
          "put the bread into the toaster slot",
          {fixed_at(make_object("toaster", Shape::box, {0.06, 0.08, 0.09}, {200, 200, 210}, false,
                                false),
                    0.62, 0.10, kLiberoTable),
           fixed_at(make_object("toaster slot", Shape::box, {0.05, 0.012, 0.005}, {40, 40, 40},
                                false, true),
                    0.62, 0.10, kLiberoTable + 0.175),
           spawn(with_grip(make_object("bread", Shape::box, {0.045, 0.01, 0.045}, {210, 160, 90}),
                           0.02),
                 {0.48, -0.10}, {0.04, 0.06})},
          {on_goal("bread", "toaster slot", 0.06)})));
  tasks.back().variants[0].objects[1].object.support_depth = 0.06;
  Drawer drawer;
  drawer.name = "drawer";
  drawer.closed_handle = Eigen::Vector3d(0.52, -0.05, kLiberoTable + 0.12);
  drawer.axis = -Eigen::Vector3d::UnitX();
  drawer.max_opening = 0.2;
  drawer.half_extents = {0.12, 0.15, 0.05};
  tasks.push_back(
      franka_task("franka_pull_drawer_open", "franka_real", 300,
                  variant("pull the drawer open",
                          {fixed_at(make_object("chest of drawers", Shape::box, {0.12, 0.16, 0.09},
                                                {160, 120, 80}, false, true),
                                    0.64, -0.05, kLiberoTable)},
                          {goal_of(Goal::Kind::drawer_open, "", "drawer", 0.12)}, {drawer})));
  tasks.push_back(franka_task(
      "franka_hang_knot_on_hook", "franka_real", 300,
      variant(
          "hang the knot on the hook",
          {fixed_at(make_object("hook stand", Shape::box, {0.02, 0.02, 0.14}, {120, 120, 120},
                                false, false),
                    0.68, 0.0, kLiberoTable),
           fixed_at(make_object("hook", Shape::box, {0.04, 0.01, 0.005}, {90, 90, 90}, false, true),
                    0.62, 0.0, kLiberoTable + 0.22),
           spawn(make_object("knot", Shape::sphere, {0.02, 0.02, 0.02}, {200, 60, 160}),
                 {0.48, -0.10}, {0.05, 0.08})},
          {on_goal("knot", "hook", 0.03)})));
  return tasks;
}
}  // namespace detail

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
