// FormatConstraint: the cost per generated token of one update (advance) and one mask query,
// replaying valid completions (FAST encodings of smooth random walks) for vocabularies of 512,
// 1024 and 2048 tokens and chunks of 5 x 7 and 10 x 7; and the cost of building the tables.
// Mask queries: mask_logits over a float row of V + 1 logits (the policy's, eos last), the
// bitset of allowed action ids, and mask_logits computed token by token (no bitset tables).
#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/format_constraint.hpp>

#include "support/chunks.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdint>
#include <map>
#include <span>
#include <utility>
#include <vector>

namespace {

using lrft::core::TokenId;
using lrft::tokenizer::FastTokenizer;
using lrft::tokenizer::FormatConstraint;

struct ConstraintFixture {
  FastTokenizer tok;
  std::vector<lrft::core::TokenIds> ids;  // valid completions to replay
};

const ConstraintFixture& constraint_fixture(long vocab, long h) {
  static std::map<std::pair<long, long>, ConstraintFixture> cache;
  auto it = cache.find({vocab, h});
  if (it == cache.end()) {
    auto chunks = lrft::testing_support::random_walks(2000, h, 7, 7);
    auto tok = FastTokenizer::fit(
        chunks, lrft::tokenizer::FastFitOptions{.vocab_size = static_cast<std::size_t>(vocab)});
    std::vector<lrft::core::TokenIds> ids;
    for (std::size_t i = 0; i < 256; ++i) ids.push_back(*tok.encode(chunks[i]));
    it =
        cache.emplace(std::pair{vocab, h}, ConstraintFixture{std::move(tok), std::move(ids)}).first;
  }
  return it->second;
}

// args {V, H, query}: query 0 mask_logits, 1 allowed_actions, 2 mask_logits token by token.
void BM_FormatConstraintStep(benchmark::State& state) {
  const auto& f = constraint_fixture(state.range(0), state.range(1));
  const int query = static_cast<int>(state.range(2));
  const auto eos = static_cast<TokenId>(f.tok.vocab_size());
  lrft::tokenizer::FormatConstraintOptions options{.eos_id = eos};
  if (query == 2) options.max_table_bytes = 0;
  const FormatConstraint constraint(f.tok, {state.range(1), 7}, options);
  std::vector<float> row(f.tok.vocab_size() + 1, 0.5f);
  std::vector<std::uint64_t> bits((f.tok.vocab_size() + 63) / 64);
  std::size_t i = 0;
  std::int64_t tokens = 0;
  for (auto _ : state) {
    const auto& ids = f.ids[i++ % f.ids.size()];
    auto s = constraint.start(96);
    for (std::size_t k = 0; k <= ids.size(); ++k) {
      if (query == 1) {
        constraint.allowed_actions(s, bits);
        benchmark::DoNotOptimize(bits.data());
      } else {
        constraint.mask_logits(s, std::span<float>(row));
        benchmark::DoNotOptimize(row.data());
      }
      auto r = constraint.advance(s, k < ids.size() ? ids[k] : eos);
      benchmark::DoNotOptimize(r);
    }
    benchmark::ClobberMemory();
    tokens += static_cast<std::int64_t>(ids.size()) + 1;
  }
  state.SetItemsProcessed(tokens);
  state.counters["ns/token"] =
      benchmark::Counter(static_cast<double>(tokens) * 1e-9,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_FormatConstraintStep)
    ->ArgNames({"V", "H", "query"})
    ->ArgsProduct({{512, 1024, 2048}, {5, 10}, {0, 1, 2}});

// Building the tables once per tokenizer and shape: args {V, H}.
void BM_FormatConstraintBuild(benchmark::State& state) {
  const auto& f = constraint_fixture(state.range(0), state.range(1));
  for (auto _ : state) {
    const FormatConstraint constraint(f.tok, {state.range(1), 7},
                                      {.eos_id = static_cast<TokenId>(f.tok.vocab_size())});
    benchmark::DoNotOptimize(constraint.min_tokens());
  }
}
BENCHMARK(BM_FormatConstraintBuild)
    ->ArgNames({"V", "H"})
    ->ArgsProduct({{512, 1024, 2048}, {5, 10}})
    ->Unit(benchmark::kMillisecond);

}  // namespace
