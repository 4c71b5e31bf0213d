// The task catalogue: suites and counts, LIBERO instructions equal to data/libero/task_suites.json,
// SimplerEnv's episode limits (docs/sim.md), consistent specs.
#include "lrft/sim/tasks.hpp"
#include "lrft/sim/env.hpp"

#include <gtest/gtest.h>

#include <lrft/core/json_io.hpp>

#include "support/paths.hpp"

#include <map>
#include <set>
#include <string>

namespace lrft::sim {
namespace {

TEST(Tasks, SuitesHaveTheIssuesTasks) {
  std::map<std::string, int> per_suite;
  std::set<std::string> names;
  for (const auto& t : all_tasks()) {
    ++per_suite[t.suite];
    EXPECT_TRUE(names.insert(t.name).second) << "duplicate " << t.name;
    EXPECT_NO_THROW(Env{t}) << t.name;
  }
  EXPECT_EQ(per_suite["simpler_widowx"], 4);
  EXPECT_EQ(per_suite["libero_spatial"], 10);
  EXPECT_EQ(per_suite["libero_object"], 10);
  EXPECT_EQ(per_suite["libero_goal"], 10);
  EXPECT_EQ(per_suite["libero_10"], 10);
  EXPECT_EQ(per_suite["franka_real"], 4);
  EXPECT_GE(per_suite["simpler_google"], 3 + 1 + 6);
}

TEST(Tasks, LiberoInstructionsMatchTheSuiteFile) {
  const auto json =
      core::read_json_file(testing_support::data_dir() / "libero" / "task_suites.json");
  int checked = 0;
  for (const auto& [suite, tasks] : json.at("suites").items()) {
    for (const auto& entry : tasks) {
      const std::string name = suite + "_" + std::to_string(entry.at("index").get<int>());
      const auto task = find_task(name);
      ASSERT_TRUE(task.has_value()) << name;
      EXPECT_EQ((*task)->variants.at(0).instruction, entry.at("instruction").get<std::string>())
          << name;
      // At least one kinematic goal per BDDL predicate ("open the top drawer and put the bowl
      // inside" also requires the drawer open, which its BDDL leaves implicit).
      const std::string goal = entry.at("goal").get<std::string>();
      std::size_t predicates = 0;
      for (std::size_t at = goal.find("(", 1); at != std::string::npos; at = goal.find("(", at + 1))
        ++predicates;
      EXPECT_GE((*task)->variants[0].goals.size(), predicates) << name << ": " << goal;
      EXPECT_LE((*task)->variants[0].goals.size(), predicates + 1) << name << ": " << goal;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 40);
}

TEST(Tasks, SimplerEnvEpisodeLimitsFollowSimplerEnv) {
  EXPECT_EQ((*find_task("widowx_carrot_on_plate"))->max_steps, 60);
  EXPECT_EQ((*find_task("widowx_put_eggplant_in_basket"))->max_steps, 120);
  EXPECT_EQ((*find_task("google_robot_pick_standing_coke_can"))->max_steps, 80);
  EXPECT_EQ((*find_task("google_robot_move_near"))->max_steps, 80);
  EXPECT_EQ((*find_task("google_robot_open_top_drawer"))->max_steps, 113);
}

TEST(Tasks, MoveNearDrawsItsInstructionPerEpisode) {
  Env env(*find_task("google_robot_move_near").value());
  std::set<std::string> instructions;
  for (std::uint64_t seed = 0; seed < 40; ++seed) {
    env.reset(seed);
    instructions.insert(env.instruction());
    EXPECT_EQ(env.instruction().rfind("move ", 0), 0u);
  }
  EXPECT_GT(instructions.size(), 5u);
}

TEST(Tasks, CloseDrawerTasksStartOpenAt20cm) {
  Env env(*find_task("google_robot_close_middle_drawer").value());
  for (const auto& d : env.scene().drawers)
    EXPECT_DOUBLE_EQ(d.opening, d.name == "middle" ? 0.2 : 0.0);
}

}  // namespace
}  // namespace lrft::sim
