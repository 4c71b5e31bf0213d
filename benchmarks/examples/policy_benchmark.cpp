// The example policy: training throughput (tokens/s) and the share of the machine's peak
// FLOP/s that a forward + backward pass reaches, AdamW, sampling throughput (completions/s),
// and one generic GRPO step (rl::grpo_step) through GrpoPolicy, batched and one completion at
// a time.
//
// FLOPs are counted analytically: only the matrix products, 2 flops per multiply-add, with
// causal attention credited for the T(T+1)/2 query-key pairs it needs (not the T^2 it computes);
// backward = 2 x forward. Element-wise work (LayerNorm, softmax, GELU) is not counted.
//
// Peak (see docs/policy.md), per core, FP32:
//  - nominal: GHz x flops per cycle = 2.096 GHz (the frequency /proc/cpuinfo reports) x 64
//    (AMD Zen 5, family 26, AVX-512: two 512-bit FMA pipes x 16 lanes x 2 flops) = 134.1
//    GFLOP/s; override with LRFT_PEAK_GFLOPS_PER_CORE;
//  - measured: what a register-resident AVX-512 FMA loop sustains on this core (BM_FmaPeak; the
//    same loop runs once at start-up to calibrate). It is higher than the nominal figure when
//    the core runs above its nominal clock (boost), so it is the stricter yardstick.
// Times and rates are process CPU time (all threads), because the machine is shared: real time
// measures how many other jobs run, CPU time what our threads did with the cores they got.
// peak_share = flops per CPU-second / per-core peak; with 2 threads this is the share of a
// 2-core peak the run would reach if it had both cores to itself (spin-waits count against it).
#include "policy/grpo_adapter.hpp"
#include "policy/policy.hpp"
#include "support/single_call_view.hpp"
#include "support/toy_rewards.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/rl/grpo_step.hpp>

#include <benchmark/benchmark.h>
#include <Eigen/Core>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <ctime>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace {

using lrft::core::Index;
using lrft::core::TokenIds;
using namespace lrft::examples::policy;

double nominal_peak_per_core() {
  if (const char* env = std::getenv("LRFT_PEAK_GFLOPS_PER_CORE")) return std::atof(env) * 1e9;
  return 2.096e9 * 64.0;
}

#if defined(__AVX512F__)
// Flops of `rounds` x 12 independent 512-bit FMAs (register resident, latency hidden).
double fma_loop(long rounds) {
  __m512 acc[12];
  for (int k = 0; k < 12; ++k) acc[k] = _mm512_set1_ps(static_cast<float>(k) * 1e-3f);
  const __m512 x = _mm512_set1_ps(0.999f), y = _mm512_set1_ps(1e-4f);
  for (long r = 0; r < rounds; ++r) {
    for (int k = 0; k < 12; ++k) acc[k] = _mm512_fmadd_ps(acc[k], x, y);
  }
  benchmark::DoNotOptimize(acc);
  return 2.0 * 16 * 12 * static_cast<double>(rounds);
}

// The calling thread's CPU time: the FMA loop's timer, immune to other processes' load.
double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
#endif

// The per-core FP32 peak measured once with the FMA loop (best of 5), or the nominal one
// without AVX-512.
double measured_peak_per_core() {
  static const double peak = [] {
#if defined(__AVX512F__)
    double best = 0;
    for (int trial = 0; trial < 5; ++trial) {
      const double start = thread_cpu_seconds();
      const double flops = fma_loop(2'000'000);
      best = std::max(best, flops / (thread_cpu_seconds() - start));
    }
    return best;
#else
    return nominal_peak_per_core();
#endif
  }();
  return peak;
}

void set_flop_counters(benchmark::State& state, double flops) {
  using benchmark::Counter;
  state.counters["GFLOP/s"] = Counter(flops / 1e9, Counter::kIsIterationInvariantRate);
  state.counters["peak_share"] =
      Counter(flops / measured_peak_per_core(), Counter::kIsIterationInvariantRate);
  state.counters["peak_share_nominal"] =
      Counter(flops / nominal_peak_per_core(), Counter::kIsIterationInvariantRate);
}

PolicyConfig bench_config(Index layers) {
  PolicyConfig c;  // the defaults: d_model 128, 4 heads, d_ff 512, context 96
  c.layers = layers;
  c.action_vocab = 1024;
  c.word_vocab = 64;
  c.state_dim = 8;
  return c;
}

// The trainer's default policy (examples/trainer: d_model 64, 2 layers, 4 heads, d_ff 256, a
// FAST vocabulary of 512, the simulator's 46-dimensional state), with 12 word slots and room
// for completions of 48 tokens.
PolicyConfig policy_config_of_trainer() {
  PolicyConfig c;
  c.d_model = 64;
  c.layers = 2;
  c.heads = 4;
  c.d_ff = 256;
  c.action_vocab = 512;
  c.word_vocab = 64;
  c.state_dim = 46;
  c.max_words = 12;
  c.context = c.prefix_length() + 49;
  return c;
}

// Forward matrix-product flops of one teacher-forced pass over B sequences of L tokens.
double forward_flops(const PolicyConfig& c, Index batch, Index length) {
  const double b = static_cast<double>(batch);
  const double t = static_cast<double>(c.prefix_length() + length);
  const double n = b * t;
  const double d = static_cast<double>(c.d_model);
  const double ff = static_cast<double>(c.d_ff);
  double per_layer = 2 * n * d * 3 * d          // qkv
                     + 2 * b * d * t * (t + 1)  // K^T Q and V P over the causal pairs
                     + 2 * n * d * d            // output projection
                     + 4 * n * d * ff;          // MLP
  const double head =
      2 * b * static_cast<double>(length) * d * static_cast<double>(c.output_vocab());
  const double state = 2 * b * d * static_cast<double>(c.state_tokens * c.state_dim);
  return static_cast<double>(c.layers) * per_layer + head + state;
}

struct TrainingPool {
  std::vector<std::vector<float>> states;
  std::vector<std::vector<std::int32_t>> words;
  std::vector<TokenIds> completions;
  std::vector<std::vector<Sequence<float>>> batches;

  TrainingPool(const PolicyConfig& c, Index batch, Index length, int count) {
    lrft::core::Rng rng(7);
    const auto total = static_cast<std::size_t>(batch * count);
    states.resize(total);
    words.resize(total);
    completions.resize(total);
    for (std::size_t i = 0; i < total; ++i) {
      for (Index k = 0; k < c.state_dim; ++k) states[i].push_back(static_cast<float>(rng.normal()));
      const auto n_words = 4 + rng.below(8);
      for (std::uint64_t w = 0; w < n_words; ++w)
        words[i].push_back(
            static_cast<std::int32_t>(2 + rng.below(static_cast<std::uint64_t>(c.word_vocab - 2))));
      for (Index j = 0; j + 1 < length; ++j)
        completions[i].push_back(static_cast<lrft::core::TokenId>(
            rng.below(static_cast<std::uint64_t>(c.action_vocab))));
      completions[i].push_back(static_cast<lrft::core::TokenId>(c.eos_id()));
    }
    for (int p = 0; p < count; ++p) {
      std::vector<Sequence<float>> seqs;
      for (Index b = 0; b < batch; ++b) {
        const auto i = static_cast<std::size_t>(p * batch + b);
        seqs.push_back({{states[i], words[i]}, completions[i], {}});
      }
      batches.push_back(std::move(seqs));
    }
  }
};

void set_threads(int threads, TransformerPolicy<float>& policy) {
  Eigen::setNbThreads(threads);
  policy.set_threads(threads);
}

// Times `pass(batch, gradient)` (one cross-entropy forward + backward, returning the loss) over
// a pool of batches, after one warm-up pass that first touches the scratch buffers, and sets the
// tokens/s and FLOP counters of a training pass.
template <typename Pass>
void time_training_pass(benchmark::State& state, const PolicyConfig& config, Index batch,
                        Index length, Pass&& pass) {
  const TrainingPool pool(config, batch, length, 4);
  Eigen::VectorXf gradient;
  (void)pass(pool.batches[0], gradient);
  std::size_t i = 0;
  for (auto _ : state) {
    float loss = pass(pool.batches[i++ % pool.batches.size()], gradient);
    benchmark::DoNotOptimize(loss);
    benchmark::DoNotOptimize(gradient.data());
    benchmark::ClobberMemory();
  }
  using benchmark::Counter;
  state.counters["tokens/s"] =
      Counter(static_cast<double>(batch * length), Counter::kIsIterationInvariantRate);
  set_flop_counters(state, 3.0 * forward_flops(config, batch, length));
}

// One forward + backward pass of the cross-entropy: args {batch, completion length, layers,
// threads}.
void BM_TrainForwardBackward(benchmark::State& state) {
  const Index batch = state.range(0), length = state.range(1), layers = state.range(2);
  const int threads = static_cast<int>(state.range(3));
  const PolicyConfig config = bench_config(layers);
  TransformerPolicy<float> policy(config, 1);
  set_threads(threads, policy);
  Tape<float> tape;
  time_training_pass(state, config, batch, length,
                     [&](const auto& seqs, Eigen::VectorXf& gradient) {
                       return policy.cross_entropy(seqs, &gradient, tape);
                     });
}
BENCHMARK(BM_TrainForwardBackward)
    ->ArgNames({"B", "L", "layers", "threads"})
    ->Args({64, 32, 2, 1})
    ->Args({64, 32, 2, 2})
    ->Args({64, 32, 4, 1})
    ->Args({64, 32, 4, 2})
    ->Args({16, 32, 2, 1})
    ->Args({128, 64, 2, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

// Forward + backward as data-parallel shards (one per thread, one join per pass):
// args {batch, completion length, layers, shards}.
void BM_TrainDataParallel(benchmark::State& state) {
  const Index batch = state.range(0), length = state.range(1), layers = state.range(2);
  const int shards = static_cast<int>(state.range(3));
  const PolicyConfig config = bench_config(layers);
  TransformerPolicy<float> policy(config, 1);
  ShardedTape<float> tapes;
  time_training_pass(
      state, config, batch, length, [&](const auto& seqs, Eigen::VectorXf& gradient) {
        return data_parallel_cross_entropy(policy, std::span(seqs), &gradient, tapes, shards);
      });
}
BENCHMARK(BM_TrainDataParallel)
    ->ArgNames({"B", "L", "layers", "shards"})
    ->Args({64, 32, 2, 2})
    ->Args({64, 32, 4, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

// The forward pass alone (log-probabilities for GRPO's ratio and KL).
void BM_LogProbsForward(benchmark::State& state) {
  const Index batch = state.range(0), length = state.range(1);
  const int threads = static_cast<int>(state.range(2));
  const PolicyConfig config = bench_config(2);
  TransformerPolicy<float> policy(config, 1);
  set_threads(threads, policy);
  const TrainingPool pool(config, batch, length, 4);
  Tape<float> tape;
  (void)policy.log_probs(pool.batches[0], 0.8f, tape);  // warm-up
  std::size_t i = 0;
  for (auto _ : state) {
    auto logp = policy.log_probs(pool.batches[i++ % pool.batches.size()], 0.8f, tape);
    benchmark::DoNotOptimize(logp.data());
    benchmark::ClobberMemory();
  }
  using benchmark::Counter;
  state.counters["tokens/s"] =
      Counter(static_cast<double>(batch * length), Counter::kIsIterationInvariantRate);
  set_flop_counters(state, forward_flops(config, batch, length));
}
BENCHMARK(BM_LogProbsForward)
    ->ArgNames({"B", "L", "threads"})
    ->Args({64, 32, 1})
    ->Args({64, 32, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

// One AdamW step over all parameters (default shape, 2 layers).
void BM_AdamWStep(benchmark::State& state) {
  const PolicyConfig config = bench_config(2);
  TransformerPolicy<float> policy(config, 1);
  AdamW<float> adam(policy.parameter_count(), AdamWOptions{}, decay_mask<float>(policy.layout()));
  std::vector<Eigen::VectorXf> pool;
  lrft::core::Rng rng(3);
  for (int i = 0; i < 4; ++i) {
    pool.push_back(Eigen::VectorXf::NullaryExpr(
        policy.parameter_count(), [&] { return static_cast<float>(rng.normal(0.0, 1e-3)); }));
  }
  std::size_t i = 0;
  for (auto _ : state) {
    adam.step(policy.parameters(), pool[i++ % pool.size()]);
    benchmark::DoNotOptimize(policy.parameters().data());
  }
  state.SetItemsProcessed(state.iterations() * policy.parameter_count());
}
BENCHMARK(BM_AdamWStep)->Unit(benchmark::kMicrosecond);

// Sampling G completions of exactly L tokens for one prompt, batched with the KV cache:
// args {G, L, threads}.
void BM_SampleGroup(benchmark::State& state) {
  const Index group = state.range(0), length = state.range(1);
  const int threads = static_cast<int>(state.range(2));
  const PolicyConfig config = bench_config(2);
  TransformerPolicy<float> policy(config, 1);
  set_threads(threads, policy);
  const TrainingPool pool(config, group, 2, 4);
  std::vector<std::vector<Prompt<float>>> prompts;
  for (const auto& batch : pool.batches) {
    std::vector<Prompt<float>> p;
    for (Index g = 0; g < group; ++g) p.push_back(batch[0].prompt);  // G copies of one prompt
    prompts.push_back(std::move(p));
  }
  SamplingOptions<float> options;
  options.temperature = 0.8;
  options.min_tokens = length;
  options.max_tokens = length;
  lrft::core::Rng rng(11);
  KvCache<float> cache;
  (void)sample(policy, std::span<const Prompt<float>>(prompts[0]), options, rng,
               &cache);  // warm-up
  std::size_t i = 0;
  for (auto _ : state) {
    auto out = sample(policy, std::span<const Prompt<float>>(prompts[i++ % prompts.size()]),
                      options, rng, &cache);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  using benchmark::Counter;
  state.counters["completions/s"] =
      Counter(static_cast<double>(group), Counter::kIsIterationInvariantRate);
  state.counters["tokens/s"] =
      Counter(static_cast<double>(group * length), Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_SampleGroup)
    ->ArgNames({"G", "L", "threads"})
    ->Args({8, 32, 1})
    ->Args({8, 32, 2})
    ->Args({64, 32, 2})
    ->Args({1, 32, 1})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

// Sampling as data-parallel shards (one per thread, each single-threaded): args {G, L, shards}.
void BM_SampleParallel(benchmark::State& state) {
  const Index group = state.range(0), length = state.range(1);
  const int shards = static_cast<int>(state.range(2));
  const PolicyConfig config = bench_config(2);
  const TransformerPolicy<float> policy(config, 1);
  const TrainingPool pool(config, group, 2, 4);
  std::vector<std::vector<Prompt<float>>> prompts;
  for (const auto& batch : pool.batches) {
    std::vector<Prompt<float>> p;
    for (Index g = 0; g < group; ++g) p.push_back(batch[0].prompt);
    prompts.push_back(std::move(p));
  }
  SamplingOptions<float> options;
  options.temperature = 0.8;
  options.min_tokens = length;
  options.max_tokens = length;
  lrft::core::Rng rng(11);
  std::vector<KvCache<float>> caches;
  (void)sample_parallel(policy, std::span<const Prompt<float>>(prompts[0]), options, rng, caches,
                        shards);
  std::size_t i = 0;
  for (auto _ : state) {
    auto out =
        sample_parallel(policy, std::span<const Prompt<float>>(prompts[i++ % prompts.size()]),
                        options, rng, caches, shards);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  using benchmark::Counter;
  state.counters["completions/s"] =
      Counter(static_cast<double>(group), Counter::kIsIterationInvariantRate);
  state.counters["tokens/s"] =
      Counter(static_cast<double>(group * length), Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_SampleParallel)
    ->ArgNames({"G", "L", "shards"})
    ->Args({8, 32, 2})
    ->Args({64, 32, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

// GrpoPolicy seen as a plain rl::Policy: grpo_step samples and scores one completion at a time
// through it (its path before rl::BatchPolicy existed).
using OneAtATime = lrft::testing_support::SingleCallView<GrpoPolicy<float>>;

// A cheap reward (the share of tokens below a target id), so that the step's time is the
// policy's: sampling, the reference's and the policy's log-probs, backward and AdamW.
using BelowTargetReward = lrft::testing_support::BelowReward;

// One GRPO step of the trainer's RFT stage: B prompts x G completions of exactly L tokens at
// temperature 0.8, KL (k3, 0.001) to a frozen reference, one AdamW step, the trainer's default
// policy (d_model 64, 2 layers, 4 heads, d_ff 256, 512 action tokens, a 46-dimensional state,
// 12 word slots): args {batched, B, G, L, shards}; batched 0 is the per-completion path
// (OneAtATime: its backward is batched over the shards all the same), 1 the rl::BatchPolicy path.
template <class P>
void run_grpo_steps(benchmark::State& state, P& policy, const P& reference, Index batch,
                    Index group) {
  PolicyConfig config = policy_config_of_trainer();
  lrft::core::Rng rng(5);
  std::vector<GrpoPolicy<float>::Prompt> prompts(static_cast<std::size_t>(batch));
  std::vector<lrft::core::TokenId> targets;
  for (auto& p : prompts) {
    for (Index k = 0; k < config.state_dim; ++k)
      p.state.push_back(static_cast<float>(rng.normal()));
    for (int w = 0; w < 9; ++w) p.words.push_back(static_cast<std::int32_t>(2 + rng.below(40)));
    targets.push_back(static_cast<lrft::core::TokenId>(rng.below(512)));
  }
  lrft::rl::GrpoStepOptions options;
  options.group_size = group;
  options.temperature = 0.8;
  options.grpo.kl_coef = 0.001;
  const BelowTargetReward reward;
  for (auto _ : state) {
    auto stats = lrft::rl::grpo_step(policy, reference, reward,
                                     std::span<const GrpoPolicy<float>::Prompt>(prompts),
                                     std::span<const lrft::core::TokenId>(targets), rng, options);
    if (!stats) state.SkipWithError(stats.error().message.c_str());
    benchmark::DoNotOptimize(stats);
    benchmark::ClobberMemory();
  }
  using benchmark::Counter;
  state.counters["completions/s"] =
      Counter(static_cast<double>(batch * group), Counter::kIsIterationInvariantRate);
}

void BM_GrpoStep(benchmark::State& state) {
  const bool batched = state.range(0) != 0;
  const Index batch = state.range(1), group = state.range(2), length = state.range(3);
  const int shards = static_cast<int>(state.range(4));
  Eigen::setNbThreads(1);
  TransformerPolicy<float> model(policy_config_of_trainer(), 1);
  model.set_threads(1);
  GrpoPolicy<float>::Options options;
  options.adamw = {.learning_rate = 3e-5, .weight_decay = 0.0};
  options.min_tokens = length;
  options.max_tokens = length;
  options.shards = shards;
  if (batched) {
    GrpoPolicy<float> policy(model, options);
    const GrpoPolicy<float> reference(model, options);
    run_grpo_steps(state, policy, reference, batch, group);
  } else {
    OneAtATime policy(GrpoPolicy<float>(model, options));
    const OneAtATime reference = policy.snapshot();
    run_grpo_steps(state, policy, reference, batch, group);
  }
}
BENCHMARK(BM_GrpoStep)
    ->ArgNames({"batched", "B", "G", "L", "shards"})
    ->Args({0, 8, 8, 16, 1})
    ->Args({1, 8, 8, 16, 1})
    ->Args({0, 8, 8, 16, 2})
    ->Args({1, 8, 8, 16, 2})
    ->Args({0, 8, 8, 40, 2})
    ->Args({1, 8, 8, 40, 2})
    ->Args({0, 16, 8, 16, 2})
    ->Args({1, 16, 8, 16, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

// The two calls grpo_step makes of GrpoPolicy, for B 8 x G 8 completions of exactly L tokens
// (the trainer's default policy): args {call, batched, L, shards}; call 0 samples the 64
// completions (sample_batch, or sample per completion), call 1 teacher-forces them
// (log_probs_batch, or log_probs per completion).
void BM_GrpoPolicyCalls(benchmark::State& state) {
  const bool log_probs = state.range(0) != 0, batched = state.range(1) != 0;
  const Index length = state.range(2);
  const int shards = static_cast<int>(state.range(3));
  const std::size_t batch = 8, group = 8, n = batch * group;
  Eigen::setNbThreads(1);
  TransformerPolicy<float> model(policy_config_of_trainer(), 1);
  model.set_threads(1);
  GrpoPolicy<float>::Options options;
  options.min_tokens = length;
  options.max_tokens = length;
  options.shards = shards;
  const GrpoPolicy<float> policy(model, options);
  lrft::core::Rng rng(9);
  std::vector<GrpoPolicy<float>::Prompt> prompts(batch);
  for (auto& p : prompts) {
    for (Index k = 0; k < model.config().state_dim; ++k)
      p.state.push_back(static_cast<float>(rng.normal()));
    for (int w = 0; w < 9; ++w) p.words.push_back(static_cast<std::int32_t>(2 + rng.below(40)));
  }
  std::vector<lrft::rl::Completion> completions(n);
  std::vector<lrft::core::Rng> streams(n);
  policy.sample_batch(std::span<const GrpoPolicy<float>::Prompt>(prompts), group, 0.8,
                      std::span(streams), std::span(completions));
  std::vector<TokenIds> ids(n);
  std::vector<std::vector<double>> storage(n);
  std::vector<std::span<double>> logp(n);
  for (std::size_t i = 0; i < n; ++i) {
    ids[i] = completions[i].ids;
    storage[i].resize(ids[i].size());
    logp[i] = storage[i];
  }
  for (auto _ : state) {
    for (std::size_t i = 0; i < n; ++i) streams[i] = rng.split(i);
    if (log_probs && batched) {
      policy.log_probs_batch(std::span<const GrpoPolicy<float>::Prompt>(prompts), group,
                             std::span<const TokenIds>(ids), 0.8,
                             std::span<const std::span<double>>(logp));
    } else if (log_probs) {
      for (std::size_t i = 0; i < n; ++i)
        policy.log_probs(prompts[i / group], ids[i], 0.8, logp[i]);
    } else if (batched) {
      policy.sample_batch(std::span<const GrpoPolicy<float>::Prompt>(prompts), group, 0.8,
                          std::span(streams), std::span(completions));
    } else {
      for (std::size_t i = 0; i < n; ++i)
        policy.sample(prompts[i / group], 0.8, streams[i], completions[i]);
    }
    (void)rng();
    benchmark::DoNotOptimize(completions.data());
    benchmark::DoNotOptimize(storage.data());
    benchmark::ClobberMemory();
  }
  using benchmark::Counter;
  state.counters["completions/s"] =
      Counter(static_cast<double>(n), Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_GrpoPolicyCalls)
    ->ArgNames({"log_probs", "batched", "L", "shards"})
    ->Args({0, 0, 16, 1})
    ->Args({0, 1, 16, 1})
    ->Args({0, 1, 16, 2})
    ->Args({1, 0, 16, 1})
    ->Args({1, 1, 16, 1})
    ->Args({1, 1, 16, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

// A large float matrix product through Eigen (512^3): what Eigen's GEMM itself reaches here.
void BM_EigenGemm(benchmark::State& state) {
  const Index n = state.range(0);
  const int threads = static_cast<int>(state.range(1));
  Eigen::setNbThreads(threads);
  const Eigen::MatrixXf a = Eigen::MatrixXf::Random(n, n), b = Eigen::MatrixXf::Random(n, n);
  Eigen::MatrixXf c(n, n);
  c.noalias() = a * b;  // warm-up
  for (auto _ : state) {
    c.noalias() = a * b;
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  set_flop_counters(state,
                    2.0 * static_cast<double>(n) * static_cast<double>(n) * static_cast<double>(n));
}
BENCHMARK(BM_EigenGemm)
    ->ArgNames({"n", "threads"})
    ->Args({512, 1})
    ->Args({512, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

#if defined(__AVX512F__)
// Register-resident 512-bit FMAs on one core: 12 independent accumulators hide the FMA latency,
// so this runs at the core's real FP32 FMA throughput.
void BM_FmaPeak(benchmark::State& state) {
  double flops = 0;
  for (auto _ : state) flops = fma_loop(1000);
  using benchmark::Counter;
  state.counters["GFLOP/s"] = Counter(flops / 1e9, Counter::kIsIterationInvariantRate);
  state.counters["flops/cycle@2.096GHz"] =
      Counter(flops / 2.096e9, Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_FmaPeak);
#endif

}  // namespace
