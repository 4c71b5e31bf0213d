#include "lrft/core/parallel.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

namespace lrft::core {
namespace {

TEST(ParallelFor, VisitsEveryIndexOnce) {
  for (int threads : {0, 1, 2, 5}) {
    std::vector<std::atomic<int>> hits(1000);
    parallel_for(
        1000,
        [&](Index i, int worker) {
          EXPECT_GE(worker, 0);
          hits[static_cast<std::size_t>(i)]++;
        },
        threads);
    for (auto& h : hits) EXPECT_EQ(h.load(), 1);
  }
}

TEST(ParallelFor, WorkerIdsAreBelowThreadCount) {
  std::atomic<int> max_worker{0};
  parallel_for(
      64,
      [&](Index, int worker) {
        int seen = max_worker.load();
        while (worker > seen && !max_worker.compare_exchange_weak(seen, worker)) {
        }
      },
      3);
  EXPECT_LT(max_worker.load(), 3);
}

TEST(ParallelFor, NoTwoThreadsShareAWorkerIdAtOnce) {
  std::vector<std::atomic<int>> busy(4);
  std::atomic<int> clashes{0};
  parallel_for(
      400,
      [&](Index, int worker) {
        std::this_thread::sleep_for(std::chrono::microseconds(20));  // enough for the workers
        if (busy[static_cast<std::size_t>(worker)].fetch_add(1) != 0) ++clashes;
        busy[static_cast<std::size_t>(worker)].fetch_sub(1);
      },
      4);
  EXPECT_EQ(clashes.load(), 0);
}

// The first iteration worker 1 takes waits until the others have done more than half of the
// iterations: with a fixed half per worker that would never happen; with shared chunks worker
// 0 takes over everything but the stalled worker's current chunk. The iterations take long
// enough (0.2 ms) that the workers start. (The timeout only turns a regression into a failure
// instead of a hang.)
TEST(ParallelFor, AStalledWorkerDoesNotHoldUpTheRest) {
  constexpr Index n = 256;
  std::mutex m;
  std::condition_variable cv;
  Index done = 0;
  bool stalled = false;
  bool waited_out = false;
  parallel_for(
      n,
      [&](Index, int worker) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        std::unique_lock lock(m);
        if (worker == 1 && !stalled) {
          stalled = true;
          waited_out = !cv.wait_for(lock, std::chrono::seconds(20), [&] { return done > n / 2; });
        } else {
          ++done;
          cv.notify_all();
        }
      },
      2);
  EXPECT_TRUE(stalled) << "worker 1 never started";
  EXPECT_FALSE(waited_out) << "the other worker stopped at its half";
  EXPECT_EQ(done, n - 1);
}

// A batch that would not repay starting a thread runs on the calling thread; one that would
// uses the workers. (Tiny iterations: a preemption of the calling thread during the few
// microseconds of the loop could still start a worker, so most of 20 runs must stay alone.)
TEST(ParallelFor, StartsWorkersOnlyForWorkThatRepaysThem) {
  const auto caller = std::this_thread::get_id();
  int alone = 0;
  for (int run = 0; run < 20; ++run) {
    std::atomic<int> elsewhere{0};
    parallel_for(
        64, [&](Index, int) { elsewhere += std::this_thread::get_id() != caller ? 1 : 0; }, 2);
    alone += elsewhere.load() == 0 ? 1 : 0;
  }
  EXPECT_GE(alone, 15);
  std::atomic<int> elsewhere{0};
  parallel_for(
      200,
      [&](Index, int) {
        std::this_thread::sleep_for(std::chrono::microseconds(100));
        elsewhere += std::this_thread::get_id() != caller ? 1 : 0;
      },
      2);
  EXPECT_GT(elsewhere.load(), 0);
}

TEST(ParallelFor, EmptyRangeDoesNothing) {
  bool called = false;
  parallel_for(0, [&](Index, int) { called = true; });
  EXPECT_FALSE(called);
}

TEST(ParallelFor, RethrowsTheFirstException) {
  EXPECT_THROW(parallel_for(
                   100,
                   [](Index i, int) {
                     if (i == 57) throw std::runtime_error("iteration 57");
                   },
                   2),
               std::runtime_error);
}

}  // namespace
}  // namespace lrft::core
