// Normalizing action chunks: the first step of every encode and the last of every decode.
#include <lrft/core/normalizer.hpp>
#include <lrft/core/rng.hpp>

#include <benchmark/benchmark.h>

#include <vector>

namespace {

using lrft::core::ActionChunk;
using lrft::core::Index;

void BM_NormalizeChunk(benchmark::State& state) {
  const auto h = static_cast<Index>(state.range(0));
  const auto d = static_cast<Index>(state.range(1));
  lrft::core::Rng rng(1);
  std::vector<double> q01(static_cast<std::size_t>(d), -1.0), q99(static_cast<std::size_t>(d), 1.0);
  const lrft::core::QuantileNormalizer normalizer(q01, q99);
  std::vector<ActionChunk> pool(64, ActionChunk(h, d));
  for (auto& chunk : pool) chunk = ActionChunk::NullaryExpr(h, d, [&] { return rng.normal(); });
  ActionChunk out(h, d);
  std::size_t i = 0;
  for (auto _ : state) {
    auto done = normalizer.normalize<double>(pool[i++ % pool.size()], out);
    benchmark::DoNotOptimize(done);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(state.iterations() * h * d * static_cast<Index>(sizeof(double)));
}
BENCHMARK(BM_NormalizeChunk)->Args({10, 7})->Args({50, 14});

}  // namespace
