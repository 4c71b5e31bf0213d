#pragma once
/// \file
/// Task description types: a robot, a table, objects with seeded spawn regions, drawers, an
/// instruction and goals (success predicates in kinematic form of the benchmarks' rules:
/// SimplerEnv's success checks and LIBERO's BDDL goals; docs/sim.md). A task may have several
/// variants (e.g. SimplerEnv's move-near draws its objects and instruction per episode); reset
/// picks one. Every member has a default, so a spec reads as designated initializers
/// (`Goal{.kind = Goal::Kind::lift, .source = "coke can"}`). The built-in catalogue of such
/// specs is lrft/sim/tasks.hpp.
#include "lrft/sim/scene.hpp"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace lrft::sim {

/// An object and where it may start.
struct ObjectSpawn {
  Object object{};                                   ///< Geometry, name, colour (position ignored).
  Eigen::Vector2d center = Eigen::Vector2d::Zero();  ///< Centre of the spawn region (xy).
  Eigen::Vector2d half_range = Eigen::Vector2d::Zero();  ///< Half size of the spawn region.
  double yaw = 0;                                        ///< Nominal yaw.
  double yaw_range = 0;                                  ///< Uniform yaw noise half range.
  std::string
      on{};  ///< Name of an earlier object it starts on (empty: the table); xy relative to it.
  double height = -1;  ///< Resting height of its bottom when >= 0 (a shelf, the cabinet top).
};

/// One success condition.
struct Goal {
  /// Kinds of goals.
  enum class Kind {
    on,             ///< source rests on / in target (SimplerEnv src_on_target, LIBERO On / In).
    near,           ///< source moved near target (SimplerEnv move-near rule).
    lift,           ///< source grasped and lifted (SimplerEnv pick-coke-can rule).
    drawer_open,    ///< drawer `target` opened to at least `threshold` m.
    drawer_closed,  ///< drawer `target` closed to at most `threshold` m.
    switch_on,      ///< switch object `source` pressed (LIBERO Turnon).
  };
  Kind kind = Kind::on;       ///< What must hold.
  std::string source{};       ///< The object moved (empty for drawers).
  std::string target{};       ///< The support, reference object or drawer.
  double threshold = 0;       ///< Drawer threshold, m.
  double z_tolerance = 0.02;  ///< For `on`: largest gap between the bottom and the support, m.
};

/// One variant of a task: its objects, drawers, instruction and goals.
struct TaskVariant {
  std::string instruction{};           ///< The language instruction.
  std::vector<ObjectSpawn> objects{};  ///< Objects in spawn order.
  std::vector<Drawer> drawers{};       ///< Drawers (opening = initial joint position).
  std::vector<Goal> goals{};           ///< All must hold at once for success.
};

/// A task: its suite, robot, episode limit and variants.
struct TaskSpec {
  std::string name{};       ///< Unique name, e.g. "widowx_carrot_on_plate".
  std::string suite{};      ///< "simpler_widowx", "simpler_google", "libero_spatial", ...
  std::string robot{};      ///< "widowx250", "google_robot" or "franka_panda".
  int max_steps = 60;       ///< Episode time limit in control steps.
  double table_height = 0;  ///< Table top in the base frame, m.
  std::vector<TaskVariant> variants{};  ///< At least one.
};

}  // namespace lrft::sim
