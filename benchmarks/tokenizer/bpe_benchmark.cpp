// Byte-level BPE: encode and decode of FAST-like strings for (H, D) in {(10, 7), (50, 14)},
// training on 10k chunk-like strings with FAST's trainer options, and loading tokenizer.json.
//
// With LRFT_BPE_CORPUS (a file, one text a line) and LRFT_BPE_TOKENIZER (a tokenizer.json), the
// BM_Corpus* benchmarks encode, decode and train (BpeTrainer defaults) on exactly that data;
// benchmarks/compare/bpe_compare.js uses them to time lrft against Hugging Face.

#include <lrft/core/json_io.hpp>
#include <lrft/tokenizer/bpe.hpp>
#include <lrft/tokenizer/bpe_trainer.hpp>
#include <lrft/tokenizer/detail/utf8.hpp>

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

namespace {

using lrft::tokenizer::BpeTokenizer;
using lrft::tokenizer::BpeTrainerOptions;

// A FAST-like text: H*D code points around the shifted zero (354 for FAST+'s min_token -354),
// small offsets mostly (DCT coefficients cluster at 0), a few far ones.
std::string fast_like_text(std::mt19937& rng, int length) {
  std::geometric_distribution<int> small(0.35);
  std::uniform_int_distribution<int> coin(0, 99);
  std::uniform_int_distribution<int> far(0, 719);
  std::string text;
  for (int i = 0; i < length; ++i) {
    int cp = coin(rng) < 85 ? 354 + (coin(rng) < 50 ? 1 : -1) * small(rng) : far(rng);
    lrft::tokenizer::detail::append_utf8(static_cast<char32_t>(cp < 0 ? 0 : cp), text);
  }
  return text;
}

std::vector<std::string> fast_like_corpus(int count, int length, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<std::string> texts;
  texts.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) texts.push_back(fast_like_text(rng, length));
  return texts;
}

BpeTrainerOptions fast_options() {
  BpeTrainerOptions options;
  options.vocab_size = 1024;
  options.min_frequency = 2;
  options.max_token_length = 10000;
  for (char32_t c = 0; c < 720; ++c) options.initial_alphabet.push_back(c);
  return options;
}

// One tokenizer per chunk length, trained on 2000 chunks of that length.
const BpeTokenizer& tokenizer_for(int length) {
  static std::map<int, std::unique_ptr<BpeTokenizer>> cache;
  auto& slot = cache[length];
  if (!slot)
    slot = std::make_unique<BpeTokenizer>(
        lrft::tokenizer::train_bpe(fast_like_corpus(2000, length, 1), fast_options()));
  return *slot;
}

void BM_BpeEncode(benchmark::State& state) {
  const int length = static_cast<int>(state.range(0) * state.range(1));
  const BpeTokenizer& tok = tokenizer_for(length);
  const auto pool = fast_like_corpus(256, length, 2);
  BpeTokenizer::Scratch scratch;
  lrft::core::TokenIds ids;
  std::size_t i = 0;
  std::int64_t bytes = 0;
  for (auto _ : state) {
    // Every pass over the pool starts with an empty word cache: the words a pass hits are
    // those repeated across different texts, not those of the previous pass.
    if (i % pool.size() == 0) scratch.clear_cache();
    const std::string& text = pool[i++ % pool.size()];
    tok.encode(text, ids, scratch);
    benchmark::DoNotOptimize(ids.data());
    bytes += static_cast<std::int64_t>(text.size());
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(bytes);
}
BENCHMARK(BM_BpeEncode)->Args({10, 7})->Args({50, 14});

// One word of state.range(0) FAST-like characters, with a vocabulary whose merges are reversed
// (not monotone: no passes, no character shortcuts), so that every merge goes through the
// min-tree. Time per character should grow only with log n (O(n log n) per word).
void BM_BpeLongWordNonMonotone(benchmark::State& state) {
  static const BpeTokenizer tok = [] {
    const BpeTokenizer trained = tokenizer_for(700);
    auto merges = trained.merges();
    std::reverse(merges.begin(), merges.end());
    return BpeTokenizer::from_vocab_and_merges(trained.vocab(), merges);
  }();
  const int length = static_cast<int>(state.range(0));
  std::mt19937 rng(3);
  std::geometric_distribution<int> small(0.35);
  std::uniform_int_distribution<int> coin(0, 1);
  std::string text;  // Latin Extended letters around FAST+'s zero: one word, no pre-token splits
  for (int i = 0; i < length; ++i) {
    const int cp = std::clamp(354 + (coin(rng) != 0 ? 1 : -1) * small(rng), 0x100, 0x24F);
    lrft::tokenizer::detail::append_utf8(static_cast<char32_t>(cp), text);
  }
  BpeTokenizer::Scratch scratch;
  lrft::core::TokenIds ids;
  for (auto _ : state) {
    tok.encode(text, ids, scratch);
    benchmark::DoNotOptimize(ids.data());
  }
  state.SetItemsProcessed(state.iterations() * length);
}
BENCHMARK(BM_BpeLongWordNonMonotone)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMicrosecond);

void BM_BpeDecode(benchmark::State& state) {
  const int length = static_cast<int>(state.range(0) * state.range(1));
  const BpeTokenizer& tok = tokenizer_for(length);
  std::vector<lrft::core::TokenIds> pool;
  for (const auto& text : fast_like_corpus(256, length, 3)) pool.push_back(tok.encode(text));
  std::string bytes;
  std::size_t i = 0;
  std::int64_t total = 0;
  for (auto _ : state) {
    auto r = tok.decode_bytes(pool[i++ % pool.size()], bytes);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(bytes.data());
    total += static_cast<std::int64_t>(bytes.size());
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(total);
}
BENCHMARK(BM_BpeDecode)->Args({10, 7})->Args({50, 14});

void BM_BpeTrainFast10k(benchmark::State& state) {
  const auto corpus = fast_like_corpus(10000, 70, 4);
  const auto options = fast_options();
  for (auto _ : state) {
    auto tok = lrft::tokenizer::train_bpe(corpus, options);
    benchmark::DoNotOptimize(tok.vocab_size());
  }
  state.SetItemsProcessed(state.iterations() * 10000);
}
BENCHMARK(BM_BpeTrainFast10k)->Unit(benchmark::kMillisecond)->Iterations(3);

// The tokenizer.json text (as save() writes it: keys sorted, indented) of a FAST-like
// tokenizer of `vocab_size` tokens, trained on 10k chunks of 10 x 7.
const std::string& tokenizer_json_text(std::size_t vocab_size) {
  static std::map<std::size_t, std::string> cache;
  auto& text = cache[vocab_size];
  if (text.empty()) {
    auto options = fast_options();
    options.vocab_size = vocab_size;
    text = lrft::tokenizer::train_bpe(fast_like_corpus(10000, 70, 5), options).to_json().dump(2);
  }
  return text;
}

// Loading a tokenizer.json text as BpeTokenizer::load does once the file is read: the scan that
// builds no document for the vocabulary and merges (from_json_text), or (BM_BpeLoadDocument)
// the whole text parsed into a document first, as before it.
void BM_BpeLoadText(benchmark::State& state) {
  const std::string& text = tokenizer_json_text(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    auto tok = BpeTokenizer::from_json_text(text, "tokenizer.json");
    benchmark::DoNotOptimize(tok.vocab_size());
  }
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(text.size()));
}
BENCHMARK(BM_BpeLoadText)->Arg(1024)->Arg(2048)->Unit(benchmark::kMicrosecond);

void BM_BpeLoadDocument(benchmark::State& state) {
  const std::string& text = tokenizer_json_text(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    auto tok =
        BpeTokenizer::from_json(lrft::core::parse_json(text, "tokenizer.json"), "tokenizer.json");
    benchmark::DoNotOptimize(tok.vocab_size());
  }
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(text.size()));
}
BENCHMARK(BM_BpeLoadDocument)->Arg(1024)->Arg(2048)->Unit(benchmark::kMicrosecond);

// --- the same data as benchmarks/compare/bpe_compare.js ------------------------------------

std::vector<std::string> corpus_lines() {
  const char* path = std::getenv("LRFT_BPE_CORPUS");
  std::vector<std::string> lines;
  if (path == nullptr) return lines;
  std::ifstream in(path, std::ios::binary);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line + "\n");
  return lines;
}

void BM_CorpusEncode(benchmark::State& state) {
  const auto lines = corpus_lines();
  const char* file = std::getenv("LRFT_BPE_TOKENIZER");
  if (lines.empty() || file == nullptr) {
    state.SkipWithError("set LRFT_BPE_CORPUS and LRFT_BPE_TOKENIZER");
    return;
  }
  const auto tok = BpeTokenizer::load(file);
  BpeTokenizer::Scratch scratch;
  lrft::core::TokenIds ids;
  for (auto _ : state) {
    for (const auto& line : lines) {
      tok.encode(line, ids, scratch);
      benchmark::DoNotOptimize(ids.data());
    }
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(lines.size()));
}
BENCHMARK(BM_CorpusEncode)->Unit(benchmark::kMillisecond);

void BM_CorpusDecode(benchmark::State& state) {
  const auto lines = corpus_lines();
  const char* file = std::getenv("LRFT_BPE_TOKENIZER");
  if (lines.empty() || file == nullptr) {
    state.SkipWithError("set LRFT_BPE_CORPUS and LRFT_BPE_TOKENIZER");
    return;
  }
  const auto tok = BpeTokenizer::load(file);
  std::vector<lrft::core::TokenIds> all;
  for (const auto& line : lines) all.push_back(tok.encode(line));
  std::string bytes;
  for (auto _ : state) {
    for (const auto& ids : all) {
      auto r = tok.decode_bytes(ids, bytes);
      benchmark::DoNotOptimize(r);
      benchmark::DoNotOptimize(bytes.data());
    }
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(lines.size()));
}
BENCHMARK(BM_CorpusDecode)->Unit(benchmark::kMillisecond);

void BM_CorpusTrainDefaults(benchmark::State& state) {
  const auto lines = corpus_lines();
  if (lines.empty()) {
    state.SkipWithError("set LRFT_BPE_CORPUS");
    return;
  }
  for (auto _ : state) {
    auto tok = lrft::tokenizer::train_bpe(lines, BpeTrainerOptions{});
    benchmark::DoNotOptimize(tok.vocab_size());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(lines.size()));
}
BENCHMARK(BM_CorpusTrainDefaults)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
