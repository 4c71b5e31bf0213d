// Tuning per-dimension scales on 10k chunks of 10 x 7 (the target: under 10 s on one
// core). BM_TuneScales is the Ceres model plus the bracketing searches with the true rounding;
// BM_TuneFastTokenizer adds what the true BPE costs (fitting FastTokenizers and encoding).
// Inputs are a pool of pre-generated synthetic chunk sets (smooth, rough and noisy pose
// dimensions and a +-1 gripper) cycled over the iterations. CPU time is the whole process's
// (MeasureProcessCPUTime), so helper threads count; on a loaded machine read it, not wall time.

#include "lrft/core/rng.hpp"
#include "lrft/tokenizer/scale_fit.hpp"

#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>
#include <vector>

namespace {

using lrft::core::ActionChunk;
using lrft::core::Index;

std::vector<ActionChunk> make_chunks(std::size_t n, Index h, Index dim, std::uint64_t seed) {
  lrft::core::Rng rng(seed);
  std::vector<ActionChunk> chunks;
  chunks.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    ActionChunk c(h, dim);
    const double phase = rng.uniform(0.0, 2.0 * std::numbers::pi);
    const auto close_at = static_cast<Index>(rng.below(static_cast<std::uint64_t>(2 * h)));
    for (Index d = 0; d + 1 < dim; ++d) {
      const double amplitude = 0.2 + 0.1 * static_cast<double>(d);
      const double frequency = 0.1 + 0.15 * static_cast<double>(d);
      const double noise = 0.01 * static_cast<double>(d * d);
      for (Index t = 0; t < h; ++t) {
        c(t, d) =
            amplitude * std::sin(frequency * static_cast<double>(t) + phase) + noise * rng.normal();
      }
    }
    for (Index t = 0; t < h; ++t) c(t, dim - 1) = t >= close_at ? 1.0 : -1.0;
    chunks.push_back(std::move(c));
  }
  return chunks;
}

const std::vector<std::vector<ActionChunk>>& pool() {
  static const std::vector<std::vector<ActionChunk>> sets = {make_chunks(10000, 10, 7, 1),
                                                             make_chunks(10000, 10, 7, 2)};
  return sets;
}

lrft::tokenizer::ScaleFitOptions options() {
  lrft::tokenizer::ScaleFitOptions o;
  o.max_error = {0.02};
  o.state_dims = {6};
  return o;
}

void BM_TuneScales(benchmark::State& state) {
  const auto& sets = pool();
  const auto o = options();
  std::size_t i = 0;
  for (auto _ : state) {
    auto fit = lrft::tokenizer::tune_scales(sets[i++ % sets.size()], o);
    benchmark::DoNotOptimize(fit);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * 10000);
  state.SetLabel("items = chunks");
}
BENCHMARK(BM_TuneScales)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();

void BM_TuneFastTokenizer(benchmark::State& state) {
  const auto& sets = pool();
  const auto o = options();
  lrft::tokenizer::FastFitOptions fast;
  fast.threads = 1;
  std::size_t i = 0;
  for (auto _ : state) {
    auto tuned = lrft::tokenizer::tune_fast_tokenizer(sets[i++ % sets.size()], o, fast);
    benchmark::DoNotOptimize(tuned);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * 10000);
  state.SetLabel("items = chunks");
}
BENCHMARK(BM_TuneFastTokenizer)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2)
    ->MeasureProcessCPUTime();

}  // namespace
