// Episodes: the scripted expert solves every task (quick version: a few seeds per task; the
// 100-seed version is in expert_slow_test.cpp), bad actions are errors, resets are deterministic.
#include "lrft/sim/env.hpp"
#include "lrft/sim/expert.hpp"
#include "lrft/sim/tasks.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <vector>

namespace lrft::sim {
namespace {

int run_expert(Env& env, std::uint64_t seed, double noise = 0.1) {
  env.reset(seed);
  core::Rng rng(seed + 1000);
  const Expert expert({noise});
  while (!env.done()) {
    const auto action = expert.act(env, rng);
    const auto result = env.step(action);
    EXPECT_TRUE(result.has_value());
  }
  return env.success() ? 1 : 0;
}

class TaskTest : public ::testing::TestWithParam<std::string> {};

TEST_P(TaskTest, ExpertSolvesTheFirstSeeds) {
  Env env(*find_task(GetParam()).value());
  int solved = 0;
  for (std::uint64_t seed = 0; seed < 10; ++seed) solved += run_expert(env, seed);
  EXPECT_GE(solved, 10) << GetParam();
}

std::vector<std::string> task_names() {
  std::vector<std::string> names;
  for (const auto& t : all_tasks()) names.push_back(t.name);
  return names;
}

INSTANTIATE_TEST_SUITE_P(AllTasks, TaskTest, ::testing::ValuesIn(task_names()));

}  // namespace
}  // namespace lrft::sim

namespace lrft::sim {
namespace {

TEST(Env, ResetIsDeterministicAndSeedsDiffer) {
  Env a(*find_task("widowx_carrot_on_plate").value());
  Env b(*find_task("widowx_carrot_on_plate").value());
  a.reset(5);
  b.reset(5);
  EXPECT_EQ(a.observation(), b.observation());
  b.reset(6);
  EXPECT_NE(a.observation(), b.observation());
  EXPECT_EQ(a.instruction(), "put carrot on plate");
  EXPECT_FALSE(a.success());
  EXPECT_EQ(a.steps(), 0);
}

TEST(Env, TimeLimitEndsTheEpisode) {
  Env env(*find_task("widowx_stack_cube").value());
  env.reset(1);
  const std::array<double, 7> idle{0, 0, 0, 0, 0, 0, 1};
  int steps = 0;
  while (!env.done()) {
    ASSERT_TRUE(env.step(idle).has_value());
    ++steps;
  }
  EXPECT_EQ(steps, 60);
  EXPECT_FALSE(env.success());
  const auto after = env.step(idle);
  ASSERT_FALSE(after.has_value());
  EXPECT_NE(after.error().message.find("reset"), std::string::npos);
}

TEST(Env, BadActionsAreErrors) {
  Env env(*find_task("google_robot_pick_standing_coke_can").value());
  const auto before = env.observation();
  const std::array<double, 5> short_action{};
  auto r = env.step(short_action);
  ASSERT_FALSE(r.has_value());
  EXPECT_EQ(r.error().code, core::Errc::shape_mismatch);
  std::array<double, 7> nan_action{};
  nan_action[4] = std::numeric_limits<double>::quiet_NaN();
  r = env.step(nan_action);
  ASSERT_FALSE(r.has_value());
  EXPECT_EQ(r.error().code, core::Errc::non_finite);
  EXPECT_EQ(env.observation(), before);
  EXPECT_EQ(env.steps(), 0);
}

// A policy that drives the tool out of the workspace does not crash the episode: the step
// counts, reports the target unreachable, and the tool stays where it was.
TEST(Env, AnUnreachableTargetIsReportedAndTheToolStaysPut) {
  Env env(*find_task("libero_spatial_0").value());
  env.reset(3);
  const std::array<double, 7> up{0, 0, 1, 0, 0, 0, -1};
  bool unreached = false;
  while (!env.done() && !unreached) {
    const Eigen::Vector3d before = env.tool().translation;
    auto r = env.step(up);
    ASSERT_TRUE(r.has_value());
    if (!r.value().reached) {
      unreached = true;
      EXPECT_EQ(env.tool().translation, before);
    }
  }
  EXPECT_TRUE(unreached) << "the tool never left the workspace in " << env.steps() << " steps";
}

TEST(Env, UnknownTaskIsAnError) {
  const auto task = find_task("widowx_juggle");
  ASSERT_FALSE(task.has_value());
  EXPECT_EQ(task.error().code, core::Errc::invalid_argument);
  TaskSpec broken = *find_task("widowx_carrot_on_plate").value();
  broken.variants[0].goals[0].target = "bowl";
  EXPECT_THROW(Env{broken}, core::InvalidArgument);
  broken.robot = "ur5";
  EXPECT_THROW(Env{broken}, core::InvalidArgument);
}

TEST(Env, ObservationHasTheDocumentedLayout) {
  Env env(*find_task("widowx_carrot_on_plate").value());
  env.reset(3);
  const auto obs = env.observation();
  for (int j = 0; j < 6; ++j)
    EXPECT_DOUBLE_EQ(obs[static_cast<std::size_t>(j)], widowx250().home()[j]);
  EXPECT_DOUBLE_EQ(obs[6], 0.0);  // padding of the 6-DoF arm
  EXPECT_NEAR(obs[7], 0.292, 1e-3);
  EXPECT_NEAR(obs[10] * obs[10] + obs[11] * obs[11] + obs[12] * obs[12] + obs[13] * obs[13], 1.0,
              1e-12);
  EXPECT_DOUBLE_EQ(obs[14], widowx250().gripper().max_width);
  // The goal's source (the carrot, second in task order) is observed first, then the plate.
  ASSERT_EQ(env.observed_objects().size(), 2u);
  EXPECT_EQ(env.observed_objects()[0], 1u);
  const Eigen::Vector3d carrot = env.scene().objects[1].position - env.tool().translation;
  EXPECT_DOUBLE_EQ(obs[15 + 0], carrot.x());
  EXPECT_DOUBLE_EQ(obs[15 + 2], carrot.z());
  EXPECT_DOUBLE_EQ(obs[15 + 4 + 0],
                   env.scene().objects[0].position.x() - env.tool().translation.x());
  EXPECT_DOUBLE_EQ(obs[15 + 8], 0.0);  // padding: only two objects
  EXPECT_DOUBLE_EQ(obs[41], 0.0);
  EXPECT_DOUBLE_EQ(obs[45], 0.0);
}

TEST(Grasping, ClosingAroundAnObjectAttachesItAndOpeningSettlesIt) {
  Scene scene;
  Object box;
  box.name = "box";
  box.half_extents = {0.02, 0.015, 0.02};
  box.position = {0.3, 0.0, 0.02};
  scene.objects.push_back(box);
  Object plate;
  plate.name = "plate";
  plate.shape = Shape::cylinder;
  plate.half_extents = {0.08, 0.08, 0.01};
  plate.position = {0.3, 0.2, 0.01};
  plate.graspable = false;
  plate.support = true;
  scene.objects.push_back(plate);
  // Too far: nothing happens.
  EXPECT_DOUBLE_EQ(scene.update_grasp({0.3, 0.05, 0.02}, 0, 0.05, 0.0, 0.0), 0.0);
  EXPECT_EQ(scene.held.kind, Held::Kind::nothing);
  // Opening narrower than the object: no grasp.
  EXPECT_DOUBLE_EQ(scene.update_grasp({0.3, 0.0, 0.02}, 0, 0.02, 0.0, 0.0), 0.0);
  // Closing from wide enough around it: attached, fingers stop at its width.
  EXPECT_DOUBLE_EQ(scene.update_grasp({0.305, 0.0, 0.025}, 0, 0.05, 0.0, 0.0), 0.03);
  EXPECT_EQ(scene.held.kind, Held::Kind::object);
  // It follows the tool.
  scene.update_grasp({0.305, 0.2, 0.2}, 0, 0.03, 0.03, 0.0);
  EXPECT_NEAR(scene.objects[0].position.y(), 0.2, 1e-12);
  EXPECT_NEAR(scene.objects[0].position.z(), 0.195, 1e-12);
  // Opening releases it onto the plate.
  scene.update_grasp({0.305, 0.2, 0.2}, 0, 0.03, 0.03, 0.05);
  EXPECT_EQ(scene.held.kind, Held::Kind::nothing);
  EXPECT_NEAR(scene.objects[0].position.z(), 0.02 + 0.02, 1e-12);
}

TEST(Grasping, AGraspedHandleMovesTheDrawerAlongItsAxisWithinRange) {
  Scene scene;
  Drawer drawer;
  drawer.name = "top";
  drawer.closed_handle = {0.6, 0.0, 0.9};
  drawer.axis = -Eigen::Vector3d::UnitX();
  drawer.max_opening = 0.3;
  scene.drawers.push_back(drawer);
  EXPECT_DOUBLE_EQ(scene.update_grasp({0.6, 0.0, 0.9}, 0, 0.1, 0.0, 0.0), Scene::kHandleWidth);
  ASSERT_EQ(scene.held.kind, Held::Kind::drawer);
  scene.update_grasp({0.5, 0.05, 0.9}, 0, 0.01, 0.01, 0.0);
  EXPECT_NEAR(scene.drawers[0].opening, 0.1, 1e-12);
  scene.update_grasp({0.0, 0.0, 0.9}, 0, 0.01, 0.01, 0.0);
  EXPECT_NEAR(scene.drawers[0].opening, 0.3, 1e-12);
  scene.update_grasp({0.0, 0.0, 0.9}, 0, 0.01, 0.01, 0.1);
  EXPECT_EQ(scene.held.kind, Held::Kind::nothing);
}

}  // namespace
}  // namespace lrft::sim
