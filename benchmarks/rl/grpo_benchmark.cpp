// GRPO loss + d loss / d logp for 1024 completions x 64 tokens, against a memcpy of the same
// arrays (logp, old_logp, ref_logp, mask in; the gradient's worth of bytes out). The target is
// loss + gradient within 2x of the memcpy.
#include <lrft/core/rng.hpp>
#include <lrft/rl/grpo_loss.hpp>

#include <benchmark/benchmark.h>

#include <cstring>
#include <vector>

namespace {

using lrft::core::Index;
using Matrix = lrft::rl::TokenMatrix<double>;

struct Batch {
  Matrix logp, old_logp, ref_logp, mask;
  std::vector<double> advantages;
};

std::vector<Batch> make_pool(Index n, Index t, int count) {
  lrft::core::Rng rng(7);
  std::vector<Batch> pool;
  for (int p = 0; p < count; ++p) {
    Batch b{Matrix(n, t), Matrix(n, t), Matrix(n, t), Matrix::Zero(n, t),
            std::vector<double>(static_cast<std::size_t>(n))};
    for (Index i = 0; i < n; ++i) {
      const Index len =
          t / 2 + static_cast<Index>(rng.below(static_cast<std::uint64_t>(t / 2 + 1)));
      for (Index k = 0; k < t; ++k) {
        b.old_logp(i, k) = -rng.uniform(0.05, 4.0);
        b.logp(i, k) = b.old_logp(i, k) + rng.normal(0.0, 0.2);
        b.ref_logp(i, k) = b.old_logp(i, k) + rng.normal(0.0, 0.3);
        b.mask(i, k) = k < len ? 1.0 : 0.0;
      }
      b.advantages[static_cast<std::size_t>(i)] = rng.normal();
    }
    pool.push_back(std::move(b));
  }
  return pool;
}

void set_counters(benchmark::State& state, Index n, Index t) {
  state.SetItemsProcessed(state.iterations() * n * t);
  // Bytes read: logp, old_logp, ref_logp, mask; written: the gradient.
  state.SetBytesProcessed(state.iterations() * n * t * 5 * static_cast<Index>(sizeof(double)));
}

void BM_GrpoLossAndGradient(benchmark::State& state) {
  const Index n = state.range(0), t = state.range(1);
  const auto pool = make_pool(n, t, 2);
  lrft::rl::GrpoOptions options;
  options.kl = static_cast<lrft::rl::KlEstimator>(state.range(2));
  Matrix grad(n, t);
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& b = pool[i++ % pool.size()];
    auto r = lrft::rl::grpo_loss(
        lrft::rl::GrpoBatch<double>{b.logp, b.old_logp, b.ref_logp, b.mask, b.advantages}, options,
        grad);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(grad.data());
    benchmark::ClobberMemory();
  }
  set_counters(state, n, t);
  state.SetLabel(std::string("kl=") + std::string(lrft::rl::to_string(options.kl)));
}
BENCHMARK(BM_GrpoLossAndGradient)
    ->Args({1024, 64, static_cast<int>(lrft::rl::KlEstimator::k3)})
    ->Args({1024, 64, static_cast<int>(lrft::rl::KlEstimator::k1)})
    ->Args({256, 256, static_cast<int>(lrft::rl::KlEstimator::k3)});

void BM_GrpoLossOnly(benchmark::State& state) {
  const Index n = state.range(0), t = state.range(1);
  const auto pool = make_pool(n, t, 2);
  const lrft::rl::GrpoOptions options;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& b = pool[i++ % pool.size()];
    auto r = lrft::rl::grpo_loss(
        lrft::rl::GrpoBatch<double>{b.logp, b.old_logp, b.ref_logp, b.mask, b.advantages}, options);
    benchmark::DoNotOptimize(r);
  }
  set_counters(state, n, t);
}
BENCHMARK(BM_GrpoLossOnly)->Args({1024, 64});

// The yardstick: the same four input arrays copied, plus one more array's worth (the gradient).
void BM_MemcpySameArrays(benchmark::State& state) {
  const Index n = state.range(0), t = state.range(1);
  const auto pool = make_pool(n, t, 2);
  const auto bytes = static_cast<std::size_t>(n * t) * sizeof(double);
  std::vector<double> out(static_cast<std::size_t>(n * t) * 5);
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& b = pool[i++ % pool.size()];
    std::memcpy(out.data(), b.logp.data(), bytes);
    std::memcpy(out.data() + n * t, b.old_logp.data(), bytes);
    std::memcpy(out.data() + 2 * n * t, b.ref_logp.data(), bytes);
    std::memcpy(out.data() + 3 * n * t, b.mask.data(), bytes);
    std::memcpy(out.data() + 4 * n * t, b.logp.data(), bytes);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  set_counters(state, n, t);
}
BENCHMARK(BM_MemcpySameArrays)->Args({1024, 64})->Args({256, 256});

}  // namespace
