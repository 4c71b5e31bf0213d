#pragma once
// Test support: a GoogleTest fixture with smooth random chunks and a real FastTokenizer fitted on
// them, for the reward tests over FAST.

#include "support/chunks.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/core/types.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

namespace lrft::testing_support {

/// A fixture base: `Count` smooth_sine_chunks drawn from core::Rng(Seed) and a FastTokenizer
/// with a vocabulary of 512 fitted on them, made once per test suite (SetUpTestSuite) and shared
/// by its tests as chunks_ and tokenizer_.
template <std::uint64_t Seed, int Count>
class SmoothFastSuite : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    core::Rng rng(Seed);
    chunks_ = new std::vector<core::ActionChunk>(smooth_sine_chunks(rng, Count));
    tokenizer::FastFitOptions fit;
    fit.vocab_size = 512;
    tokenizer_ = new tokenizer::FastTokenizer(tokenizer::FastTokenizer::fit(*chunks_, fit));
  }
  static void TearDownTestSuite() {
    delete tokenizer_;
    delete chunks_;
    tokenizer_ = nullptr;
    chunks_ = nullptr;
  }
  static inline std::vector<core::ActionChunk>* chunks_ = nullptr;
  static inline tokenizer::FastTokenizer* tokenizer_ = nullptr;
};

}  // namespace lrft::testing_support
