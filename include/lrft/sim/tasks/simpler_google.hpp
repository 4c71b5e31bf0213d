#pragma once
/// \file
/// The SimplerEnv Google Robot (Fractal) suite of the task catalogue (lrft/sim/tasks.hpp): pick
/// the coke can (horizontal, vertical, standing), move near (every ordered pair of three objects,
/// drawn per episode), open and close the top, middle and bottom drawers. Workspaces, episode
/// limits and success rules follow SimplerEnv's scenes (ManiSkill2_real2sim
/// envs/custom_scenes/*.py; docs/sim.md); object sizes are simulator choices of typical size.
#include "lrft/sim/scene.hpp"
#include "lrft/sim/task_spec.hpp"

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::sim::detail {

/// The Google Robot tasks. The table top lies 0.79 m above link_base; the pick-coke-can region
/// is 0.47-0.70 m forward, +-0.22 m lateral; move-near objects stand on a triangle at 0.48 /
/// 0.68 m forward; the cabinet of the drawer tasks is 0.6 m in front (SimplerEnv's scenes, in
/// the base frame).
inline std::vector<TaskSpec> google_tasks() {
  const double table = 0.87 - 0.07905;
  std::vector<TaskSpec> tasks;

  // Pick coke can: the can lying across the robot's view (horizontal), lying along it
  // (vertical) or standing.
  struct CokeCan {
    const char* task;
    Shape shape;
    Eigen::Vector3d half_extents;
    double yaw;  // Nominal yaw, rad.
  };
  const std::array<CokeCan, 3> cans = {{
      {.task = "google_robot_pick_horizontal_coke_can",
       .shape = Shape::box,
       .half_extents = {0.061, 0.033, 0.033},
       .yaw = 1.5708},
      {.task = "google_robot_pick_vertical_coke_can",
       .shape = Shape::box,
       .half_extents = {0.061, 0.033, 0.033},
       .yaw = 0.0},
      {.task = "google_robot_pick_standing_coke_can",
       .shape = Shape::cylinder,
       .half_extents = {0.033, 0.033, 0.061},
       .yaw = 0.0},
  }};
  for (const auto& can : cans) {
    tasks.push_back(
        {.name = can.task,
         .suite = "simpler_google",
         .robot = "google_robot",
         .max_steps = 80,
         .table_height = table,
         .variants = {
             {.instruction = "pick coke can",
              .objects = {{.object = {.name = "coke can",
                                      .shape = can.shape,
                                      .half_extents = can.half_extents,
                                      .color = {200, 30, 30}},
                           .center = {0.585, 0.0},
                           .half_range = {0.10, 0.20},
                           .yaw = can.yaw,
                           .yaw_range = 0.2}},
              .goals = {{.kind = Goal::Kind::lift, .source = "coke can", .z_tolerance = 0}}}}});
  }

  // Move near: three objects on a triangle (two layouts), every ordered (source, target) pair.
  const std::vector<std::vector<Object>> triplets = {
      {{.name = "blue plastic bottle",  // lying on its side
        .shape = Shape::box,
        .half_extents = {0.1, 0.03, 0.03},
        .color = {40, 90, 220}},
       {.name = "pepsi can",
        .shape = Shape::cylinder,
        .half_extents = {0.033, 0.033, 0.061},
        .color = {20, 40, 160}},
       {.name = "orange",
        .shape = Shape::sphere,
        .half_extents = {0.035, 0.035, 0.035},
        .color = {250, 140, 0}}},
      {{.name = "7up can",
        .shape = Shape::cylinder,
        .half_extents = {0.033, 0.033, 0.061},
        .color = {40, 180, 60}},
       {.name = "apple",
        .shape = Shape::sphere,
        .half_extents = {0.035, 0.035, 0.035},
        .color = {220, 30, 40}},
       {.name = "sponge",
        .shape = Shape::box,
        .half_extents = {0.045, 0.03, 0.02},
        .color = {240, 220, 60}}},
      {{.name = "redbull can",
        .shape = Shape::cylinder,
        .half_extents = {0.027, 0.027, 0.065},
        .color = {30, 60, 150}},
       {.name = "rxbar blueberry",
        .shape = Shape::box,
        .half_extents = {0.06, 0.02, 0.012},
        .color = {60, 60, 200}},
       {.name = "green rice chip bag",
        .shape = Shape::box,
        .half_extents = {0.05, 0.035, 0.015},
        .color = {40, 160, 80}}}};
  const std::array<std::array<Eigen::Vector2d, 3>, 2> layouts = {
      {{Eigen::Vector2d(0.48, 0.17), Eigen::Vector2d(0.68, 0.02), Eigen::Vector2d(0.48, -0.13)},
       {Eigen::Vector2d(0.68, 0.17), Eigen::Vector2d(0.48, 0.02), Eigen::Vector2d(0.68, -0.13)}}};
  TaskSpec near{.name = "google_robot_move_near",
                .suite = "simpler_google",
                .robot = "google_robot",
                .max_steps = 80,
                .table_height = table};
  for (const auto& triplet : triplets) {
    for (const auto& layout : layouts) {
      for (std::size_t s = 0; s < 3; ++s) {
        for (std::size_t t = 0; t < 3; ++t) {
          if (s == t) continue;
          std::vector<ObjectSpawn> objects;
          for (std::size_t i = 0; i < 3; ++i) {
            objects.push_back({.object = triplet[i],
                               .center = layout[i],
                               .half_range = {0.01, 0.01},
                               .yaw_range = 0.3});
          }
          near.variants.push_back(
              {.instruction = "move " + triplet[s].name + " near " + triplet[t].name,
               .objects = std::move(objects),
               .goals = {{.kind = Goal::Kind::near,
                          .source = triplet[s].name,
                          .target = triplet[t].name,
                          .z_tolerance = 0}}});
        }
      }
    }
  }
  tasks.push_back(std::move(near));

  // Drawers: a cabinet in front of the robot, handles facing it; SimplerEnv's success rules:
  // open >= 0.15 m; close tasks start with their drawer 0.2 m open and need <= 0.05 m (113
  // steps).
  struct Level {
    const char* name;
    double handle_height;  // Base frame z, m.
  };
  const std::array<Level, 3> levels = {{
      {.name = "top", .handle_height = 0.94},
      {.name = "middle", .handle_height = 0.78},
      {.name = "bottom", .handle_height = 0.62},
  }};
  for (const bool open : {true, false}) {
    for (const auto& level : levels) {
      std::vector<Drawer> drawers;
      for (const auto& other : levels) {
        const bool starts_open = !open && std::string_view(other.name) == level.name;
        drawers.push_back({.name = other.name,
                           .closed_handle = {0.62, -0.2, other.handle_height},
                           .axis = -Eigen::Vector3d::UnitX(),
                           .opening = starts_open ? 0.2 : 0.0,
                           .max_opening = 0.3,
                           .half_extents = {0.2, 0.18, 0.08},
                           .interior = {}});  // Empty drawers.
      }
      const std::string verb = open ? "open" : "close";
      tasks.push_back({.name = "google_robot_" + verb + "_" + level.name + "_drawer",
                       .suite = "simpler_google",
                       .robot = "google_robot",
                       .max_steps = 113,
                       .table_height = table,
                       .variants = {{.instruction = verb + " " + level.name + " drawer",
                                     .drawers = std::move(drawers),
                                     .goals = {{.kind = open ? Goal::Kind::drawer_open
                                                             : Goal::Kind::drawer_closed,
                                                .target = level.name,
                                                .threshold = open ? 0.15 : 0.05}}}}});
    }
  }
  return tasks;
}

}  // namespace lrft::sim::detail
