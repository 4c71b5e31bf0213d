// The embedded chains against the description files (URDF for WidowX and Google Robot, the
// robosuite MJCF for the Panda), the Jacobian against finite differences and against Ceres'
// automatic derivatives of the templated forward kinematics.
#include "lrft/sim/kinematics.hpp"
#include "lrft/sim/robot.hpp"
#include "sim/description_reader.hpp"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <lrft/core/json_io.hpp>
#include <lrft/core/rng.hpp>

#include <string>
#include <vector>

namespace lrft::sim {
namespace {

const std::string kRobots = std::string(LRFT_SHARED_DIR) + "/robots/";

std::vector<testing::FileJoint> file_chain(const Robot& robot) {
  if (robot.name() == "widowx250") {
    return testing::urdf_chain(kRobots + "widowx/wx250s.urdf", "base_link", "ee_gripper_link");
  }
  if (robot.name() == "google_robot") {
    return testing::urdf_chain(kRobots + "google_robot/google_robot_meta_sim_fix_wheel_fix_fingertip.urdf",
                               "link_base", "link_gripper_tcp");
  }
  // robosuite attaches the gripper model's root body (right_gripper) to the arm's right_hand;
  // the tool frame is the site grip_site of body eef.
  std::vector<testing::FileJoint> chain;
  testing::mjcf_chain(kRobots + "panda/robosuite_v1.4.0/robot.xml", "link0", "right_hand", chain);
  testing::mjcf_chain(kRobots + "panda/robosuite_v1.4.0/panda_gripper.xml", "", "eef", chain);
  return chain;
}

std::vector<double> random_q(const Robot& robot, core::Rng& rng) {
  std::vector<double> q(static_cast<std::size_t>(robot.dof()));
  for (int j = 0; j < robot.dof(); ++j) q[static_cast<std::size_t>(j)] = rng.uniform(robot.lower()[j], robot.upper()[j]);
  return q;
}

class RobotTest : public ::testing::TestWithParam<std::string> {
 protected:
  const Robot& robot() const { return *find_robot(GetParam()).value(); }
};

TEST_P(RobotTest, ChainMatchesTheDescriptionFile) {
  const auto chain = file_chain(robot());
  ASSERT_EQ(chain.size(), robot().chain().size());
  int actuated = 0;
  for (std::size_t i = 0; i < chain.size(); ++i) {
    const auto& mine = robot().chain()[i];
    EXPECT_EQ(chain[i].child, mine.child) << i;
    EXPECT_EQ(chain[i].type == "fixed", mine.type == JointType::fixed) << mine.name;
    if (mine.type == JointType::fixed) continue;
    EXPECT_EQ(chain[i].name, mine.name);
    ASSERT_TRUE(chain[i].has_limits) << mine.name;
    EXPECT_DOUBLE_EQ(chain[i].lower, robot().lower()[actuated]) << mine.name;
    EXPECT_DOUBLE_EQ(chain[i].upper, robot().upper()[actuated]) << mine.name;
    if (robot().name() != "franka_panda") {  // the MJCF has no velocity limits
      EXPECT_DOUBLE_EQ(chain[i].velocity, robot().velocity_limit()[actuated]) << mine.name;
    }
    ++actuated;
  }
  EXPECT_EQ(actuated, robot().dof());
}

TEST_P(RobotTest, ForwardKinematicsOfEveryLinkMatchesTheFileAtRandomConfigurations) {
  const auto chain = file_chain(robot());
  core::Rng rng(7);
  std::vector<Pose<double>> poses(robot().frame_count());
  double worst = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const auto q = random_q(robot(), rng);
    const auto expected = testing::file_fk(chain, q);
    link_poses<double>(robot(), q, poses);
    for (std::size_t i = 0; i < expected.size(); ++i) {
      worst = std::max(worst, (poses[i + 1].translation - expected[i].translation()).cwiseAbs().maxCoeff());
      worst = std::max(worst, (poses[i + 1].rotation - expected[i].rotation()).cwiseAbs().maxCoeff());
    }
    const auto tool = tool_pose<double>(robot(), q);
    EXPECT_LT((tool.translation - expected.back().translation()).norm(), 1e-9);
  }
  EXPECT_LT(worst, 1e-9);
}

TEST_P(RobotTest, JacobianMatchesFiniteDifferences) {
  core::Rng rng(11);
  for (int trial = 0; trial < 50; ++trial) {
    const auto q = random_q(robot(), rng);
    Jacobian J;
    const auto pose = tool_pose_and_jacobian(robot(), q, &J);
    EXPECT_LT((pose.translation - tool_pose<double>(robot(), q).translation).norm(), 1e-15);
    const double h = 1e-6;
    for (int j = 0; j < robot().dof(); ++j) {
      auto qp = q, qm = q;
      qp[static_cast<std::size_t>(j)] += h;
      qm[static_cast<std::size_t>(j)] -= h;
      const auto plus = tool_pose<double>(robot(), qp), minus = tool_pose<double>(robot(), qm);
      const Eigen::Vector3d dp = (plus.translation - minus.translation) / (2 * h);
      const Eigen::Vector3d dw = rotation_log(plus.rotation * minus.rotation.transpose()) / (2 * h);
      EXPECT_LT((J.col(j).head<3>() - dp).norm(), 1e-7) << "joint " << j;
      EXPECT_LT((J.col(j).tail<3>() - dw).norm(), 1e-7) << "joint " << j;
    }
  }
}

TEST_P(RobotTest, JetForwardKinematicsGivesTheJacobiansPositionRows) {
  using Jet = ceres::Jet<double, kMaxDof>;
  core::Rng rng(3);
  const auto q = random_q(robot(), rng);
  std::vector<Jet> qj(q.size());
  for (std::size_t j = 0; j < q.size(); ++j) qj[j] = Jet(q[j], static_cast<int>(j));
  const auto pose = tool_pose<Jet>(robot(), qj);
  Jacobian J;
  const auto reference = tool_pose_and_jacobian(robot(), q, &J);
  for (int r = 0; r < 3; ++r) {
    EXPECT_NEAR(pose.translation[r].a, reference.translation[r], 1e-12);
    for (int j = 0; j < robot().dof(); ++j) EXPECT_NEAR(pose.translation[r].v[j], J(r, j), 1e-12);
  }
}

TEST_P(RobotTest, FloatForwardKinematicsAgreesWithDouble) {
  core::Rng rng(5);
  const auto q = random_q(robot(), rng);
  std::vector<float> qf(q.begin(), q.end());
  const auto single = tool_pose<float>(robot(), qf);
  const auto reference = tool_pose<double>(robot(), q);
  EXPECT_LT((single.translation.cast<double>() - reference.translation).norm(), 1e-5);
}

TEST_P(RobotTest, HomeMatchesChainJsonAndIsWithinLimits) {
  const auto json = core::read_json_file(kRobots + (robot().name() == "widowx250"      ? "widowx"
                                                    : robot().name() == "google_robot" ? "google_robot"
                                                                                       : "panda") +
                                         "/chain.json");
  const auto home = json.at("home").at("q").get<std::vector<double>>();
  ASSERT_EQ(home.size(), static_cast<std::size_t>(robot().dof()));
  const auto names = json.at("arm_joint_names").get<std::vector<std::string>>();
  EXPECT_EQ(names, robot().joint_names());
  for (int j = 0; j < robot().dof(); ++j) {
    EXPECT_DOUBLE_EQ(home[static_cast<std::size_t>(j)], robot().home()[j]);
    EXPECT_GE(robot().home()[j], robot().lower()[j]);
    EXPECT_LE(robot().home()[j], robot().upper()[j]);
    EXPECT_GT(robot().velocity_limit()[j], 0);
  }
}

TEST_P(RobotTest, WrongJointCountIsAnError) {
  std::vector<double> q(static_cast<std::size_t>(robot().dof() + 1), 0.0);
  EXPECT_THROW((void)tool_pose<double>(robot(), q), core::InvalidArgument);
  q.resize(2);
  EXPECT_THROW((void)tool_pose_and_jacobian(robot(), q, nullptr), core::InvalidArgument);
  std::vector<Pose<double>> too_few(2);
  q.resize(static_cast<std::size_t>(robot().dof()));
  EXPECT_THROW(link_poses<double>(robot(), q, too_few), core::InvalidArgument);
}

INSTANTIATE_TEST_SUITE_P(Robots, RobotTest,
                         ::testing::Values("widowx250", "google_robot", "franka_panda"));

TEST(Robots, HomeToolPositionsMatchFactsMd) {
  // FACTS.md section 2 ("Home TCP (our FK)") lists the tool position at home for each robot.
  const auto wx = tool_pose<double>(widowx250(), std::span<const double>(widowx250().home().data(), 6));
  EXPECT_NEAR(wx.translation.x(), 0.292, 1e-3);
  EXPECT_NEAR(wx.translation.y(), -0.006, 1e-3);
  EXPECT_NEAR(wx.translation.z(), 0.135, 1e-3);
  const auto gr = tool_pose<double>(google_robot(), std::span<const double>(google_robot().home().data(), 7));
  EXPECT_NEAR(gr.translation.x(), 0.439, 1e-3);
  EXPECT_NEAR(gr.translation.y(), -0.218, 1e-3);
  EXPECT_NEAR(gr.translation.z(), 0.962, 1e-3);
  const auto fp = tool_pose<double>(franka_panda(), std::span<const double>(franka_panda().home().data(), 7));
  EXPECT_NEAR(fp.translation.x(), 0.452, 1e-3);
  EXPECT_NEAR(fp.translation.y(), 0.0, 1e-3);
  EXPECT_NEAR(fp.translation.z(), 0.261, 1e-3);
}

TEST(Robots, UnknownRobotNameIsAnError) {
  const auto robot = find_robot("ur5");
  ASSERT_FALSE(robot.has_value());
  EXPECT_EQ(robot.error().code, core::Errc::invalid_argument);
  EXPECT_NE(robot.error().message.find("widowx250"), std::string::npos);
}

TEST(Rotations, AxisAngleLogInvertsExp) {
  core::Rng rng(1);
  for (int i = 0; i < 100; ++i) {
    Eigen::Vector3d w(rng.normal(), rng.normal(), rng.normal());
    if (w.norm() > 3.0) w *= 3.0 / w.norm();
    EXPECT_LT((rotation_log(axis_angle_matrix<double>(w)) - w).norm(), 1e-9);
    const Eigen::Vector3d rpy(rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3));
    EXPECT_LT((rotation_rpy(rpy_matrix(rpy.x(), rpy.y(), rpy.z())) - rpy).norm(), 1e-9);
  }
}

}  // namespace
}  // namespace lrft::sim
