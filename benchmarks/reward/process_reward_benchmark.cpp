// The process reward of one completion (H = 10, D = 7, a FAST tokenizer fitted on smooth
// chunks) once the target is decoded, and of a batch of 128 prompts x 8 completions on all
// cores. Target: at least 1 million completion rewards per second per core.
#include <lrft/core/rng.hpp>
#include <lrft/reward/fast_decoder.hpp>
#include <lrft/reward/process_reward.hpp>
#include <lrft/tokenizer/fast.hpp>

#include "support/chunks.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace {

using lrft::core::ActionChunk;
using lrft::core::Index;
using lrft::core::TokenIds;
using lrft::tokenizer::FastTokenizer;
using Reward = lrft::reward::ProcessReward<FastTokenizer>;

using lrft::testing_support::smooth_sine_chunks;

struct Fixture {
  FastTokenizer tokenizer;
  std::vector<Reward::Target> targets;  // one per prompt
  std::vector<TokenIds> completions;    // 8 per prompt: the target's chunk, perturbed
};

const Fixture& fixture() {
  static const Fixture f = [] {
    lrft::core::Rng rng(3);
    const auto train = smooth_sine_chunks(rng, 400);
    lrft::tokenizer::FastFitOptions fit;
    fit.vocab_size = 1024;
    Fixture out{FastTokenizer::fit(train, fit), {}, {}};
    const Reward reward(out.tokenizer);
    const auto prompts = smooth_sine_chunks(rng, 128);
    for (const auto& chunk : prompts) {
      out.targets.push_back(reward.make_target(*out.tokenizer.encode(chunk), chunk));
      for (int g = 0; g < 8; ++g) {
        ActionChunk noisy = chunk;
        for (Index k = 0; k < noisy.size(); ++k)
          noisy(k) = std::clamp(noisy(k) + rng.normal(0.0, 0.05 * g), -1.0, 1.0);
        out.completions.push_back(*out.tokenizer.encode(noisy));
      }
    }
    return out;
  }();
  return f;
}

void BM_ProcessRewardOneCompletion(benchmark::State& state) {
  const auto& f = fixture();
  const Reward reward(f.tokenizer);
  Reward::Workspace ws;
  std::size_t i = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % f.completions.size();
    auto b = reward.score(f.completions[k], f.targets[k / 8], ws);
    benchmark::DoNotOptimize(b);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ProcessRewardOneCompletion);

// The decoder's share of one reward: FastTokenizer::decode_into alone on the same completions.
void BM_FastDecodeOnly(benchmark::State& state) {
  const auto& f = fixture();
  FastTokenizer::Scratch scratch;
  ActionChunk out(10, 7);
  std::size_t i = 0;
  for (auto _ : state) {
    auto r =
        f.tokenizer.decode_into(f.completions[i++ % f.completions.size()], {10, 7}, out, scratch);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_FastDecodeOnly);

void BM_ProcessRewardBatch128x8(benchmark::State& state) {
  const auto& f = fixture();
  const Reward reward(f.tokenizer);
  std::vector<lrft::reward::RewardBreakdown<double>> out(f.completions.size());
  for (auto _ : state) {
    reward.score_batch(f.targets, f.completions, out, static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * static_cast<Index>(f.completions.size()));
}
BENCHMARK(BM_ProcessRewardBatch128x8)->Arg(1)->Arg(0)->UseRealTime();

void BM_DecodeTargets128(benchmark::State& state) {
  const auto& f = fixture();
  const Reward reward(f.tokenizer);
  std::vector<TokenIds> ids;
  for (const auto& t : f.targets) ids.push_back(t.ids);
  for (auto _ : state) {
    auto targets = reward.decode_targets(ids, {10, 7});
    benchmark::DoNotOptimize(targets.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<Index>(ids.size()));
}
BENCHMARK(BM_DecodeTargets128)->UseRealTime();

}  // namespace
