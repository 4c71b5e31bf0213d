// The JSON Lines work of the `lrft` command line apart from the library's (cli/json_fast.hpp):
// reading one {"actions": [[7 numbers] x 10]} line (numbers in their shortest digits, as
// Python's json.dumps writes them, without its spaces), writing
// one decoded chunk's reply as nlohmann::json::dump does, reading an {"ids"} line. They say how
// much of a `lrft encode` or `lrft decode` line is text, not tokenizer: the floor under the
// command line's time per chunk (benchmarks/compare/cli).
#include "cli/json_fast.hpp"

#include "support/chunks.hpp"

#include <benchmark/benchmark.h>

#include <cstdint>
#include <string>
#include <vector>

namespace {

using lrft::cli::json_fast::append_chunk;
using lrft::cli::json_fast::append_ids;
using lrft::cli::json_fast::read_actions_line;
using lrft::cli::json_fast::read_ids_line;

// 256 random-walk chunks of 10 x 7 (the command line benchmark's shape), as lines.
const std::vector<std::string>& action_lines() {
  static const std::vector<std::string> lines = [] {
    std::vector<std::string> out;
    for (const auto& chunk : lrft::testing_support::random_walks(256, 10, 7, 7)) {
      std::string line = "{\"actions\": ";
      append_chunk(line, chunk);
      line += "}";
      out.push_back(std::move(line));
    }
    return out;
  }();
  return lines;
}

void BM_CliReadActionsLine(benchmark::State& state) {
  const auto& lines = action_lines();
  std::vector<double> values;
  lrft::core::Index rows = 0;
  lrft::core::Index cols = 0;
  std::size_t i = 0;
  for (auto _ : state) {
    const bool ok = read_actions_line(lines[i++ % lines.size()], values, rows, cols);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(values.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_CliReadActionsLine);

void BM_CliWriteChunkReply(benchmark::State& state) {
  static const auto chunks = lrft::testing_support::random_walks(256, 10, 7, 7);
  std::string text;
  std::size_t i = 0;
  for (auto _ : state) {
    text.clear();
    text += "{\"actions\":";
    append_chunk(text, chunks[i++ % chunks.size()]);
    text += ",\"valid\":true}";
    benchmark::DoNotOptimize(text.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_CliWriteChunkReply);

void BM_CliReadIdsLine(benchmark::State& state) {
  std::vector<std::string> lines;
  for (int n = 0; n < 256; ++n) {
    lrft::core::TokenIds ids;
    for (int j = 0; j < 20; ++j) ids.push_back((n * 131 + j * 977) % 2048);
    std::string line = "{\"ids\": ";
    append_ids(line, ids);
    lines.push_back(line + "}");
  }
  lrft::core::TokenIds ids;
  std::size_t i = 0;
  for (auto _ : state) {
    const bool ok = read_ids_line(lines[i++ % lines.size()], ids);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(ids.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_CliReadIdsLine);

}  // namespace
