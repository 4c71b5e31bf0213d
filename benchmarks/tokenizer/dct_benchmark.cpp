// DCT-II / DCT-III of H x D action chunks (the cached-basis products of dct.hpp).
#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/dct.hpp>

#include <benchmark/benchmark.h>

#include <vector>

namespace {

std::vector<Eigen::MatrixXd> dct_pool(long h, long d) {
  lrft::core::Rng rng(1);
  std::vector<Eigen::MatrixXd> pool;
  for (int i = 0; i < 64; ++i) {
    Eigen::MatrixXd x(h, d);
    for (long k = 0; k < x.size(); ++k) x.data()[k] = rng.uniform(-1.0, 1.0);
    pool.push_back(x);
  }
  return pool;
}

void BM_DctOrtho(benchmark::State& state) {
  const auto pool = dct_pool(state.range(0), state.range(1));
  Eigen::MatrixXd out(state.range(0), state.range(1));
  std::size_t i = 0;
  for (auto _ : state) {
    lrft::tokenizer::dct_ortho<double>(pool[i++ % pool.size()], out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_DctOrtho)->Args({10, 7})->Args({50, 14})->Args({100, 7});

void BM_IdctOrtho(benchmark::State& state) {
  const auto pool = dct_pool(state.range(0), state.range(1));
  Eigen::MatrixXd out(state.range(0), state.range(1));
  std::size_t i = 0;
  for (auto _ : state) {
    lrft::tokenizer::idct_ortho<double>(pool[i++ % pool.size()], out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_IdctOrtho)->Args({10, 7})->Args({50, 14})->Args({100, 7});

}  // namespace
