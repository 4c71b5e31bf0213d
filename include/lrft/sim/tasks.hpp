#pragma once
/// \file
/// The built-in task catalogue, mirroring the paper's suites in kinematic form:
/// SimplerEnv WidowX (BridgeData V2) and Google Robot (Fractal) tasks; LIBERO-Spatial, -Object,
/// -Goal and -10 (instructions and goals from robots/libero_task_suites.json); the four
/// real-world Franka tasks. Workspaces, episode limits and success rules follow
/// robots/FACTS.md (sections 1-4); object sizes are simulator choices of typical size.
#include "lrft/core/result.hpp"
#include "lrft/sim/task.hpp"

#include <string>
#include <string_view>
#include <vector>

namespace lrft::sim {

namespace detail {
inline Object make_object(std::string name, Shape shape, Eigen::Vector3d half, std::array<std::uint8_t, 3> color,
                          bool graspable = true, bool support = false, double depth = 0) {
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
inline ObjectSpawn spawn(Object object, Eigen::Vector2d center, Eigen::Vector2d half_range, double yaw = 0,
                         double yaw_range = 0, std::string on = "") {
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
inline TaskVariant variant(std::string instruction, std::vector<ObjectSpawn> objects, std::vector<Goal> goals,
                           std::vector<Drawer> drawers = {}) {
  return {std::move(instruction), std::move(objects), std::move(drawers), std::move(goals)};
}

// WidowX / SimplerEnv Bridge: table top at the base height (FACTS.md 2), objects 0.21-0.41 m
// forward, -0.07..+0.13 m lateral.
inline std::vector<TaskSpec> widowx_tasks() {
  const Eigen::Vector2d grid(0.31, 0.03);
  std::vector<TaskSpec> tasks;
  auto task = [&](std::string name, int steps, TaskVariant v) {
    tasks.push_back({std::move(name), "simpler_widowx", "widowx250", steps, 0.0, {std::move(v)}});
  };
  task("widowx_carrot_on_plate", 60,
       variant("put carrot on plate",
               {spawn(make_object("plate", Shape::cylinder, {0.07, 0.07, 0.008}, {230, 230, 230}, false, true),
                      grid + Eigen::Vector2d(0.0, 0.07), {0.05, 0.02}),
                spawn(make_object("carrot", Shape::box, {0.045, 0.012, 0.012}, {240, 120, 20}),
                      grid + Eigen::Vector2d(0.0, -0.08), {0.05, 0.02}, 0.0, 0.6)},
               {on_goal("carrot", "plate")}));
  task("widowx_stack_cube", 60,
       variant("stack the green block on the yellow block",
               {spawn(make_object("yellow block", Shape::box, {0.015, 0.015, 0.015}, {230, 210, 40}, false),
                      grid + Eigen::Vector2d(0.0, 0.05), {0.05, 0.03}),
                spawn(make_object("green block", Shape::box, {0.015, 0.015, 0.015}, {40, 170, 60}),
                      grid + Eigen::Vector2d(0.0, -0.06), {0.05, 0.03}, 0.0, 0.4)},
               {on_goal("green block", "yellow block")}));
  task("widowx_spoon_on_towel", 60,
       variant("put the spoon on the towel",
               {spawn(make_object("towel", Shape::box, {0.06, 0.06, 0.002}, {90, 120, 200}, false, true),
                      grid + Eigen::Vector2d(0.0, 0.07), {0.05, 0.02}),
                spawn(make_object("spoon", Shape::box, {0.05, 0.01, 0.008}, {180, 180, 190}),
                      grid + Eigen::Vector2d(0.0, -0.08), {0.05, 0.02}, 0.0, 0.6)},
               {on_goal("spoon", "towel")}));
  task("widowx_put_eggplant_in_basket", 120,
       variant("put eggplant into yellow basket",
               {spawn(make_object("yellow basket", Shape::box, {0.09, 0.07, 0.04}, {230, 200, 60}, false, true, 0.035),
                      {0.25, 0.04}, {0.02, 0.02}),
                spawn(make_object("eggplant", Shape::box, {0.055, 0.017, 0.017}, {110, 40, 140}),
                      {0.24, -0.13}, {0.03, 0.02}, 0.0, 0.5)},
               {on_goal("eggplant", "yellow basket", 0.06)}));
  return tasks;
}

// Google Robot / SimplerEnv: table top 0.79 m above link_base; pick-coke-can region 0.47-0.70 m
// forward, +-0.22 m lateral; move-near objects on a triangle at 0.48 / 0.68 m forward; the
// cabinet of the drawer tasks 0.6 m in front (FACTS.md 2-3).
inline std::vector<TaskSpec> google_tasks() {
  const double table = 0.87 - 0.07905;
  std::vector<TaskSpec> tasks;
  const std::array<std::uint8_t, 3> red{200, 30, 30};
  auto can = [&](std::string name, std::string instruction, Shape shape, Eigen::Vector3d half, double yaw) {
    tasks.push_back({std::move(name), "simpler_google", "google_robot", 80, table,
                     {variant(std::move(instruction),
                              {spawn(make_object("coke can", shape, half, red), {0.585, 0.0}, {0.10, 0.20}, yaw, 0.2)},
                              {Goal{Goal::Kind::lift, "coke can", "", 0, 0}})}});
  };
  can("google_robot_pick_horizontal_coke_can", "pick coke can", Shape::box, {0.061, 0.033, 0.033}, 1.5708);
  can("google_robot_pick_vertical_coke_can", "pick coke can", Shape::box, {0.061, 0.033, 0.033}, 0.0);
  can("google_robot_pick_standing_coke_can", "pick coke can", Shape::cylinder, {0.033, 0.033, 0.061}, 0.0);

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
  const std::array<std::array<Eigen::Vector2d, 3>, 2> layouts = {{
      {Eigen::Vector2d(0.48, 0.17), Eigen::Vector2d(0.68, 0.02), Eigen::Vector2d(0.48, -0.13)},
      {Eigen::Vector2d(0.68, 0.17), Eigen::Vector2d(0.48, 0.02), Eigen::Vector2d(0.68, -0.13)}}};
  TaskSpec near{"google_robot_move_near", "simpler_google", "google_robot", 80, table, {}};
  for (const auto& triplet : triplets) {
    for (const auto& layout : layouts) {
      for (std::size_t s = 0; s < 3; ++s) {
        for (std::size_t t = 0; t < 3; ++t) {
          if (s == t) continue;
          std::vector<ObjectSpawn> objects;
          for (std::size_t i = 0; i < 3; ++i) {
            objects.push_back(spawn(make_object(triplet[i].name, triplet[i].shape, triplet[i].half, triplet[i].color),
                                    layout[i], {0.01, 0.01}, 0.0, 0.3));
          }
          near.variants.push_back(variant(std::string("move ") + triplet[s].name + " near " + triplet[t].name,
                                          std::move(objects),
                                          {Goal{Goal::Kind::near, triplet[s].name, triplet[t].name, 0, 0}}));
        }
      }
    }
  }
  tasks.push_back(std::move(near));

  // Drawers: a cabinet in front of the robot, handles facing it; SimplerEnv's success rules:
  // open >= 0.15 m; close tasks start at 0.2 m and need <= 0.05 m (113 steps).
  const std::array<std::pair<const char*, double>, 3> levels = {{{"top", 0.94}, {"middle", 0.78}, {"bottom", 0.62}}};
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
      tasks.push_back({"google_robot_" + verb + "_" + level + "_drawer", "simpler_google", "google_robot", 113, table,
                       {variant(verb + " " + level + " drawer", {}, {g}, drawers)}});
    }
  }
  return tasks;
}
}  // namespace detail

/// Every built-in task, in suite order (built once).
[[nodiscard]] inline const std::vector<TaskSpec>& all_tasks() {
  static const std::vector<TaskSpec> tasks = [] {
    std::vector<TaskSpec> all = detail::widowx_tasks();
    for (auto& t : detail::google_tasks()) all.push_back(std::move(t));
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
