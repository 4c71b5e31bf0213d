// FastTokenizer: full encode, decode_into (the reward layer's hot path) and check for
// (H, D) in {(10, 7), (50, 14)}, and fit on 10k chunks; inputs are smooth random walks.
#include <lrft/core/json_io.hpp>
#include <lrft/core/npy.hpp>
#include <lrft/tokenizer/fast.hpp>

#include "support/chunks.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace {

using lrft::testing_support::random_walks;

struct Fixture {
  std::vector<lrft::core::ActionChunk> chunks;
  lrft::tokenizer::FastTokenizer tok;
  std::vector<lrft::core::TokenIds> ids;
};

const Fixture& fixture(long h, long d) {
  static std::map<std::pair<long, long>, Fixture> cache;
  auto it = cache.find({h, d});
  if (it == cache.end()) {
    auto chunks = random_walks(2000, h, d, 7);
    auto tok = lrft::tokenizer::FastTokenizer::fit(
        chunks, lrft::tokenizer::FastFitOptions{.vocab_size = 2048});
    std::vector<lrft::core::TokenIds> ids;
    for (const auto& c : chunks) ids.push_back(*tok.encode(c));
    it = cache.emplace(std::pair{h, d}, Fixture{std::move(chunks), std::move(tok), std::move(ids)})
             .first;
  }
  return it->second;
}

void BM_FastEncode(benchmark::State& state) {
  const auto& f = fixture(state.range(0), state.range(1));
  lrft::tokenizer::FastTokenizer::Scratch scratch;
  lrft::core::TokenIds ids;
  std::size_t i = 0;
  for (auto _ : state) {
    if (i % f.chunks.size() == 0)
      scratch.bpe.clear_cache();  // each pass starts cold (see BM_BpeEncode)
    const auto r = f.tok.encode_into(f.chunks[i++ % f.chunks.size()], ids, scratch);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(ids.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_FastEncode)->Args({10, 7})->Args({50, 14});

void BM_FastDecode(benchmark::State& state) {
  const auto& f = fixture(state.range(0), state.range(1));
  const lrft::core::ChunkShape shape{state.range(0), state.range(1)};
  lrft::tokenizer::FastTokenizer::Scratch scratch;
  lrft::core::ActionChunk out;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto r = f.tok.decode_into(f.ids[i++ % f.ids.size()], shape, out, scratch);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_FastDecode)->Args({10, 7})->Args({50, 14});

void BM_FastCheck(benchmark::State& state) {
  const auto& f = fixture(state.range(0), state.range(1));
  const lrft::core::ChunkShape shape{state.range(0), state.range(1)};
  lrft::tokenizer::FastTokenizer::Scratch scratch;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto r = f.tok.check(f.ids[i++ % f.ids.size()], shape, scratch);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_FastCheck)->Args({10, 7})->Args({50, 14});

void BM_FastFit10k(benchmark::State& state) {
  const auto chunks = random_walks(10000, 10, 7, 9);
  for (auto _ : state) {
    auto tok = lrft::tokenizer::FastTokenizer::fit(
        chunks, lrft::tokenizer::FastFitOptions{.vocab_size = 1024, .threads = 1});
    benchmark::DoNotOptimize(tok.vocab_size());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * 10000);
}
BENCHMARK(BM_FastFit10k)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

// The same work as benchmarks/compare/run times with scipy + Hugging Face tokenizers, on its
// data: LRFT_COMPARE_DIR holds chunks.npy (N x H x D), strings.json (the chr() strings) and a
// tokenizer directory tok/ (trained by Hugging Face). Registered only when the variable is set.
namespace {

struct CompareData {
  std::vector<lrft::core::ActionChunk> chunks;
  std::vector<std::string> strings;
  std::optional<lrft::tokenizer::FastTokenizer> tok;
  std::vector<lrft::core::TokenIds> ids;
};

const CompareData& compare_data() {
  static const CompareData data = [] {
    CompareData d;
    const std::filesystem::path dir = std::getenv("LRFT_COMPARE_DIR");
    const auto array = lrft::core::read_npy(dir / "chunks.npy");
    const auto n = array.shape.at(0);
    const auto h = static_cast<long>(array.shape.at(1));
    const auto dim = static_cast<long>(array.shape.at(2));
    for (std::size_t i = 0; i < n; ++i) {
      lrft::core::ActionChunk c(h, dim);
      for (long t = 0; t < h; ++t) {
        for (long j = 0; j < dim; ++j)
          c(t, j) = array.data[(i * static_cast<std::size_t>(h) + static_cast<std::size_t>(t)) *
                                   static_cast<std::size_t>(dim) +
                               static_cast<std::size_t>(j)];
      }
      d.chunks.push_back(c);
    }
    d.strings = lrft::core::read_json_file(dir / "strings.json").get<std::vector<std::string>>();
    const char* which = std::getenv("LRFT_COMPARE_TOKENIZER");
    d.tok = lrft::tokenizer::FastTokenizer::load(dir / (which != nullptr ? which : "tok"));
    for (const auto& c : d.chunks) d.ids.push_back(*d.tok->encode(c));
    return d;
  }();
  return data;
}

void BM_CompareEncode(benchmark::State& state) {
  const auto& d = compare_data();
  lrft::tokenizer::FastTokenizer::Scratch scratch;
  lrft::core::TokenIds ids;
  std::size_t i = 0;
  for (auto _ : state) {
    // Each pass over the 2000 chunks starts with an empty word cache, as the reference encodes
    // each chunk once: hits come only from words repeated across different chunks.
    if (i % d.chunks.size() == 0) scratch.bpe.clear_cache();
    const auto r = d.tok->encode_into(d.chunks[i++ % d.chunks.size()], ids, scratch);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(ids.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}

void BM_CompareDecode(benchmark::State& state) {
  const auto& d = compare_data();
  const lrft::core::ChunkShape shape{d.chunks[0].rows(), d.chunks[0].cols()};
  lrft::tokenizer::FastTokenizer::Scratch scratch;
  lrft::core::ActionChunk out;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto r = d.tok->decode_into(d.ids[i++ % d.ids.size()], shape, out, scratch);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}

// The whole batch per call, on every core (encode_batch and decode_batch with threads = 0; each
// call's workers start with empty word caches). Items: chunks; the counter batch_chunks gives
// the per-chunk time to benchmarks/compare.
void BM_CompareEncodeBatch(benchmark::State& state) {
  const auto& d = compare_data();
  for (auto _ : state) {
    const auto results = d.tok->encode_batch(d.chunks);
    benchmark::DoNotOptimize(results.data());
  }
  state.counters["batch_chunks"] = static_cast<double>(d.chunks.size());
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * d.chunks.size()));
}

void BM_CompareDecodeBatch(benchmark::State& state) {
  const auto& d = compare_data();
  const lrft::core::ChunkShape shape{d.chunks[0].rows(), d.chunks[0].cols()};
  for (auto _ : state) {
    const auto results = d.tok->decode_batch(d.ids, shape);
    benchmark::DoNotOptimize(results.data());
  }
  state.counters["batch_chunks"] = static_cast<double>(d.chunks.size());
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * d.chunks.size()));
}

// Hugging Face's train(files) uses BpeTrainer's defaults; so does this.
void BM_CompareTrainDefaults(benchmark::State& state) {
  const auto& d = compare_data();
  for (auto _ : state) {
    auto bpe = lrft::tokenizer::train_bpe(d.strings, lrft::tokenizer::BpeTrainerOptions{});
    benchmark::DoNotOptimize(bpe.vocab_size());
  }
  state.SetItemsProcessed(
      static_cast<std::int64_t>(state.iterations() * static_cast<std::int64_t>(d.strings.size())));
}

// Fits FAST (UniversalActionProcessor.fit's options) on train_chunks.npy and saves it to
// lrft_tok/, for the comparison to time both sides with a FAST-trained vocabulary.
void BM_CompareFit(benchmark::State& state) {
  const std::filesystem::path dir = std::getenv("LRFT_COMPARE_DIR");
  const auto array = lrft::core::read_npy(dir / "train_chunks.npy");
  const auto n = array.shape.at(0);
  const auto h = static_cast<long>(array.shape.at(1));
  const auto dim = static_cast<long>(array.shape.at(2));
  std::vector<lrft::core::ActionChunk> chunks;
  for (std::size_t i = 0; i < n; ++i) {
    chunks.push_back(
        Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            array.data.data() + i * static_cast<std::size_t>(h * dim), h, dim));
  }
  std::optional<lrft::tokenizer::FastTokenizer> tok;
  for (auto _ : state) {
    tok =
        lrft::tokenizer::FastTokenizer::fit(chunks, lrft::tokenizer::FastFitOptions{.threads = 1});
    benchmark::DoNotOptimize(tok->vocab_size());
  }
  tok->save(dir / "lrft_tok");
  state.SetItemsProcessed(
      static_cast<std::int64_t>(state.iterations() * static_cast<std::int64_t>(n)));
}

[[maybe_unused]] const bool compare_registered = [] {
  if (std::getenv("LRFT_COMPARE_DIR") == nullptr) return false;
  benchmark::RegisterBenchmark("BM_CompareFit", BM_CompareFit)
      ->Unit(benchmark::kMillisecond)
      ->Iterations(1);
  benchmark::RegisterBenchmark("BM_CompareEncode", BM_CompareEncode);
  benchmark::RegisterBenchmark("BM_CompareDecode", BM_CompareDecode);
  benchmark::RegisterBenchmark("BM_CompareEncodeBatch", BM_CompareEncodeBatch)->UseRealTime();
  benchmark::RegisterBenchmark("BM_CompareDecodeBatch", BM_CompareDecodeBatch)->UseRealTime();
  benchmark::RegisterBenchmark("BM_CompareTrainDefaults", BM_CompareTrainDefaults)
      ->Unit(benchmark::kMillisecond)
      ->Iterations(3);
  return true;
}();

}  // namespace
