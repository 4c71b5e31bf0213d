// DCT-II / DCT-III of H x D action chunks (the cached-basis products of dct.hpp).
#include <lrft/tokenizer/dct.hpp>

#include "support/chunks.hpp"

#include <benchmark/benchmark.h>

#include <utility>
#include <vector>

namespace {

std::vector<Eigen::MatrixXd> dct_pool(long h, long d) {
  return lrft::testing_support::uniform_chunks(64, h, d, 1,
                                               lrft::testing_support::FillOrder::by_column);
}

// The paper's shapes (10 x 7, 50 x 14), a long one (100 x 7), and one shape of each kernel
// form and register count besides (H 4 to 128: the product below kDctSplitHorizon = 48, the
// split form from it; one to eight registers a column), for comparing the instruction sets'
// kernels shape by shape (LRFT_ISA=avx2 and avx512, docs/performance.md).
void dct_shapes(benchmark::internal::Benchmark* b) {
  for (const auto& [h, d] : {std::pair{10, 7},
                             {50, 14},
                             {100, 7},
                             {4, 7},
                             {16, 2},
                             {30, 7},
                             {47, 14},
                             {64, 7},
                             {128, 14}}) {
    b->Args({h, d});
  }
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
BENCHMARK(BM_DctOrtho)->Apply(dct_shapes);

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
BENCHMARK(BM_IdctOrtho)->Apply(dct_shapes);

}  // namespace
