#include "lrft/core/parallel.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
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
      4000,
      [&](Index, int worker) {
        if (busy[static_cast<std::size_t>(worker)].fetch_add(1) != 0) ++clashes;
        busy[static_cast<std::size_t>(worker)].fetch_sub(1);
      },
      4);
  EXPECT_EQ(clashes.load(), 0);
}

// The worker that takes index 0 waits until the other worker has done more than half of the
// iterations: with a fixed half per worker that would never happen; with shared chunks the
// other worker takes over everything but the stalled worker's current chunk. (The timeout only
// turns a regression into a failure instead of a hang.)
TEST(ParallelFor, AStalledWorkerDoesNotHoldUpTheRest) {
  constexpr Index n = 256;
  std::mutex m;
  std::condition_variable cv;
  Index done = 0;
  bool waited_out = false;
  parallel_for(
      n,
      [&](Index i, int) {
        std::unique_lock lock(m);
        if (i == 0) {
          waited_out = !cv.wait_for(lock, std::chrono::seconds(20), [&] { return done > n / 2; });
        } else {
          ++done;
          cv.notify_all();
        }
      },
      2);
  EXPECT_FALSE(waited_out) << "the other worker stopped at its half";
  EXPECT_EQ(done, n - 1);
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
