// The expert's contract: the scripted expert succeeds on at least 98% of 100 seeds on
// every task, and no seed starts with the goals already holding.
#include "lrft/sim/env.hpp"
#include "lrft/sim/expert.hpp"
#include "lrft/sim/tasks.hpp"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace lrft::sim {
namespace {

class ExpertSlowTest : public ::testing::TestWithParam<std::string> {};

TEST_P(ExpertSlowTest, SucceedsOnAtLeast98Of100Seeds) {
  Env env(*find_task(GetParam()).value());
  const Expert expert;
  int solved = 0;
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    env.reset(seed);
    EXPECT_FALSE(env.success()) << "seed " << seed << " starts solved";
    core::Rng rng(seed + 7919);
    while (!env.done()) ASSERT_TRUE(env.step(expert.act(env, rng)).has_value());
    solved += env.success() ? 1 : 0;
  }
  EXPECT_GE(solved, 98) << GetParam();
}

std::vector<std::string> names() {
  std::vector<std::string> out;
  for (const auto& t : all_tasks()) out.push_back(t.name);
  return out;
}

INSTANTIATE_TEST_SUITE_P(AllTasks, ExpertSlowTest, ::testing::ValuesIn(names()));

}  // namespace
}  // namespace lrft::sim
