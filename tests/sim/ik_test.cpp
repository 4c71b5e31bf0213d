// Inverse kinematics: round trips of reachable poses (from a perturbed warm start), unreachable
// targets fail and leave the configuration alone, bad inputs are errors.
#include "lrft/sim/ik.hpp"

#include <gtest/gtest.h>

#include <lrft/core/rng.hpp>

#include <limits>
#include <vector>

namespace lrft::sim {
namespace {

class IkTest : public ::testing::TestWithParam<std::string> {
 protected:
  const Robot& robot() const { return *find_robot(GetParam()).value(); }
};

TEST_P(IkTest, ReachablePosesRoundTrip) {
  core::Rng rng(21);
  int solved = 0;
  const int trials = 40;
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<double> q(static_cast<std::size_t>(robot().dof())), seed(q.size());
    for (int j = 0; j < robot().dof(); ++j) {
      // Stay near home so that the warm start is in the same solution branch.
      const double span = 0.4;
      const double lo = std::max(robot().lower()[j], robot().home()[j] - span);
      const double hi = std::min(robot().upper()[j], robot().home()[j] + span);
      q[static_cast<std::size_t>(j)] = rng.uniform(lo, hi);
      seed[static_cast<std::size_t>(j)] =
          std::clamp(q[static_cast<std::size_t>(j)] + rng.uniform(-0.15, 0.15), robot().lower()[j],
                     robot().upper()[j]);
    }
    const auto target = tool_pose<double>(robot(), q);
    const auto solution = solve_ik(robot(), target, seed);
    if (!solution) continue;
    ++solved;
    const auto reached =
        tool_pose<double>(robot(), {solution->data(), static_cast<std::size_t>(solution->size())});
    EXPECT_LT((reached.translation - target.translation).norm(), 1e-6);
    EXPECT_LT(rotation_log(reached.rotation * target.rotation.transpose()).norm(), 1e-5);
    for (int j = 0; j < robot().dof(); ++j) {
      EXPECT_GE((*solution)[j], robot().lower()[j]);
      EXPECT_LE((*solution)[j], robot().upper()[j]);
    }
  }
  EXPECT_EQ(solved, trials);
}

TEST_P(IkTest, UnreachableTargetFailsAndTheSeedStaysPut) {
  const std::vector<double> seed(robot().home().data(), robot().home().data() + robot().dof());
  const std::vector<double> before = seed;
  Pose<double> target = tool_pose<double>(robot(), seed);
  target.translation += Eigen::Vector3d(3.0, 0.0, 0.0);
  const auto solution = solve_ik(robot(), target, seed);
  ASSERT_FALSE(solution.has_value());
  EXPECT_EQ(solution.error().code, core::Errc::unreachable);
  EXPECT_EQ(seed, before);
}

TEST_P(IkTest, BadInputsAreErrors) {
  std::vector<double> seed(robot().home().data(), robot().home().data() + robot().dof());
  const auto target = tool_pose<double>(robot(), seed);
  std::vector<double> short_seed(2, 0.0);
  EXPECT_EQ(solve_ik(robot(), target, short_seed).error().code, core::Errc::shape_mismatch);
  auto nan_target = target;
  nan_target.translation.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(solve_ik(robot(), nan_target, seed).error().code, core::Errc::non_finite);
  auto bad_rotation = target;
  bad_rotation.rotation *= 2.0;
  EXPECT_EQ(solve_ik(robot(), bad_rotation, seed).error().code, core::Errc::invalid_argument);
  seed[0] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(solve_ik(robot(), target, seed).error().code, core::Errc::non_finite);
}

TEST_P(IkTest, PositionOnlyTargetsIgnoreRotation) {
  const std::vector<double> seed(robot().home().data(), robot().home().data() + robot().dof());
  Pose<double> target = tool_pose<double>(robot(), seed);
  target.translation += Eigen::Vector3d(0.03, 0.02, -0.02);
  target.rotation = Eigen::Matrix3d::Identity();
  IkOptions options;
  options.orientation = false;
  const auto solution = solve_ik(robot(), target, seed, options);
  ASSERT_TRUE(solution.has_value()) << solution.error().message;
  const auto reached =
      tool_pose<double>(robot(), {solution->data(), static_cast<std::size_t>(solution->size())});
  EXPECT_LT((reached.translation - target.translation).norm(), 1e-6);
}

TEST_P(IkTest, DampedLeastSquaresFallbackConvergesFromANearbySeed) {
  core::Rng rng(9);
  for (int trial = 0; trial < 10; ++trial) {
    JointVector q = robot().home();
    for (int j = 0; j < robot().dof(); ++j)
      q[j] = std::clamp(q[j] + rng.uniform(-0.2, 0.2), robot().lower()[j], robot().upper()[j]);
    const auto target = tool_pose<double>(robot(), {q.data(), static_cast<std::size_t>(q.size())});
    JointVector start = robot().home();
    DlsOptions options;
    options.max_iterations = 200;
    options.damping = 1e-2;
    solve_dls(robot(), target, start, options);
    const auto reached =
        tool_pose<double>(robot(), {start.data(), static_cast<std::size_t>(start.size())});
    EXPECT_LT((reached.translation - target.translation).norm(), 1e-5);
    EXPECT_LT(rotation_log(reached.rotation * target.rotation.transpose()).norm(), 1e-4);
  }
}

INSTANTIATE_TEST_SUITE_P(Robots, IkTest,
                         ::testing::Values("widowx250", "google_robot", "franka_panda"));

}  // namespace
}  // namespace lrft::sim
