// The embedded chains against the kinematic reference figures in data/robots (computed from the
// URDF / MJCF descriptions by data/robots/make_kinematics.py, with numpy's forward kinematics,
// independently of lrft::sim), the Jacobian against finite differences and against Ceres'
// automatic derivatives of the templated forward kinematics.
#include "lrft/sim/robot.hpp"
#include "lrft/sim/kinematics.hpp"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <lrft/core/json_io.hpp>
#include <lrft/core/rng.hpp>

#include "support/paths.hpp"

#include <map>
#include <string>
#include <vector>

namespace lrft::sim {
namespace {

// The reference figures of one robot: data/robots/<name>.json.
const nlohmann::json& reference(const Robot& robot) {
  static std::map<std::string, nlohmann::json> cache;
  auto it = cache.find(robot.name());
  if (it == cache.end()) {
    it = cache
             .emplace(robot.name(), core::read_json_file(testing_support::data_dir() / "robots" /
                                                         (robot.name() + ".json")))
             .first;
  }
  return it->second;
}

Eigen::Matrix3d matrix3(const nlohmann::json& row_major) {
  const auto v = row_major.get<std::vector<double>>();
  return Eigen::Matrix<double, 3, 3, Eigen::RowMajor>(v.data());
}

Eigen::Vector3d vector3(const nlohmann::json& values) {
  const auto v = values.get<std::vector<double>>();
  return {v.at(0), v.at(1), v.at(2)};
}

std::vector<double> random_q(const Robot& robot, core::Rng& rng) {
  std::vector<double> q(static_cast<std::size_t>(robot.dof()));
  for (int j = 0; j < robot.dof(); ++j)
    q[static_cast<std::size_t>(j)] = rng.uniform(robot.lower()[j], robot.upper()[j]);
  return q;
}

class RobotTest : public ::testing::TestWithParam<std::string> {
 protected:
  const Robot& robot() const { return *find_robot(GetParam()).value(); }
};

TEST_P(RobotTest, ChainMatchesTheDescriptionFile) {
  const auto& chain = reference(robot()).at("chain");
  ASSERT_EQ(chain.size(), robot().chain().size());
  EXPECT_EQ(reference(robot()).at("base_link").get<std::string>(), robot().chain().front().parent);
  int actuated = 0;
  for (std::size_t i = 0; i < chain.size(); ++i) {
    const auto& file = chain[i];
    const auto& mine = robot().chain()[i];
    const std::string type = file.at("type").get<std::string>();
    EXPECT_EQ(file.at("child").get<std::string>(), mine.child) << i;
    EXPECT_EQ(file.at("parent").get<std::string>(), mine.parent) << i;
    EXPECT_EQ(type == "fixed", mine.type == JointType::fixed) << mine.name;
    EXPECT_LT(
        (vector3(file.at("translation")) - Eigen::Vector3d(mine.xyz[0], mine.xyz[1], mine.xyz[2]))
            .norm(),
        1e-12)
        << mine.name;
    EXPECT_LT((matrix3(file.at("rotation")) - rpy_matrix(mine.rpy[0], mine.rpy[1], mine.rpy[2]))
                  .cwiseAbs()
                  .maxCoeff(),
              1e-9)
        << mine.name;
    if (mine.type == JointType::fixed) continue;
    EXPECT_EQ(type, mine.type == JointType::revolute ? "revolute" : "prismatic") << mine.name;
    EXPECT_EQ(file.at("name").get<std::string>(), mine.name);
    EXPECT_LT((vector3(file.at("axis")) - Eigen::Vector3d(mine.axis[0], mine.axis[1], mine.axis[2]))
                  .norm(),
              1e-12)
        << mine.name;
    ASSERT_FALSE(file.at("lower").is_null()) << mine.name;
    EXPECT_DOUBLE_EQ(file.at("lower").get<double>(), robot().lower()[actuated]) << mine.name;
    EXPECT_DOUBLE_EQ(file.at("upper").get<double>(), robot().upper()[actuated]) << mine.name;
    if (!file.at("velocity").is_null()) {  // the Panda's MJCF has no velocity limits
      EXPECT_DOUBLE_EQ(file.at("velocity").get<double>(), robot().velocity_limit()[actuated])
          << mine.name;
    }
    ++actuated;
  }
  EXPECT_EQ(actuated, robot().dof());
}

TEST_P(RobotTest, ForwardKinematicsOfEveryLinkMatchesTheFileAtRandomConfigurations) {
  const auto& samples = reference(robot()).at("samples");
  ASSERT_GE(samples.size(), 20U);
  std::vector<Pose<double>> poses(robot().frame_count());
  double worst = 0;
  for (const auto& sample : samples) {
    const auto q = sample.at("q").get<std::vector<double>>();
    const auto& frames = sample.at("frames");
    ASSERT_EQ(frames.size() + 1, poses.size());
    link_poses<double>(robot(), q, poses);
    for (std::size_t i = 0; i < frames.size(); ++i) {
      worst = std::max(
          worst,
          (poses[i + 1].translation - vector3(frames[i].at("translation"))).cwiseAbs().maxCoeff());
      worst = std::max(
          worst, (poses[i + 1].rotation - matrix3(frames[i].at("rotation"))).cwiseAbs().maxCoeff());
    }
    const auto tool = tool_pose<double>(robot(), q);
    EXPECT_LT((tool.translation - vector3(frames.back().at("translation"))).norm(), 1e-9);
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

TEST_P(RobotTest, HomeMatchesTheReferenceAndIsWithinLimits) {
  const auto& json = reference(robot());
  const auto home = json.at("home").get<std::vector<double>>();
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

TEST(Robots, HomeToolPositionsMatchTheReference) {
  // The tool position at home, rounded to the millimetre, as docs/sim.md gives it; the first
  // sample of data/robots/<robot>.json is the home pose, to full precision.
  for (const Robot* robot : {&widowx250(), &google_robot(), &franka_panda()}) {
    const auto& home = reference(*robot).at("samples").at(0);
    EXPECT_EQ(home.at("q").get<std::vector<double>>(),
              std::vector<double>(robot->home().begin(), robot->home().end()));
    const auto tool = tool_pose<double>(*robot, home.at("q").get<std::vector<double>>());
    EXPECT_LT((tool.translation - vector3(home.at("frames").back().at("translation"))).norm(), 1e-9)
        << robot->name();
  }
  const auto wx =
      tool_pose<double>(widowx250(), std::span<const double>(widowx250().home().data(), 6));
  EXPECT_NEAR(wx.translation.x(), 0.292, 1e-3);
  EXPECT_NEAR(wx.translation.y(), -0.006, 1e-3);
  EXPECT_NEAR(wx.translation.z(), 0.135, 1e-3);
  const auto gr =
      tool_pose<double>(google_robot(), std::span<const double>(google_robot().home().data(), 7));
  EXPECT_NEAR(gr.translation.x(), 0.439, 1e-3);
  EXPECT_NEAR(gr.translation.y(), -0.218, 1e-3);
  EXPECT_NEAR(gr.translation.z(), 0.962, 1e-3);
  const auto fp =
      tool_pose<double>(franka_panda(), std::span<const double>(franka_panda().home().data(), 7));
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
