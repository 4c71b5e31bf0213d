// parallel_for's choice between the calling thread and its workers (lrft/core/parallel.hpp):
// n iterations of a fixed amount of work (a dependent chain of multiply-adds, about `work`
// nanoseconds each), on one thread, on two with the choice parallel_for makes, and on two
// with the workers always started (the behaviour before the choice existed: the crossover
// below which starting threads does not pay). Wall time.
#include <lrft/core/parallel.hpp>

#include <benchmark/benchmark.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

namespace {

// About `ns` nanoseconds of arithmetic that the compiler cannot drop.
double busy(double seed, long ns) {
  double x = seed;
  for (long i = 0; i < ns; ++i) x = x * 0.999999 + 1e-9;  // ~1 ns per step (4-cycle chain)
  return x;
}

// The workers always started: the iterations split over `threads` std::threads.
template <typename Body>
void always_spawn(lrft::core::Index n, Body&& body, int threads) {
  std::atomic<lrft::core::Index> next{0};
  auto run = [&](int worker) {
    for (lrft::core::Index i = next++; i < n; i = next++) body(i, worker);
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < threads; ++w) pool.emplace_back(run, w);
  run(0);
  for (auto& t : pool) t.join();
}

void BM_ParallelFor(benchmark::State& state) {
  const auto n = state.range(0);
  const long work = state.range(1);
  const auto mode = state.range(2);  // 0: one thread, 1: parallel_for on 2, 2: always 2
  std::vector<double> out(static_cast<std::size_t>(n));
  const auto body = [&](lrft::core::Index i, int) {
    out[static_cast<std::size_t>(i)] = busy(static_cast<double>(i), work);
  };
  for (auto _ : state) {
    if (mode == 2) {
      always_spawn(n, body, 2);
    } else {
      lrft::core::parallel_for(n, body, mode == 0 ? 1 : 2);
    }
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_ParallelFor)
    ->ArgNames({"n", "ns", "mode"})
    ->ArgsProduct({{8, 64, 1024}, {100, 1000, 10000}, {0, 1, 2}})
    ->UseRealTime();

void BM_ThreadStart(benchmark::State& state) {
  for (auto _ : state) std::thread([] {}).join();
  state.counters["measured_once_us"] = lrft::core::detail::thread_start_seconds() * 1e6;
}
BENCHMARK(BM_ThreadStart)->UseRealTime();

}  // namespace
