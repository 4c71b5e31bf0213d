// FAST quantization: scale and round half to even, shift to code points, UTF-8; and back. The
// public two-step functions (BM_Quantize, BM_Dequantize: portable C++, the compiler's flags),
// and the kernels that FastTokenizer runs, chosen at run time by the CPU
// (BM_QuantizeKernel, BM_DequantizeKernel: detail/quantize_kernels.hpp, no UTF-8).
#include <lrft/tokenizer/dct.hpp>
#include <lrft/tokenizer/detail/quantize_kernels.hpp>
#include <lrft/tokenizer/quantize.hpp>

#include "support/chunks.hpp"

#include <benchmark/benchmark.h>

#include <string>
#include <vector>

namespace {

std::vector<Eigen::MatrixXd> coefficient_pool(long h, long d) {
  std::vector<Eigen::MatrixXd> pool;
  for (const auto& x : lrft::testing_support::uniform_chunks(
           64, h, d, 2, lrft::testing_support::FillOrder::by_column))
    pool.push_back(lrft::tokenizer::dct_ortho<double>(x));
  return pool;
}

void BM_Quantize(benchmark::State& state) {
  const auto pool = coefficient_pool(state.range(0), state.range(1));
  const std::vector<double> scale{10.0};
  Eigen::MatrixXd q(state.range(0), state.range(1));
  std::vector<char32_t> codes;
  std::string text;
  std::size_t i = 0;
  for (auto _ : state) {
    lrft::tokenizer::scale_and_round<double>(pool[i++ % pool.size()], scale, q);
    const auto r = lrft::tokenizer::to_code_points(q, -354, codes);
    lrft::tokenizer::code_points_to_utf8(codes, text);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(text.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_Quantize)->Args({10, 7})->Args({50, 14});

void BM_Dequantize(benchmark::State& state) {
  const auto pool = coefficient_pool(state.range(0), state.range(1));
  const std::vector<double> scale{10.0};
  std::vector<std::string> texts;
  for (const auto& c : pool) {
    Eigen::MatrixXd q(c.rows(), c.cols());
    std::vector<char32_t> codes;
    lrft::tokenizer::scale_and_round<double>(c, scale, q);
    (void)lrft::tokenizer::to_code_points(q, -354, codes);
    texts.emplace_back();
    lrft::tokenizer::code_points_to_utf8(codes, texts.back());
  }
  Eigen::MatrixXd coeff(state.range(0), state.range(1));
  std::vector<char32_t> codes;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto r = lrft::tokenizer::decode_utf8(texts[i++ % texts.size()],
                                                lrft::tokenizer::Utf8Errors::reject, codes);
    lrft::tokenizer::dequantize<double>(codes, -354, scale, coeff);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(coeff.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_Dequantize)->Args({10, 7})->Args({50, 14});

void BM_QuantizeKernel(benchmark::State& state) {
  const auto pool = coefficient_pool(state.range(0), state.range(1));
  const std::vector<double> scale{10.0};
  std::vector<char32_t> codes;
  std::size_t i = 0;
  for (auto _ : state) {
    const bool done = lrft::tokenizer::detail::quantize_to_code_points(pool[i++ % pool.size()],
                                                                       scale, -354, codes);
    benchmark::DoNotOptimize(done);
    benchmark::DoNotOptimize(codes.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_QuantizeKernel)->Args({10, 7})->Args({50, 14});

void BM_DequantizeKernel(benchmark::State& state) {
  const auto pool = coefficient_pool(state.range(0), state.range(1));
  const std::vector<double> scale{10.0};
  std::vector<std::vector<char32_t>> code_pool;
  for (const auto& c : pool) {
    code_pool.emplace_back();
    (void)lrft::tokenizer::detail::quantize_to_code_points(c, scale, -354, code_pool.back());
  }
  Eigen::MatrixXd coeff(state.range(0), state.range(1));
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& codes = code_pool[i++ % code_pool.size()];
    lrft::tokenizer::detail::dequantize_codes(codes.data(), codes.size(), -354, scale, coeff);
    benchmark::DoNotOptimize(coeff.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_DequantizeKernel)->Args({10, 7})->Args({50, 14});

}  // namespace
