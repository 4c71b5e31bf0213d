// DCT-II / DCT-III of H x D action chunks (the cached-basis products of dct.hpp).
#include <lrft/tokenizer/dct.hpp>

#include "support/chunks.hpp"

#include <benchmark/benchmark.h>

#include <vector>

namespace {

std::vector<Eigen::MatrixXd> dct_pool(long h, long d) {
  return lrft::testing_support::uniform_chunks(64, h, d, 1,
                                               lrft::testing_support::FillOrder::by_column);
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
