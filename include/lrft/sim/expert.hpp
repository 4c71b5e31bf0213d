#pragma once
/// \file
/// A scripted, closed-loop expert for every built-in task: it reads the privileged scene
/// state, works on the first goal that does not hold yet, and emits end-effector delta-pose
/// actions in the robot's own convention (control.hpp), with Gaussian noise for demonstrations.
///
/// Pick-and-place goals: open, move above the object at a clearance height, descend to its
/// grasp point, close, lift, move above the placement point, descend, open. Drawers: approach
/// the handle from its front, close on it, pull / push along the drawer axis, open. Switches:
/// move above, press down. Orientation is held at the reset orientation.
#include "lrft/core/rng.hpp"
#include "lrft/sim/control.hpp"
#include "lrft/sim/env.hpp"
#include "lrft/sim/kinematics.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace lrft::sim {

/// Options of the scripted expert.
struct ExpertOptions {
  double noise = 0.1;  ///< Standard deviation of the action noise, as a fraction of the step size.
  double step = 0;     ///< Largest tool motion per step, m (0: the robot's default).
  double tolerance = 0.006;  ///< Distance at which a waypoint counts as reached, m.
};

/// The scripted expert; stateless between steps (everything it needs is in the Env).
class Expert {
 public:
  /// An expert with `options`.
  explicit Expert(ExpertOptions options = {}) : options_(options) {}

  /// The next action for `env` (kEeActionDim entries, the robot's convention); draws the
  /// noise from `rng`.
  [[nodiscard]] std::array<double, kEeActionDim> act(const Env& env, core::Rng& rng) const {
    const Plan plan = next_waypoint(env);
    const ControlSpec& spec = env.control();
    const double step = options_.step > 0 ? options_.step : default_step(env.robot());
    Eigen::Vector3d dp = plan.position - env.tool().translation;
    if (dp.norm() > step) dp *= step / dp.norm();
    for (int i = 0; i < 3; ++i) dp[i] += options_.noise * step * rng.normal();
    const Eigen::Matrix3d delta =
        reference_rotation(env, plan.position) * env.tool().rotation.transpose();
    Eigen::Vector3d dr =
        spec.rotation == ControlSpec::Rotation::rpy ? rotation_rpy(delta) : rotation_log(delta);
    const double max_rotation = spec.rotation_clip > 0 ? spec.rotation_clip : 0.2;
    if (dr.norm() > max_rotation) dr *= max_rotation / dr.norm();
    std::array<double, kEeActionDim> action{};
    for (int i = 0; i < 3; ++i) {
      action[static_cast<std::size_t>(i)] = dp[i] / spec.translation_scale;
      action[static_cast<std::size_t>(i) + 3] = dr[i] / spec.rotation_scale;
    }
    switch (spec.gripper) {
      case ControlSpec::Gripper::absolute_open_is_one:
        action[6] = plan.close ? 0.0 : 1.0;
        break;
      case ControlSpec::Gripper::relative_close_is_plus:
        action[6] = plan.close ? 1.0 : -1.0;
        break;
      case ControlSpec::Gripper::command_close_is_plus:
        action[6] = plan.close ? 1.0 : -1.0;
        break;
    }
    return action;
  }

 private:
  struct Plan {
    Eigen::Vector3d position;
    bool close = false;
  };

  static double default_step(const Robot& robot) {
    if (robot.name() == "widowx250") return 0.04;
    if (robot.name() == "google_robot") return 0.05;
    return 0.02;
  }

  // The home orientation turned about the vertical by the waypoint's azimuth change, seen from
  // the base (a top-down approach that turns with the arm, as a person would).
  static Eigen::Matrix3d reference_rotation(const Env& env, const Eigen::Vector3d& waypoint) {
    const Pose<double> home = tool_pose<double>(
        env.robot(), {env.robot().home().data(), static_cast<std::size_t>(env.robot().dof())});
    const double turn = std::atan2(waypoint.y(), waypoint.x()) -
                        std::atan2(home.translation.y(), home.translation.x());
    return Eigen::AngleAxisd(turn, Eigen::Vector3d::UnitZ()).toRotationMatrix() * home.rotation;
  }

  [[nodiscard]] bool near(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                          double scale = 1) const {
    return (a - b).norm() <= options_.tolerance * scale;
  }

  // The height at which the tool travels: empty, 4 cm above the source's top; carrying, with
  // the source's bottom 3 cm above the table and the destination `t` (t < 0: none).
  static double clearance(const Scene& scene, int s, int t, bool carrying) {
    const Object& src = scene.objects[static_cast<std::size_t>(s)];
    if (!carrying) return std::max(src.top() + 0.04, scene.table_height + 0.08);
    double floor = scene.table_height;
    if (t >= 0) floor = std::max(floor, scene.objects[static_cast<std::size_t>(t)].top());
    return floor + 0.03 + src.half_extents.z() - scene.held.offset.z();
  }

  // Travel to `goal` above obstacles: rise to `height` first, then move across, then descend.
  [[nodiscard]] Eigen::Vector3d travel(const Eigen::Vector3d& tool, const Eigen::Vector3d& goal,
                                       double height) const {
    const double horizontal = (tool.head<2>() - goal.head<2>()).norm();
    if (horizontal <= 2 * options_.tolerance) return goal;
    if (tool.z() < height - 0.02) return {tool.x(), tool.y(), height};
    return {goal.x(), goal.y(), height};
  }

  // Where the tool closes on an object: its centre, or 3 cm below the top of a tall one.
  static Eigen::Vector3d grasp_point(const Object& o) {
    Eigen::Vector3d p = o.position;
    p.z() = std::max(p.z(), o.top() - 0.03);
    return p;
  }

  // The point of target t's footprint farthest from what already rests on it: its centre, or
  // half-way to an edge when the centre is taken (two items in a basket, two pots on a stove).
  static Eigen::Vector3d free_spot(const Scene& scene, int s, int t) {
    const Object& dst = scene.objects[static_cast<std::size_t>(t)];
    const double r = 0.5 * std::min(dst.half_extents.x(), dst.half_extents.y());
    const std::array<Eigen::Vector2d, 5> offsets = {Eigen::Vector2d(0, 0), Eigen::Vector2d(0, r),
                                                    Eigen::Vector2d(0, -r), Eigen::Vector2d(r, 0),
                                                    Eigen::Vector2d(-r, 0)};
    Eigen::Vector3d best = dst.position;
    double best_gap = -1;
    for (const auto& offset : offsets) {
      const Eigen::Vector2d p = dst.position.head<2>() + offset;
      double gap = 1e9;
      for (std::size_t i = 0; i < scene.objects.size(); ++i) {
        const Object& o = scene.objects[i];
        if (static_cast<int>(i) == s || static_cast<int>(i) == t ||
            !dst.footprint_contains(o.position))
          continue;
        if (o.position.z() < dst.position.z()) continue;
        gap = std::min(gap, (o.position.head<2>() - p).norm());
      }
      if (gap > best_gap + 1e-9) {
        best_gap = gap;
        best.head<2>() = p;
      }
      if (gap >= 1e9) break;  // nothing on it: the centre is free
    }
    return best;
  }

  [[nodiscard]] Plan pick_and_place(const Env& env, const Goal& goal) const {
    const Scene& scene = env.scene();
    const Eigen::Vector3d tool = env.tool().translation;
    const int s = scene.find(goal.source);
    const Object& src = scene.objects[static_cast<std::size_t>(s)];
    const bool holding = scene.held.kind == Held::Kind::object && scene.held.index == s;
    if (scene.held.kind != Held::Kind::nothing && !holding)
      return {tool + Eigen::Vector3d(0, 0, 0.02), false};
    const int t = goal.target.empty() ? -1 : scene.find(goal.target);
    const double height = clearance(scene, s, goal.kind == Goal::Kind::on ? t : -1, holding);
    if (goal.kind == Goal::Kind::lift && holding) return {tool + Eigen::Vector3d(0, 0, 0.05), true};
    if (!holding) {
      const Eigen::Vector3d grasp = grasp_point(src);
      const bool missed = env.arm().width < src.grasp_width() - 0.002;  // closed past it: retry
      if (env.arm().closing && !missed && near(tool, grasp, 3))
        return {grasp, true};                                                 // keep closing
      if (env.arm().width < src.grasp_width() + 0.005) return {tool, false};  // open first
      const Eigen::Vector3d above(grasp.x(), grasp.y(), height);
      if ((tool.head<2>() - grasp.head<2>()).norm() > 2 * options_.tolerance)
        return {travel(tool, above, height), false};
      return {grasp, near(tool, grasp, 1.5)};
    }
    // Holding the source: where should the object go?
    Eigen::Vector3d place;
    if (goal.kind == Goal::Kind::on) {
      const Object& dst = scene.objects[static_cast<std::size_t>(t)];
      place = free_spot(scene, s, t);
      place.z() = (dst.support ? dst.rest_height() : dst.top()) + src.half_extents.z() + 0.01;
    } else {
      const Object& dst = scene.objects[static_cast<std::size_t>(t)];
      const Eigen::Vector3d start = env.initial_position(static_cast<std::size_t>(s));
      Eigen::Vector2d direction = start.head<2>() - dst.position.head<2>();
      direction.normalize();
      const double gap = src.half_diagonal() + dst.half_diagonal() + 0.03;
      place.head<2>() = dst.position.head<2>() + gap * direction;
      place.z() = scene.table_height + src.half_extents.z() + 0.01;
    }
    const Eigen::Vector3d tool_place = place - scene.held.offset;
    const Eigen::Vector3d above(tool_place.x(), tool_place.y(), height);
    if ((tool.head<2>() - tool_place.head<2>()).norm() > 2 * options_.tolerance) {
      return {travel(tool, above, height), true};
    }
    const bool releasing = !env.arm().closing && near(tool, tool_place, 3);
    return {tool_place, !(releasing || near(tool, tool_place, 1.5))};
  }

  [[nodiscard]] Plan drawer(const Env& env, const Goal& goal) const {
    const Scene& scene = env.scene();
    const Eigen::Vector3d tool = env.tool().translation;
    std::size_t index = 0;
    while (scene.drawers[index].name != goal.target) ++index;
    const Drawer& d = scene.drawers[index];
    const bool holding =
        scene.held.kind == Held::Kind::drawer && scene.held.index == static_cast<int>(index);
    const double aim = goal.kind == Goal::Kind::drawer_open ? goal.threshold + 0.07 : 0.0;
    if (holding) {
      const Eigen::Vector3d target = d.closed_handle + aim * d.axis;
      const bool releasing = !env.arm().closing && near(tool, target, 3);
      return {target, !(releasing || near(tool, target, 1.5))};
    }
    if (scene.held.kind != Held::Kind::nothing) return {tool, false};
    const Eigen::Vector3d handle = d.handle();
    const Eigen::Vector3d front = handle + 0.06 * d.axis;
    const Eigen::Vector3d rel = tool - handle;
    const double along = rel.dot(d.axis);
    const double off_axis = (rel - along * d.axis).norm();
    if (env.arm().closing && near(tool, handle, 3)) return {handle, true};
    if (env.arm().width < 0.03) return {tool + 0.02 * d.axis, false};
    if (off_axis > 2 * options_.tolerance || along < -options_.tolerance) return {front, false};
    return {handle, near(tool, handle, 1.5)};
  }

  [[nodiscard]] Plan press(const Env& env, const Goal& goal) const {
    const Scene& scene = env.scene();
    const Eigen::Vector3d tool = env.tool().translation;
    const Object& knob = scene.objects[static_cast<std::size_t>(scene.find(goal.source))];
    const Eigen::Vector3d top(knob.position.x(), knob.position.y(), knob.top());
    const double height = clearance(scene, scene.find(goal.source), -1, false);
    if ((tool.head<2>() - top.head<2>()).norm() > 2 * options_.tolerance) {
      return {travel(tool, {top.x(), top.y(), height}, height), true};
    }
    return {top, true};
  }

  [[nodiscard]] Plan next_waypoint(const Env& env) const {
    const auto& goals = env.variant().goals;
    for (std::size_t i = 0; i < goals.size(); ++i) {
      if (env.goal_holds(i)) continue;
      switch (goals[i].kind) {
        case Goal::Kind::on:
        case Goal::Kind::near:
          return pick_and_place(env, goals[i]);
        case Goal::Kind::lift:
          return pick_and_place(env, goals[i]);
        case Goal::Kind::drawer_open:
        case Goal::Kind::drawer_closed:
          return drawer(env, goals[i]);
        case Goal::Kind::switch_on:
          return press(env, goals[i]);
      }
    }
    // Every goal holds: open the gripper and rise a little.
    return {env.tool().translation + Eigen::Vector3d(0, 0, 0.01), false};
  }

  ExpertOptions options_;
};

}  // namespace lrft::sim
