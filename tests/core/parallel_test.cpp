#include "lrft/core/parallel.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <vector>

namespace lrft::core {
namespace {

TEST(ParallelFor, VisitsEveryIndexOnce) {
  for (int threads : {0, 1, 2, 5}) {
    std::vector<std::atomic<int>> hits(1000);
    parallel_for(1000, [&](Index i, int worker) {
      EXPECT_GE(worker, 0);
      hits[static_cast<std::size_t>(i)]++;
    }, threads);
    for (auto& h : hits) EXPECT_EQ(h.load(), 1);
  }
}

TEST(ParallelFor, WorkerIdsAreBelowThreadCount) {
  std::atomic<int> max_worker{0};
  parallel_for(64, [&](Index, int worker) {
    int seen = max_worker.load();
    while (worker > seen && !max_worker.compare_exchange_weak(seen, worker)) {}
  }, 3);
  EXPECT_LT(max_worker.load(), 3);
}

TEST(ParallelFor, EmptyRangeDoesNothing) {
  bool called = false;
  parallel_for(0, [&](Index, int) { called = true; });
  EXPECT_FALSE(called);
}

TEST(ParallelFor, RethrowsTheFirstException) {
  EXPECT_THROW(parallel_for(100, [](Index i, int) {
    if (i == 57) throw std::runtime_error("iteration 57");
  }, 2), std::runtime_error);
}

}  // namespace
}  // namespace lrft::core
