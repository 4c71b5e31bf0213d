#pragma once
/// \file
/// Action interfaces of the three robots, as their datasets and benchmarks define them
/// (SimplerEnv and bridge_data_robot for the WidowX, SimplerEnv for the Google Robot, LIBERO's
/// robosuite v1.4.0 OSC_POSE controller for the Panda; docs/sim.md), executed kinematically: an
/// end-effector delta-pose action sets a tool target, damped least squares moves the joints toward
/// it, and the joint motion of one control period is clipped to the velocity limits and the joints
/// to their position limits. A target the arm cannot reach (outside the workspace, or past a joint
/// limit) leaves the joints where they are and is reported (EeStep::reached); the gripper still
/// acts.
///
/// | robot        | rate | translation              | rotation                               |
/// gripper                       |
/// |--------------|------|--------------------------|----------------------------------------|-------------------------------|
/// | widowx250    | 5 Hz | dxyz m, clipped +-0.05   | d(roll,pitch,yaw), clipped +-0.25 rad; R* =
/// Rpy(d) R | absolute, 1 = open, 0 = closed | | google_robot | 3 Hz | dxyz m                   |
/// axis-angle w; R* = exp(w) R            | relative closedness, +1 = close | | franka_panda | 20
/// Hz| a in [-1,1] * 0.05 m     | a in [-1,1] * 0.5 rad axis-angle; R* = exp(w) R | -1 = open, +1 =
/// close        |
///
/// All in base axes, rotations about the tool point. Sources: WidowX robot_base_env.py /
/// action2transform_local (bridge_data_robot); Google
/// arm_pd_ee_delta_pose_align_interpolate_by_planner and
/// gripper_pd_joint_target_delta_pos_interpolate_by_planner (x1.31 rad over a 1.3 rad range,
/// SimplerEnv / ManiSkill2_real2sim); Panda osc_pose.json output_max and
/// robosuite set_goal_orientation, PandaGripper.format_action (command moves 0.01 per 500 Hz
/// control call toward the action's sign, i.e. 0.25 per 20 Hz step).
#include "lrft/core/result.hpp"
#include "lrft/sim/kinematics.hpp"
#include "lrft/sim/robot.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <span>
#include <string>

namespace lrft::sim {

/// Size of an end-effector delta-pose action: 3 translation, 3 rotation, 1 gripper.
inline constexpr std::size_t kEeActionDim = 7;

/// How a robot's action is read.
struct ControlSpec {
  /// How the three rotation entries of an action are read.
  enum class Rotation { rpy, axis_angle };
  /// How the gripper entry is read.
  enum class Gripper {
    absolute_open_is_one,    ///< WidowX: target opening fraction, 1 = open, 0 = closed.
    relative_close_is_plus,  ///< Google Robot: closedness += 1.31 / 1.3 * a, +1 = close.
    command_close_is_plus,   ///< Panda: internal command moves 0.25 toward sign(a).
  };
  double rate_hz = 5;                               ///< Control rate (steps per second).
  Rotation rotation = Rotation::rpy;                ///< Rotation encoding.
  Gripper gripper = Gripper::absolute_open_is_one;  ///< Gripper encoding.
  double input_clip = 0;         ///< Clip of the raw pose entries before scaling (0 = none).
  double translation_scale = 1;  ///< Metres per unit of the translation entries.
  double rotation_scale = 1;     ///< Radians per unit of the rotation entries.
  double translation_clip = 0;  ///< Clip of each translation component after scaling, m (0 = none).
  double rotation_clip = 0;     ///< Clip of each rotation component after scaling, rad (0 = none).
  double translation_bound = 0.05;  ///< Magnitude that normalize_action maps to 1, m.
  double rotation_bound = 0.25;     ///< Magnitude that normalize_action maps to 1, rad.
};

/// The control conventions of `robot` (by name; see the table in this header).
[[nodiscard]] inline ControlSpec control_spec(const Robot& robot) {
  ControlSpec spec;
  spec.rate_hz = robot.control_rate_hz();
  if (robot.name() == "widowx250") {
    spec.translation_clip = 0.05;
    spec.rotation_clip = 0.25;
  } else if (robot.name() == "google_robot") {
    spec.rotation = ControlSpec::Rotation::axis_angle;
    spec.gripper = ControlSpec::Gripper::relative_close_is_plus;
    spec.translation_bound = 0.05;
    spec.rotation_bound = 0.25;
  } else {
    spec.rotation = ControlSpec::Rotation::axis_angle;
    spec.gripper = ControlSpec::Gripper::command_close_is_plus;
    spec.input_clip = 1.0;
    spec.translation_scale = 0.05;
    spec.rotation_scale = 0.5;
    spec.translation_bound = 0.05;
    spec.rotation_bound = 0.5;
  }
  return spec;
}

/// The arm's state between control steps.
struct ArmState {
  JointVector q;               ///< Actuated joint positions.
  double width = 0;            ///< Gripper opening between the pads, m.
  double gripper_command = 0;  ///< Internal gripper state (target fraction / closedness / command).
  double min_width = 0;        ///< Narrowest the fingers can close now (a held object's width).
  bool closing = false;        ///< Whether the last gripper action asked to close.
};

/// The arm at the robot's home pose with the gripper open.
[[nodiscard]] inline ArmState home_state(const Robot& robot) {
  ArmState state;
  state.q = robot.home();
  state.width = robot.gripper().max_width;
  state.min_width = robot.gripper().min_width;
  const auto spec = control_spec(robot);
  state.gripper_command = spec.gripper == ControlSpec::Gripper::absolute_open_is_one     ? 1.0
                          : spec.gripper == ControlSpec::Gripper::relative_close_is_plus ? 0.0
                                                                                         : -1.0;
  return state;
}

namespace detail {
inline core::Result<void> check_action(std::span<const double> action, std::size_t expected,
                                       const char* what) {
  if (action.size() != expected) {
    return core::fail(core::Errc::shape_mismatch,
                      std::string(what) + " has " + std::to_string(action.size()) +
                          " entries, expected " + std::to_string(expected));
  }
  for (std::size_t i = 0; i < action.size(); ++i) {
    if (!std::isfinite(action[i])) {
      return core::fail(core::Errc::non_finite,
                        std::string(what) + " entry " + std::to_string(i) + " is not finite");
    }
  }
  return core::ok();
}

/// Moves the joints toward `goal`, at most velocity * dt each, within the position limits.
inline void move_joints_toward(const Robot& robot, ArmState& state, const JointVector& goal,
                               double dt) {
  const auto lower = robot.lower(), upper = robot.upper(), velocity = robot.velocity_limit();
  for (Eigen::Index j = 0; j < state.q.size(); ++j) {
    const double step = std::clamp(goal[j] - state.q[j], -velocity[j] * dt, velocity[j] * dt);
    state.q[j] = std::clamp(state.q[j] + step, lower[j], upper[j]);
  }
}

/// Updates the internal gripper state from a gripper action entry (see ControlSpec::Gripper).
inline void command_gripper(const ControlSpec& spec, ArmState& state, double a) {
  switch (spec.gripper) {
    case ControlSpec::Gripper::absolute_open_is_one:
      state.gripper_command = std::clamp(a, 0.0, 1.0);
      state.closing = a < 0.5;
      break;
    case ControlSpec::Gripper::relative_close_is_plus:
      if (a != 0) state.closing = a > 0;
      state.gripper_command =
          std::clamp(state.gripper_command + std::clamp(a, -1.0, 1.0) * 1.31 / 1.3, 0.0, 1.0);
      break;
    case ControlSpec::Gripper::command_close_is_plus: {
      const double sign = a > 0 ? 1.0 : (a < 0 ? -1.0 : 0.0);
      if (a != 0) state.closing = a > 0;
      state.gripper_command = std::clamp(state.gripper_command + 0.25 * sign, -1.0, 1.0);
      break;
    }
  }
}

/// The opening the gripper is commanded to, before any held object stops the fingers.
inline double gripper_target_width(const Robot& robot, const ControlSpec& spec,
                                   const ArmState& state) {
  const auto& g = robot.gripper();
  double fraction = 1.0;  // of the full opening
  switch (spec.gripper) {
    case ControlSpec::Gripper::absolute_open_is_one:
      fraction = state.gripper_command;
      break;
    case ControlSpec::Gripper::relative_close_is_plus:
      fraction = 1.0 - state.gripper_command;
      break;
    case ControlSpec::Gripper::command_close_is_plus:
      fraction = (1.0 - state.gripper_command) / 2;
      break;
  }
  return g.min_width + fraction * (g.max_width - g.min_width);
}

/// Moves the fingers toward the commanded opening at the gripper's speed.
inline void move_gripper(const Robot& robot, const ControlSpec& spec, ArmState& state, double dt) {
  const auto& g = robot.gripper();
  const double target = std::max(state.min_width, gripper_target_width(robot, spec, state));
  const double step = g.speed * dt;
  state.width = std::clamp(target, state.width - step, state.width + step);
  state.width = std::clamp(state.width, std::max(g.min_width, state.min_width), g.max_width);
}
}  // namespace detail

/// The tool target of an end-effector delta-pose action from the current tool pose
/// (translation and rotation entries only; the gripper entry is ignored here).
[[nodiscard]] inline Pose<double> ee_target(const ControlSpec& spec, const Pose<double>& tool,
                                            std::span<const double> action) {
  auto entry = [&](std::size_t i) {
    return spec.input_clip > 0 ? std::clamp(action[i], -spec.input_clip, spec.input_clip)
                               : action[i];
  };
  Eigen::Vector3d dp, dr;
  for (int i = 0; i < 3; ++i) {
    dp[i] = entry(static_cast<std::size_t>(i)) * spec.translation_scale;
    dr[i] = entry(static_cast<std::size_t>(i) + 3) * spec.rotation_scale;
    if (spec.translation_clip > 0)
      dp[i] = std::clamp(dp[i], -spec.translation_clip, spec.translation_clip);
    if (spec.rotation_clip > 0) dr[i] = std::clamp(dr[i], -spec.rotation_clip, spec.rotation_clip);
  }
  const Eigen::Matrix3d delta = spec.rotation == ControlSpec::Rotation::rpy
                                    ? rpy_matrix(dr.x(), dr.y(), dr.z())
                                    : axis_angle_matrix<double>(dr);
  Pose<double> target;
  target.translation = tool.translation + dp;
  target.rotation = delta * tool.rotation;
  return target;
}

/// How the environments track an end-effector target in one control period.
struct TrackingOptions {
  DlsOptions dls{8, 0.03};  ///< The per-step damped-least-squares solve (few iterations).
  int retry_iterations =
      64;  ///< Iterations of a second solve when the first falls short (0: none).
  double position_tolerance =
      2e-3;  ///< A target farther than this from the solution is unreachable, m.
  double rotation_tolerance = 2e-2;  ///< Or whose rotation differs by more than this, rad.
};

/// What executing one end-effector action did.
struct EeStep {
  bool reached = true;        ///< Whether the joints moved toward a solution of the pose target.
  double position_error = 0;  ///< Distance from the target to the solution's tool position, m.
  double rotation_error = 0;  ///< Angle between the target and the solution's tool rotation, rad.
};

/// Executes one end-effector delta-pose action (kEeActionDim entries, the robot's convention)
/// for one control period. Damped least squares solves for the target from the current joints
/// (and, when that falls short, once more with options.retry_iterations); when even that
/// solution misses the target by more than the tolerances, the target is unreachable: the
/// joints stay where they are, the gripper still acts, and the result says so. Fails with
/// shape_mismatch or non_finite, leaving `state` unchanged.
inline core::Result<EeStep> apply_ee_action(const Robot& robot, const ControlSpec& spec,
                                            ArmState& state, std::span<const double> action,
                                            const TrackingOptions& options = {}) {
  if (auto checked = detail::check_action(action, kEeActionDim, "end-effector action"); !checked) {
    return core::Failure{checked.error()};
  }
  const Pose<double> tool =
      tool_pose<double>(robot, {state.q.data(), static_cast<std::size_t>(state.q.size())});
  const Pose<double> target = ee_target(spec, tool, action);
  auto solve = [&](JointVector& goal, const DlsOptions& dls) {
    goal = state.q;
    const DlsResult e = solve_dls(robot, target, goal, dls);
    return EeStep{e.position_error <= options.position_tolerance &&
                      e.rotation_error <= options.rotation_tolerance,
                  e.position_error, e.rotation_error};
  };
  JointVector goal;
  EeStep result = solve(goal, options.dls);
  if (!result.reached && options.retry_iterations > options.dls.max_iterations) {
    DlsOptions longer = options.dls;
    longer.max_iterations = options.retry_iterations;
    result = solve(goal, longer);
  }
  const double dt = 1.0 / spec.rate_hz;
  if (result.reached) detail::move_joints_toward(robot, state, goal, dt);
  detail::command_gripper(spec, state, action[6]);
  detail::move_gripper(robot, spec, state, dt);
  return result;
}

/// Executes one joint-position action: dof() joint targets then the gripper entry (read as in
/// the end-effector action). Fails with shape_mismatch or non_finite, leaving `state` unchanged.
inline core::Result<void> apply_joint_action(const Robot& robot, const ControlSpec& spec,
                                             ArmState& state, std::span<const double> action) {
  const auto dof = static_cast<std::size_t>(robot.dof());
  if (auto checked = detail::check_action(action, dof + 1, "joint-position action"); !checked) {
    return checked;
  }
  JointVector goal(robot.dof());
  for (std::size_t j = 0; j < dof; ++j) goal[static_cast<Eigen::Index>(j)] = action[j];
  const double dt = 1.0 / spec.rate_hz;
  detail::move_joints_toward(robot, state, goal, dt);
  detail::command_gripper(spec, state, action[dof]);
  detail::move_gripper(robot, spec, state, dt);
  return core::ok();
}

/// An action mapped to [-1, 1] per entry for training: pose entries divided by the
/// convention's bounds (translation_bound, rotation_bound, after scaling), gripper as
/// 2 g - 1 for the WidowX (1 = open) and unchanged for the others. Entries are clipped to [-1, 1].
[[nodiscard]] inline std::array<double, kEeActionDim> normalize_action(
    const ControlSpec& spec, std::span<const double> action) {
  std::array<double, kEeActionDim> out{};
  for (std::size_t i = 0; i < 6 && i < action.size(); ++i) {
    double v =
        spec.input_clip > 0 ? std::clamp(action[i], -spec.input_clip, spec.input_clip) : action[i];
    v *= i < 3 ? spec.translation_scale / spec.translation_bound
               : spec.rotation_scale / spec.rotation_bound;
    out[i] = std::clamp(v, -1.0, 1.0);
  }
  if (action.size() >= kEeActionDim) {
    out[6] =
        spec.gripper == ControlSpec::Gripper::absolute_open_is_one ? 2 * action[6] - 1 : action[6];
    out[6] = std::clamp(out[6], -1.0, 1.0);
  }
  return out;
}

}  // namespace lrft::sim
