// Simulator speed: FK + Jacobian of each chain (the target: under 1 us for the 7-joint
// Panda), tool pose alone, and kinematic environment steps per second per core (bar: 100k) for
// one task of each robot, driven by a pool of pre-generated random actions (no policy).
#include <benchmark/benchmark.h>

#include <lrft/core/rng.hpp>
#include <lrft/sim.hpp>

#include <array>
#include <vector>

namespace {

using namespace lrft::sim;

std::vector<JointVector> joint_pool(const Robot& robot, std::size_t n) {
  lrft::core::Rng rng(1);
  std::vector<JointVector> pool;
  for (std::size_t i = 0; i < n; ++i) {
    JointVector q(robot.dof());
    for (int j = 0; j < robot.dof(); ++j) q[j] = rng.uniform(robot.lower()[j], robot.upper()[j]);
    pool.push_back(q);
  }
  return pool;
}

void BM_FkJacobian(benchmark::State& state, const Robot* robot) {
  const auto pool = joint_pool(*robot, 1024);
  Jacobian J;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& q = pool[i++ & 1023];
    auto pose = tool_pose_and_jacobian(*robot, {q.data(), static_cast<std::size_t>(q.size())}, &J);
    benchmark::DoNotOptimize(pose);
    benchmark::DoNotOptimize(J.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK_CAPTURE(BM_FkJacobian, franka_panda_7dof, &franka_panda());
BENCHMARK_CAPTURE(BM_FkJacobian, google_robot_7dof, &google_robot());
BENCHMARK_CAPTURE(BM_FkJacobian, widowx250_6dof, &widowx250());

void BM_ToolPose(benchmark::State& state, const Robot* robot) {
  const auto pool = joint_pool(*robot, 1024);
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& q = pool[i++ & 1023];
    auto pose = tool_pose<double>(*robot, {q.data(), static_cast<std::size_t>(q.size())});
    benchmark::DoNotOptimize(pose);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK_CAPTURE(BM_ToolPose, franka_panda_7dof, &franka_panda());

// Environment steps with small random delta actions (reset when an episode ends).
void BM_EnvStep(benchmark::State& state, const char* task_name) {
  Env env(*find_task(task_name).value());
  const auto& spec = env.control();
  lrft::core::Rng rng(2);
  std::vector<std::array<double, kEeActionDim>> pool(4096);
  for (auto& a : pool) {
    for (std::size_t k = 0; k < 3; ++k) a[k] = rng.uniform(-0.02, 0.02) / spec.translation_scale;
    for (std::size_t k = 3; k < 6; ++k) a[k] = rng.uniform(-0.05, 0.05) / spec.rotation_scale;
    a[6] = rng.uniform(-1, 1);
  }
  std::size_t i = 0;
  std::uint64_t seed = 0;
  for (auto _ : state) {
    if (env.done()) env.reset(++seed);
    auto result = env.step(pool[i++ & 4095]);
    benchmark::DoNotOptimize(result);
    auto obs = env.observation();
    benchmark::DoNotOptimize(obs);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK_CAPTURE(BM_EnvStep, widowx_carrot_on_plate, "widowx_carrot_on_plate");
BENCHMARK_CAPTURE(BM_EnvStep, google_robot_move_near, "google_robot_move_near");
BENCHMARK_CAPTURE(BM_EnvStep, libero_10_8, "libero_10_8");

// Whole expert episodes (reset + expert + steps), as demos and evaluations run them.
void BM_ExpertEpisode(benchmark::State& state, const char* task_name) {
  Env env(*find_task(task_name).value());
  const Expert expert;
  std::uint64_t seed = 0;
  std::int64_t steps = 0;
  for (auto _ : state) {
    env.reset(seed);
    lrft::core::Rng rng(seed++);
    while (!env.done()) {
      auto result = env.step(expert.act(env, rng));
      benchmark::DoNotOptimize(result);
    }
    steps += env.steps();
  }
  state.SetItemsProcessed(steps);
}
BENCHMARK_CAPTURE(BM_ExpertEpisode, widowx_carrot_on_plate, "widowx_carrot_on_plate");
BENCHMARK_CAPTURE(BM_ExpertEpisode, libero_10_8, "libero_10_8");

}  // namespace
