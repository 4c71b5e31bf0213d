// Action conventions of the three robots (docs/sim.md, "Action conventions") executed
// kinematically.
#include "lrft/sim/control.hpp"

#include <gtest/gtest.h>

#include <array>
#include <limits>

namespace lrft::sim {
namespace {

Pose<double> tool_of(const Robot& robot, const ArmState& state) {
  return tool_pose<double>(robot, {state.q.data(), static_cast<std::size_t>(state.q.size())});
}

// Runs `steps` copies of an action and returns the tool displacement.
Eigen::Vector3d displacement(const Robot& robot, std::array<double, 7> action, int steps = 1) {
  const auto spec = control_spec(robot);
  ArmState state = home_state(robot);
  const auto before = tool_of(robot, state);
  for (int i = 0; i < steps; ++i)
    EXPECT_TRUE(apply_ee_action(robot, spec, state, action).has_value());
  return tool_of(robot, state).translation - before.translation;
}

TEST(Control, RatesFollowFactsMd) {
  EXPECT_DOUBLE_EQ(control_spec(widowx250()).rate_hz, 5.0);
  EXPECT_DOUBLE_EQ(control_spec(google_robot()).rate_hz, 3.0);
  EXPECT_DOUBLE_EQ(control_spec(franka_panda()).rate_hz, 20.0);
}

TEST(Control, WidowXTranslationIsInBaseAxesAndClippedTo5cm) {
  const auto small = displacement(widowx250(), {0.02, 0.0, 0.0, 0, 0, 0, 1});
  EXPECT_NEAR(small.x(), 0.02, 2e-3);
  EXPECT_NEAR(small.y(), 0.0, 2e-3);
  const auto clipped = displacement(widowx250(), {0.0, 0.0, 0.3, 0, 0, 0, 1});
  EXPECT_NEAR(clipped.z(), 0.05, 3e-3);
}

TEST(Control, FrankaActionsAreScaledTo5cmAnd05Rad) {
  // a = 0.5 -> 0.025 m; a = 3 is clipped to 1 -> 0.05 m.
  EXPECT_NEAR(displacement(franka_panda(), {0.5, 0, 0, 0, 0, 0, -1}).x(), 0.025, 1e-3);
  EXPECT_NEAR(displacement(franka_panda(), {0, 3.0, 0, 0, 0, 0, -1}).y(), 0.05, 2e-3);
  const auto spec = control_spec(franka_panda());
  ArmState state = home_state(franka_panda());
  const auto before = tool_of(franka_panda(), state);
  ASSERT_TRUE(
      apply_ee_action(franka_panda(), spec, state, std::array<double, 7>{0, 0, 0, 0, 0, 0.2, -1})
          .has_value());
  const auto after = tool_of(franka_panda(), state);
  // R_goal = exp(0.5 a) R: a rotation of 0.1 rad about the base z axis.
  const Eigen::Vector3d w = rotation_log(after.rotation * before.rotation.transpose());
  EXPECT_NEAR(w.z(), 0.1, 2e-3);
  EXPECT_NEAR(w.head<2>().norm(), 0.0, 2e-3);
  EXPECT_NEAR((after.translation - before.translation).norm(), 0.0, 1e-3);  // about the tool point
}

TEST(Control, WidowXRotationIsRollPitchYawAboutTheToolPoint) {
  const auto spec = control_spec(widowx250());
  ArmState state = home_state(widowx250());
  const auto before = tool_of(widowx250(), state);
  ASSERT_TRUE(
      apply_ee_action(widowx250(), spec, state, std::array<double, 7>{0, 0, 0, 0, 0, 0.6, 1})
          .has_value());
  const auto after = tool_of(widowx250(), state);
  // yaw 0.6 is clipped to 0.25 rad.
  const Eigen::Vector3d w = rotation_log(after.rotation * before.rotation.transpose());
  EXPECT_NEAR(w.z(), 0.25, 5e-3);
  EXPECT_NEAR((after.translation - before.translation).norm(), 0.0, 2e-3);
}

TEST(Control, JointMotionIsClippedToVelocityLimits) {
  for (const Robot* robot : {&widowx250(), &google_robot(), &franka_panda()}) {
    const auto spec = control_spec(*robot);
    ArmState state = home_state(*robot);
    std::vector<double> action(static_cast<std::size_t>(robot->dof()) + 1);
    for (int j = 0; j < robot->dof(); ++j) action[static_cast<std::size_t>(j)] = robot->upper()[j];
    action.back() = 0;
    const JointVector before = state.q;
    ASSERT_TRUE(apply_joint_action(*robot, spec, state, action).has_value());
    for (int j = 0; j < robot->dof(); ++j) {
      const double limit = robot->velocity_limit()[j] / spec.rate_hz;
      EXPECT_LE(std::abs(state.q[j] - before[j]), limit + 1e-12) << robot->name() << " joint " << j;
      EXPECT_LE(state.q[j], robot->upper()[j]);
    }
    // A large end-effector jump is also limited per joint.
    ArmState ee = home_state(*robot);
    const JointVector start = ee.q;
    ASSERT_TRUE(apply_ee_action(*robot, spec, ee,
                                std::array<double, 7>{0.05, 0.05, -0.05, 0.2, 0.2, 0.2, 0})
                    .has_value());
    for (int j = 0; j < robot->dof(); ++j) {
      EXPECT_LE(std::abs(ee.q[j] - start[j]), robot->velocity_limit()[j] / spec.rate_hz + 1e-12);
    }
  }
}

TEST(Control, GripperConventions) {
  // WidowX: absolute, 1 = open, 0 = closed.
  {
    const auto spec = control_spec(widowx250());
    ArmState s = home_state(widowx250());
    EXPECT_DOUBLE_EQ(s.width, widowx250().gripper().max_width);
    ASSERT_TRUE(apply_ee_action(widowx250(), spec, s, std::array<double, 7>{0, 0, 0, 0, 0, 0, 0.0})
                    .has_value());
    EXPECT_DOUBLE_EQ(s.width, widowx250().gripper().min_width);
    ASSERT_TRUE(apply_ee_action(widowx250(), spec, s, std::array<double, 7>{0, 0, 0, 0, 0, 0, 0.5})
                    .has_value());
    EXPECT_NEAR(s.width, 0.5 * widowx250().gripper().max_width, 1e-12);
  }
  // Google Robot: relative closedness, +1 = close, 0 keeps it, -1 opens.
  {
    const auto spec = control_spec(google_robot());
    ArmState s = home_state(google_robot());
    ASSERT_TRUE(
        apply_ee_action(google_robot(), spec, s, std::array<double, 7>{0, 0, 0, 0, 0, 0, 0.5})
            .has_value());
    const double half = s.gripper_command;
    EXPECT_NEAR(half, 0.5 * 1.31 / 1.3, 1e-12);
    ASSERT_TRUE(
        apply_ee_action(google_robot(), spec, s, std::array<double, 7>{0, 0, 0, 0, 0, 0, 0.0})
            .has_value());
    EXPECT_DOUBLE_EQ(s.gripper_command, half);
    ASSERT_TRUE(
        apply_ee_action(google_robot(), spec, s, std::array<double, 7>{0, 0, 0, 0, 0, 0, -1.0})
            .has_value());
    EXPECT_DOUBLE_EQ(s.gripper_command, 0.0);
  }
  // Panda: -1 = open, +1 = close, the command moving 0.25 per 20 Hz step.
  {
    const auto spec = control_spec(franka_panda());
    ArmState s = home_state(franka_panda());
    const double open = s.width;
    for (int i = 0; i < 8; ++i) {
      ASSERT_TRUE(
          apply_ee_action(franka_panda(), spec, s, std::array<double, 7>{0, 0, 0, 0, 0, 0, 1.0})
              .has_value());
    }
    EXPECT_DOUBLE_EQ(s.gripper_command, 1.0);
    EXPECT_LT(s.width, open);
    EXPECT_NEAR(s.width, franka_panda().gripper().min_width, 1e-12);
  }
}

TEST(Control, BadActionsAreErrorsAndLeaveTheArmAlone) {
  for (const Robot* robot : {&widowx250(), &google_robot(), &franka_panda()}) {
    const auto spec = control_spec(*robot);
    ArmState state = home_state(*robot);
    const JointVector before = state.q;
    const std::array<double, 6> short_action{};
    auto r = apply_ee_action(*robot, spec, state, short_action);
    ASSERT_FALSE(r.has_value());
    EXPECT_EQ(r.error().code, core::Errc::shape_mismatch);
    std::array<double, 7> nan_action{0, 0, std::numeric_limits<double>::quiet_NaN(), 0, 0, 0, 0};
    r = apply_ee_action(*robot, spec, state, nan_action);
    ASSERT_FALSE(r.has_value());
    EXPECT_EQ(r.error().code, core::Errc::non_finite);
    std::vector<double> joints(static_cast<std::size_t>(robot->dof()),
                               0.0);  // gripper entry missing
    auto j = apply_joint_action(*robot, spec, state, joints);
    EXPECT_EQ(j.error().code, core::Errc::shape_mismatch);
    joints.push_back(std::numeric_limits<double>::infinity());
    j = apply_joint_action(*robot, spec, state, joints);
    EXPECT_EQ(j.error().code, core::Errc::non_finite);
    EXPECT_EQ(state.q, before);
  }
}

TEST(Control, NormalizeActionMapsBoundsToOne) {
  const auto wx = normalize_action(control_spec(widowx250()),
                                   std::array<double, 7>{0.05, -0.025, 0.1, 0.25, 0, -0.5, 1});
  EXPECT_DOUBLE_EQ(wx[0], 1.0);
  EXPECT_DOUBLE_EQ(wx[1], -0.5);
  EXPECT_DOUBLE_EQ(wx[2], 1.0);
  EXPECT_DOUBLE_EQ(wx[3], 1.0);
  EXPECT_DOUBLE_EQ(wx[5], -1.0);
  EXPECT_DOUBLE_EQ(wx[6], 1.0);
  const auto fp = normalize_action(control_spec(franka_panda()),
                                   std::array<double, 7>{0.3, 0, 0, 0, -0.7, 0, 1});
  EXPECT_DOUBLE_EQ(fp[0], 0.3);
  EXPECT_DOUBLE_EQ(fp[4], -0.7);
}

TEST(Control, AReachableTargetIsReportedReached) {
  for (const Robot* robot : {&widowx250(), &google_robot(), &franka_panda()}) {
    const auto spec = control_spec(*robot);
    ArmState state = home_state(*robot);
    const double small = 0.2 * spec.translation_bound / spec.translation_scale;
    auto r = apply_ee_action(*robot, spec, state, std::array<double, 7>{small, 0, 0, 0, 0, 0, 0});
    ASSERT_TRUE(r.has_value());
    EXPECT_TRUE(r.value().reached) << robot->name();
    EXPECT_LT(r.value().position_error, 1e-4) << robot->name();
    EXPECT_LT(r.value().rotation_error, 1e-3) << robot->name();
  }
}

// Pushing the tool straight up leaves the workspace: from then on every step reports the target
// unreachable and leaves every joint exactly where it was, while the gripper still obeys.
TEST(Control, AnUnreachableTargetLeavesTheArmWhereItIs) {
  for (const Robot* robot : {&widowx250(), &google_robot(), &franka_panda()}) {
    const auto spec = control_spec(*robot);
    ArmState state = home_state(*robot);
    const double up = spec.translation_bound / spec.translation_scale;  // the largest step
    const bool absolute = spec.gripper == ControlSpec::Gripper::absolute_open_is_one;
    const double open = absolute ? 1.0 : -1.0;
    const double close = absolute ? 0.0 : 1.0;
    int steps = 0;
    core::Result<EeStep> r = EeStep{};
    for (; steps < 200; ++steps) {
      r = apply_ee_action(*robot, spec, state, std::array<double, 7>{0, 0, up, 0, 0, 0, open});
      ASSERT_TRUE(r.has_value());
      if (!r.value().reached) break;
    }
    ASSERT_LT(steps, 200) << robot->name() << " never left its workspace";
    EXPECT_GT(r.value().position_error, TrackingOptions{}.position_tolerance);
    const JointVector frozen = state.q;
    const double width = state.width;
    for (int i = 0; i < 5; ++i) {
      r = apply_ee_action(*robot, spec, state, std::array<double, 7>{0, 0, up, 0, 0, 0, close});
      ASSERT_TRUE(r.has_value());
      EXPECT_FALSE(r.value().reached) << robot->name();
    }
    EXPECT_EQ(state.q, frozen) << robot->name();
    EXPECT_LT(state.width, width) << robot->name() << ": the gripper must still close";
  }
}

}  // namespace
}  // namespace lrft::sim
