#pragma once
/// \file
/// The episode API: Env(task).reset(seed), step(action), success(), a time limit, and a
/// fixed-size state observation plus the instruction text.
///
/// Observation layout (kObservationSize = 46 doubles):
///   [0, 7)   joint positions (zero-padded to 7)
///   [7, 10)  tool position, base frame
///   [10, 14) tool orientation quaternion (w, x, y, z)
///   [14]     gripper opening, m
///   [15, 39) for up to 6 objects (the goals' sources and targets first, then the others in
///            task order): position relative to the tool (3), yaw (1)
///   [39, 41) opening of up to 2 drawers, m
///   [41]     1 if an object is held; [42] its index + 1 (0 when none); [43] 1 if a handle is held
///   [44]     fraction of the task's goals that hold now; [45] elapsed fraction of the time limit
#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/rng.hpp"
#include "lrft/sim/control.hpp"
#include "lrft/sim/kinematics.hpp"
#include "lrft/sim/robot.hpp"
#include "lrft/sim/scene.hpp"
#include "lrft/sim/task_spec.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace lrft::sim {

/// Size of Env::observation().
inline constexpr std::size_t kObservationSize = 46;
/// Objects reported in the observation.
inline constexpr std::size_t kObservedObjects = 6;
/// Drawers reported in the observation.
inline constexpr std::size_t kObservedDrawers = 2;

/// The fixed-size state observation.
using Observation = std::array<double, kObservationSize>;

/// What one step reports.
struct StepResult {
  bool success = false;  ///< Whether the task's goals hold after the step.
  bool done = false;     ///< Whether the episode ended (success or time limit).
  int steps = 0;         ///< Steps taken so far.
  bool reached =
      true;  ///< Whether the arm could move toward the action's pose target (see apply_ee_action).
};

/// One task's episodes: a deterministic kinematic simulation.
class Env {
 public:
  /// An environment for `task`; throws InvalidArgument when the task is inconsistent (unknown
  /// robot, goals naming missing objects, no variants).
  explicit Env(TaskSpec task) : task_(std::move(task)) {
    auto robot = find_robot(task_.robot);
    if (!robot) throw core::InvalidArgument("task " + task_.name + ": " + robot.error().message);
    robot_ = *robot;
    control_ = control_spec(*robot_);
    if (task_.variants.empty())
      throw core::InvalidArgument("task " + task_.name + " has no variants");
    for (const auto& variant : task_.variants) {
      auto has_object = [&](const std::string& name) {
        for (const auto& o : variant.objects) {
          if (o.object.name == name) return true;
        }
        return false;
      };
      auto has_drawer = [&](const std::string& name) {
        for (const auto& d : variant.drawers) {
          if (d.name == name) return true;
        }
        return false;
      };
      for (const auto& goal : variant.goals) {
        const bool drawer =
            goal.kind == Goal::Kind::drawer_open || goal.kind == Goal::Kind::drawer_closed;
        const bool ok = drawer ? has_drawer(goal.target)
                               : has_object(goal.source) && (goal.kind == Goal::Kind::lift ||
                                                             goal.kind == Goal::Kind::switch_on ||
                                                             has_object(goal.target));
        if (!ok)
          throw core::InvalidArgument("task " + task_.name +
                                      ": a goal names a missing object or drawer");
      }
    }
    reset(0);
  }

  /// Starts an episode: the robot at home, the layout drawn from `seed`.
  void reset(std::uint64_t seed) {
    core::Rng rng(seed);
    variant_ =
        task_.variants.size() == 1 ? 0 : static_cast<std::size_t>(rng.below(task_.variants.size()));
    const TaskVariant& variant = task_.variants[variant_];
    scene_ = Scene{};
    scene_.table_height = task_.table_height;
    for (const auto& spawn : variant.objects) {
      Object object = spawn.object;
      const int base = spawn.on.empty() ? -1 : scene_.find(spawn.on);
      for (int attempt = 0; attempt < 200; ++attempt) {
        Eigen::Vector2d xy =
            spawn.center + Eigen::Vector2d(rng.uniform(-1, 1) * spawn.half_range.x(),
                                           rng.uniform(-1, 1) * spawn.half_range.y());
        if (base >= 0) xy += scene_.objects[static_cast<std::size_t>(base)].position.head<2>();
        object.position.head<2>() = xy;
        if (base >= 0 || !overlaps(object)) break;
      }
      object.yaw = spawn.yaw + rng.uniform(-1, 1) * spawn.yaw_range;
      object.position.z() = 0;
      scene_.objects.push_back(object);
      const int index = static_cast<int>(scene_.objects.size()) - 1;
      if (spawn.height >= 0) {
        scene_.objects.back().position.z() = spawn.height + object.half_extents.z();
      } else {
        scene_.objects.back().position.z() = 1e3;  // settle from above onto what is under it
        scene_.settle(index);
      }
    }
    scene_.drawers = variant.drawers;
    for (const auto& drawer : scene_.drawers) scene_.move_interior(drawer, drawer.opening);
    // Observation order: the goals' objects first, then the others in task order.
    observed_.clear();
    auto observe = [&](const std::string& name) {
      const int i = scene_.find(name);
      if (i >= 0 && std::find(observed_.begin(), observed_.end(), static_cast<std::size_t>(i)) ==
                        observed_.end()) {
        observed_.push_back(static_cast<std::size_t>(i));
      }
    };
    for (const auto& goal : variant.goals) {
      observe(goal.source);
      observe(goal.target);
    }
    for (const auto& o : scene_.objects) observe(o.name);
    initial_positions_.clear();
    for (const auto& o : scene_.objects) initial_positions_.push_back(o.position);
    switches_.assign(scene_.objects.size(), false);
    arm_ = home_state(*robot_);
    steps_ = 0;
    lifted_steps_ = 0;
    lift_latched_ = false;
    update_tool();
    tool_path_.clear();
    tool_path_.reserve(static_cast<std::size_t>(task_.max_steps) + 1);
    tool_path_.push_back(tool_.translation);
    evaluate();
  }

  /// One control step with an end-effector delta-pose action (kEeActionDim entries, the
  /// robot's convention, see control.hpp). An unreachable pose target leaves the arm where it
  /// is and sets StepResult::reached to false (the step still counts). Fails (state unchanged)
  /// on a wrong size, a non-finite entry, or a step after the episode ended.
  core::Result<StepResult> step(std::span<const double> action) {
    if (done())
      return core::fail(core::Errc::invalid_argument, "Env::step: the episode is over; call reset");
    const double width_before = arm_.width;
    auto applied = apply_ee_action(*robot_, control_, arm_, action, tracking_);
    if (!applied) return core::Failure{applied.error()};
    return finish_step(width_before, applied.value().reached);
  }

  /// One control step with a joint-position action: dof() targets, then the gripper entry.
  core::Result<StepResult> step_joints(std::span<const double> action) {
    if (done())
      return core::fail(core::Errc::invalid_argument,
                        "Env::step_joints: the episode is over; call reset");
    const double width_before = arm_.width;
    if (auto applied = apply_joint_action(*robot_, control_, arm_, action); !applied)
      return core::Failure{applied.error()};
    return finish_step(width_before, true);
  }

  /// Whether all goals hold now.
  [[nodiscard]] bool success() const noexcept { return success_; }
  /// Whether the episode is over (success or time limit).
  [[nodiscard]] bool done() const noexcept { return success_ || steps_ >= task_.max_steps; }
  /// Steps taken in this episode.
  [[nodiscard]] int steps() const noexcept { return steps_; }
  /// The time limit, in steps.
  [[nodiscard]] int max_steps() const noexcept { return task_.max_steps; }
  /// The instruction of this episode's variant.
  [[nodiscard]] const std::string& instruction() const {
    return task_.variants[variant_].instruction;
  }
  /// The task.
  [[nodiscard]] const TaskSpec& task() const noexcept { return task_; }
  /// This episode's variant.
  [[nodiscard]] const TaskVariant& variant() const { return task_.variants[variant_]; }
  /// The robot.
  [[nodiscard]] const Robot& robot() const noexcept { return *robot_; }
  /// The robot's action conventions.
  [[nodiscard]] const ControlSpec& control() const noexcept { return control_; }
  /// The scene now.
  [[nodiscard]] const Scene& scene() const noexcept { return scene_; }
  /// The arm now.
  [[nodiscard]] const ArmState& arm() const noexcept { return arm_; }
  /// The tool pose now (base_from_tool).
  [[nodiscard]] const Pose<double>& tool() const noexcept { return tool_; }
  /// Tool positions since reset (one per step, and the start).
  [[nodiscard]] const std::vector<Eigen::Vector3d>& tool_path() const noexcept {
    return tool_path_;
  }
  /// Where object i started this episode.
  [[nodiscard]] const Eigen::Vector3d& initial_position(std::size_t i) const {
    return initial_positions_.at(i);
  }
  /// Whether goal i of this episode's variant holds now.
  [[nodiscard]] bool goal_holds(std::size_t i) const { return goal_state_.at(i); }
  /// Indices of the objects in the observation, in order.
  [[nodiscard]] const std::vector<std::size_t>& observed_objects() const noexcept {
    return observed_;
  }
  /// Whether switch object i is on.
  [[nodiscard]] bool switch_on(std::size_t i) const { return switches_.at(i); }

  /// The fixed-size state observation (layout in this header's comment).
  [[nodiscard]] Observation observation() const {
    Observation obs{};
    for (Eigen::Index j = 0; j < arm_.q.size(); ++j) obs[static_cast<std::size_t>(j)] = arm_.q[j];
    for (int i = 0; i < 3; ++i) obs[7 + static_cast<std::size_t>(i)] = tool_.translation[i];
    const Eigen::Quaterniond quat(tool_.rotation);
    obs[10] = quat.w();
    obs[11] = quat.x();
    obs[12] = quat.y();
    obs[13] = quat.z();
    obs[14] = arm_.width;
    for (std::size_t k = 0; k < kObservedObjects && k < observed_.size(); ++k) {
      const Object& object = scene_.objects[observed_[k]];
      const Eigen::Vector3d rel = object.position - tool_.translation;
      for (int i = 0; i < 3; ++i) obs[15 + 4 * k + static_cast<std::size_t>(i)] = rel[i];
      obs[15 + 4 * k + 3] = object.yaw;
    }
    for (std::size_t k = 0; k < kObservedDrawers && k < scene_.drawers.size(); ++k)
      obs[39 + k] = scene_.drawers[k].opening;
    obs[41] = scene_.held.kind == Held::Kind::object ? 1.0 : 0.0;
    obs[42] = scene_.held.kind == Held::Kind::object ? scene_.held.index + 1.0 : 0.0;
    obs[43] = scene_.held.kind == Held::Kind::drawer ? 1.0 : 0.0;
    std::size_t holding = 0;
    for (const bool g : goal_state_) holding += g ? 1 : 0;
    obs[44] = goal_state_.empty()
                  ? 0.0
                  : static_cast<double>(holding) / static_cast<double>(goal_state_.size());
    obs[45] = static_cast<double>(steps_) / task_.max_steps;
    return obs;
  }

  /// Options of the per-step tracking of end-effector targets.
  TrackingOptions& tracking() noexcept { return tracking_; }

 private:
  static double footprint_radius(const Object& o) {
    return o.shape == Shape::box ? o.half_diagonal() : o.half_extents.x();
  }
  bool overlaps(const Object& object) const {
    for (const auto& other : scene_.objects) {
      const double gap = (other.position.head<2>() - object.position.head<2>()).norm();
      // Apart enough that neither centre lies on the other's footprint.
      const double a = footprint_radius(other), b = footprint_radius(object);
      if (gap < std::max(a, b) + 0.3 * std::min(a, b) + 0.01) return true;
    }
    return false;
  }

  void update_tool() {
    tool_ = tool_pose<double>(*robot_, {arm_.q.data(), static_cast<std::size_t>(arm_.q.size())});
  }

  [[nodiscard]] double tool_yaw() const {
    // Heading of the tool frame's x axis projected on the table (its z when x is vertical).
    Eigen::Vector3d axis = tool_.rotation.col(0);
    if (std::abs(axis.z()) > 0.9) axis = tool_.rotation.col(2);
    return std::atan2(axis.y(), axis.x());
  }

  core::Result<StepResult> finish_step(double width_before, bool reached) {
    update_tool();
    const double target = detail::gripper_target_width(*robot_, control_, arm_);
    arm_.min_width =
        scene_.update_grasp(tool_.translation, tool_yaw(), width_before, arm_.width, target);
    arm_.width = std::max(arm_.width, arm_.min_width);
    press_switches();
    ++steps_;
    tool_path_.push_back(tool_.translation);
    evaluate();
    return StepResult{success_, done(), steps_, reached};
  }

  void press_switches() {
    for (std::size_t i = 0; i < scene_.objects.size(); ++i) {
      const Object& o = scene_.objects[i];
      if (o.graspable || o.support) continue;
      const Eigen::Vector3d d = tool_.translation - o.position;
      if (d.head<2>().norm() <= 0.02 && d.z() <= o.half_extents.z() + 0.02 &&
          d.z() >= -o.half_extents.z()) {
        switches_[i] = true;
      }
    }
  }

  [[nodiscard]] bool resting(int index) const {
    return !(scene_.held.kind == Held::Kind::object && scene_.held.index == index);
  }

  [[nodiscard]] bool holds(const Goal& goal) {
    const int s = goal.source.empty() ? -1 : scene_.find(goal.source);
    switch (goal.kind) {
      case Goal::Kind::on: {
        const int t = scene_.find(goal.target);
        const Object& src = scene_.objects[static_cast<std::size_t>(s)];
        const Object& dst = scene_.objects[static_cast<std::size_t>(t)];
        if (dst.support_depth > 0) {
          // Into a container (basket, slot, LIBERO In): the centre over its footprint and the
          // bottom within the tolerance of its floor.
          const double bottom = src.position.z() - src.half_extents.z();
          return resting(s) && dst.footprint_contains(src.position, 0.003) &&
                 std::abs(bottom - dst.rest_height()) <= goal.z_tolerance;
        }
        // SimplerEnv src_on_target: |xy(src - tgt)| <= |half-bbox_xy(tgt)| + 0.003 and
        // 0 < dz and dz - h_tgt/2 - h_src/2 <= tolerance, with the object resting.
        const double dxy = (src.position.head<2>() - dst.position.head<2>()).norm();
        const double dz = src.position.z() - dst.position.z();
        return resting(s) && dxy <= dst.half_diagonal() + 0.003 && dz > 0 &&
               dz - dst.half_extents.z() - src.half_extents.z() <= goal.z_tolerance;
      }
      case Goal::Kind::near: {
        const int t = scene_.find(goal.target);
        const auto& objects = scene_.objects;
        const auto moved = [&](std::size_t i) {
          return (objects[i].position.head<2>() - initial_positions_[i].head<2>()).norm();
        };
        const Object& src = objects[static_cast<std::size_t>(s)];
        const Object& dst = objects[static_cast<std::size_t>(t)];
        const double dist = (src.position.head<2>() - dst.position.head<2>()).norm();
        if (!resting(s) || moved(static_cast<std::size_t>(s)) <= 0.03) return false;
        if (dist >= src.half_diagonal() + dst.half_diagonal() + 0.10) return false;
        for (std::size_t i = 0; i < objects.size(); ++i) {
          if (static_cast<int>(i) == s) continue;
          if (objects[i].position.z() - initial_positions_[i].z() < -0.02) return false;
          if (static_cast<int>(i) == t) continue;
          if (moved(i) >= moved(static_cast<std::size_t>(s))) return false;
          const double other = (objects[i].position.head<2>() - dst.position.head<2>()).norm();
          if (other + 0.01 < dist) return false;
        }
        return true;
      }
      case Goal::Kind::lift: {
        const Object& src = scene_.objects[static_cast<std::size_t>(s)];
        const double dz = src.position.z() - initial_positions_[static_cast<std::size_t>(s)].z();
        const bool grasped = !resting(s);
        if (grasped && dz > 0.01) lift_latched_ = true;
        if (!grasped) lift_latched_ = false;
        if (dz > 0.02) ++lifted_steps_;
        return lift_latched_ || lifted_steps_ >= 5;
      }
      case Goal::Kind::drawer_open:
      case Goal::Kind::drawer_closed: {
        for (const auto& d : scene_.drawers) {
          if (d.name != goal.target) continue;
          const bool released = scene_.held.kind != Held::Kind::drawer;
          return released && (goal.kind == Goal::Kind::drawer_open ? d.opening >= goal.threshold
                                                                   : d.opening <= goal.threshold);
        }
        return false;
      }
      case Goal::Kind::switch_on:
        return switches_[static_cast<std::size_t>(s)];
    }
    return false;
  }

  void evaluate() {
    const auto& goals = task_.variants[variant_].goals;
    goal_state_.resize(goals.size());
    bool all = !goals.empty();
    for (std::size_t i = 0; i < goals.size(); ++i) {
      goal_state_[i] = holds(goals[i]);
      all = all && goal_state_[i];
    }
    success_ = all;
  }

  TaskSpec task_;
  const Robot* robot_ = nullptr;
  ControlSpec control_;
  TrackingOptions tracking_;
  std::size_t variant_ = 0;
  Scene scene_;
  ArmState arm_;
  Pose<double> tool_;
  std::vector<Eigen::Vector3d> tool_path_;
  std::vector<Eigen::Vector3d> initial_positions_;
  std::vector<bool> goal_state_;
  std::vector<std::size_t> observed_;
  std::vector<bool> switches_;
  int steps_ = 0;
  int lifted_steps_ = 0;
  bool lift_latched_ = false;
  bool success_ = false;
};

}  // namespace lrft::sim
