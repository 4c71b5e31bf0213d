// `lrft sim` on string streams: fk output, task list, demos (JSON Lines and .npy), render, and
// the errors for unknown names and wrong joint counts.
#include "cli/sim_command.hpp"
#include "support/process.hpp"

#include <gtest/gtest.h>

#include <lrft/core/npy.hpp>

#include <sstream>
#include <string>
#include <vector>

namespace lrft::cli {
namespace {

struct Run {
  int status;
  std::string out, err;
};

Run sim(std::vector<std::string> args) {
  std::istringstream in;
  std::ostringstream out, err;
  const int status = run_sim(args, Io{in, out, err});
  return {status, out.str(), err.str()};
}

TEST(SimCli, FkPrintsTheToolPoseOfTheLibrary) {
  const auto& robot = sim::franka_panda();
  const auto run =
      sim({"fk", "--robot", "franka_panda", "--joints", "0.1,-0.2,0.3,-2.0,0.1,2.0,0.7"});
  ASSERT_EQ(run.status, 0) << run.err;
  const auto json = nlohmann::json::parse(run.out);
  const std::vector<double> q = {0.1, -0.2, 0.3, -2.0, 0.1, 2.0, 0.7};
  const auto pose = sim::tool_pose<double>(robot, q);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(json["position"][static_cast<std::size_t>(i)].get<double>(), pose.translation[i],
                1e-12);
    for (int j = 0; j < 3; ++j) {
      EXPECT_NEAR(
          json["rotation"][static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].get<double>(),
          pose.rotation(i, j), 1e-12);
    }
  }
}

TEST(SimCli, FkErrors) {
  auto run = sim({"fk", "--robot", "ur5", "--joints", "0,0,0,0,0,0"});
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("unknown robot 'ur5'"), std::string::npos);
  run = sim({"fk", "--robot", "widowx250", "--joints", "0,0,0"});
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("6 arm joints, got 3"), std::string::npos);
  run = sim({"fk", "--robot", "widowx250", "--joints", "0,0,x,0,0,0"});
  EXPECT_EQ(run.status, 2);
  run = sim({"juggle"});
  EXPECT_EQ(run.status, 2);
}

TEST(SimCli, TasksListsEveryTask) {
  const auto run = sim({"tasks"});
  ASSERT_EQ(run.status, 0);
  for (const auto& task : sim::all_tasks()) {
    EXPECT_NE(run.out.find("  " + task.name + "  "), std::string::npos) << task.name;
  }
  EXPECT_NE(run.out.find("libero_goal:\n"), std::string::npos);
  EXPECT_NE(run.out.find("\"put carrot on plate\""), std::string::npos);
}

TEST(SimCli, DemosWritesEpisodesAndChunks) {
  const lrft::testing_support::TempDir dir;
  const auto path = (dir / "demos.jsonl").string();
  const auto run = sim({"demos", "--task", "widowx_stack_cube", "--episodes", "3", "--seed", "10",
                        "--out", path, "--npy"});
  ASSERT_EQ(run.status, 0) << run.err;
  std::istringstream lines(lrft::testing_support::read_file(path));
  std::string line;
  std::size_t windows = 0;
  int count = 0;
  while (std::getline(lines, line)) {
    const auto record = nlohmann::json::parse(line);
    EXPECT_EQ(record["task"], "widowx_stack_cube");
    EXPECT_EQ(record["seed"].get<int>(), 10 + count);
    EXPECT_EQ(record["instruction"], "stack the green block on the yellow block");
    EXPECT_TRUE(record["success"].get<bool>());
    const auto steps = record["actions"].size();
    EXPECT_EQ(record["observations"].size(), steps);
    EXPECT_EQ(record["actions_normalized"].size(), steps);
    EXPECT_EQ(record["observations"][0].size(), sim::kObservationSize);
    for (const auto& a : record["actions_normalized"]) {
      for (const auto& v : a) EXPECT_LE(std::abs(v.get<double>()), 1.0);
    }
    windows += steps >= 5 ? steps - 4 : 0;
    ++count;
  }
  EXPECT_EQ(count, 3);
  const auto npy = core::read_npy(dir / "demos.npy");
  ASSERT_EQ(npy.shape.size(), 3u);
  EXPECT_EQ(npy.shape[0], windows);
  EXPECT_EQ(npy.shape[1], 5u);
  EXPECT_EQ(npy.shape[2], 7u);
}

TEST(SimCli, DemosAndRenderRejectUnknownTasks) {
  const lrft::testing_support::TempDir dir;
  auto run = sim(
      {"demos", "--task", "widowx_juggle", "--episodes", "1", "--out", (dir / "x.jsonl").string()});
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("unknown task 'widowx_juggle'"), std::string::npos);
  run = sim({"render", "--task", "nope", "--out", (dir / "x.svg").string()});
  EXPECT_EQ(run.status, 2);
}

TEST(SimCli, RenderWritesAnSvgOfTheEpisode) {
  const lrft::testing_support::TempDir dir;
  const auto path = (dir / "episode.svg").string();
  const auto run =
      sim({"render", "--task", "google_robot_open_top_drawer", "--seed", "2", "--out", path});
  ASSERT_EQ(run.status, 0) << run.err;
  const auto svg = lrft::testing_support::read_file(path);
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_NE(svg.find("open top drawer"), std::string::npos);
  EXPECT_NE(svg.find("SUCCESS"), std::string::npos);
  EXPECT_NE(svg.find("<polyline"), std::string::npos);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
}

}  // namespace
}  // namespace lrft::cli
