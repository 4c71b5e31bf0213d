// The one-pass quantization (detail::quantize_to_code_points), each instruction set's kernel the
// machine has: it must give exactly the code points of scale_and_round + to_code_points, and
// decline every input where those fail or take their checked path. FastTokenizer's encode and
// decode, which use it and the DCT kernels, must equal the plain pipeline on every path.
#include "support/isa.hpp"

#include <lrft/tokenizer/dct.hpp>
#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/quantize.hpp>

#include <gtest/gtest.h>

#include <cfenv>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

namespace {

using lrft::core::Chunk;
using lrft::testing_support::for_each_isa;
using namespace lrft::tokenizer;

// The two-step reference: scale_and_round, then to_code_points (fails where the fused path
// must decline).
lrft::core::Result<void> two_steps(const Eigen::Ref<const Chunk<double>>& coeff,
                                   const std::vector<double>& scale, std::int64_t min_token,
                                   std::vector<char32_t>& codes) {
  Chunk<double> q(coeff.rows(), coeff.cols());
  scale_and_round<double>(coeff, scale, q);
  return to_code_points(q, min_token, codes);
}

TEST(QuantizeKernels, OnePassEqualsTheTwoSteps) {
  for_each_isa([](lrft::core::Isa) {
    std::mt19937 rng(7);
    std::normal_distribution<double> coefficient(0.0, 30.0);
    Chunk<double> big(70, 25);
    for (int h : {1, 2, 7, 10, 50, 64}) {
      for (int d : {1, 2, 7, 8, 9, 14, 16, 17, 24}) {
        for (long i = 0; i < big.size(); ++i) big.data()[i] = coefficient(rng);
        const auto coeff = big.block(3, 1, h, d);  // an outer stride other than H
        std::vector<double> scale(static_cast<std::size_t>(d));
        for (double& s : scale) s = 1.0 + (rng() % 200) / 10.0;
        for (const auto& sc : {std::vector<double>{10.0}, scale}) {
          for (const std::int64_t min_token :
               {std::int64_t{-354}, std::int64_t{-40}, std::int64_t{0}, std::int64_t{25}}) {
            std::vector<char32_t> expected;
            ASSERT_TRUE(two_steps(coeff, sc, min_token, expected));
            std::vector<char32_t> fused{1, 2, 3};
            ASSERT_TRUE(detail::quantize_to_code_points(coeff, sc, min_token, fused));
            EXPECT_EQ(fused, expected) << "H=" << h << " D=" << d << " min_token=" << min_token;
          }
        }
      }
    }
  });
}

TEST(QuantizeKernels, DeclinesWhatTheTwoStepsCheck) {
  for_each_isa([](lrft::core::Isa) {
    const std::vector<double> scale{1.0};
    const std::int64_t min_token = -100;
    // q - min_token = 0xD7FF is the last code point below the surrogates: accepted; 0xD800 not.
    const double last = static_cast<double>(0xD7FF + min_token);
    struct Case {
      double value;
      bool accepted;
    };
    const double inf = std::numeric_limits<double>::infinity();
    for (const Case c :
         {Case{last, true}, Case{last + 1, false}, Case{last + 0.4, true}, Case{last + 0.6, false},
          Case{-1e300, true}, Case{std::numeric_limits<double>::quiet_NaN(), false},
          Case{inf, false}, Case{-inf, false}, Case{1e300, false}}) {
      for (int at :
           {0, 5, 13, 20}) {  // in the first and in the second register of a row, and the last row
        Chunk<double> coeff = Chunk<double>::Zero(3, 21);
        coeff(at % 3, at) = c.value;
        std::vector<char32_t> fused;
        std::vector<char32_t> expected;
        EXPECT_EQ(detail::quantize_to_code_points(coeff, scale, min_token, fused), c.accepted)
            << c.value << " at " << at;
        const bool valid = static_cast<bool>(two_steps(coeff, scale, min_token, expected));
        if (c.accepted) {
          ASSERT_TRUE(valid);
          EXPECT_EQ(fused, expected) << c.value;
        }
      }
    }
    // A min_token whose bound would not be exact in the comparison: declined, not misjudged.
    Chunk<double> zero = Chunk<double>::Zero(2, 2);
    std::vector<char32_t> out;
    EXPECT_FALSE(detail::quantize_to_code_points(zero, scale, -0xD800, out));
  });
}

TEST(QuantizeKernels, RoundsInTheCurrentModeAsNearbyint) {
  for_each_isa([](lrft::core::Isa) {
    Chunk<double> coeff(4, 3);
    coeff << 0.5, 1.5, 2.5, -0.5, -1.5, -2.5, 0.25, 0.75, -0.75, 3.5, 4.5, -3.5;
    const std::vector<double> scale{1.0};
    for (const int mode : {FE_TONEAREST, FE_UPWARD, FE_DOWNWARD, FE_TOWARDZERO}) {
      ASSERT_EQ(std::fesetround(mode), 0);
      std::vector<char32_t> fused;
      std::vector<char32_t> expected;
      const bool accepted = detail::quantize_to_code_points(coeff, scale, -10, fused);
      const bool valid = static_cast<bool>(two_steps(coeff, scale, -10, expected));
      std::fesetround(FE_TONEAREST);
      ASSERT_TRUE(accepted);
      ASSERT_TRUE(valid);
      EXPECT_EQ(fused, expected) << "mode " << mode;
    }
  });
}

TEST(QuantizeKernels, DequantizeGivesTheDivisionsOnEveryPath) {
  // Every H x D up to 9 x 13 (registers of 4 dimensions and their tails), fewer codes than the
  // chunk holds (the rest 0), one scale or one per dimension.
  std::mt19937 rng(3);
  for (int h = 1; h <= 9; ++h) {
    for (int d = 1; d <= 13; ++d) {
      std::vector<char32_t> codes(static_cast<std::size_t>(h * d));
      for (auto& c : codes) c = static_cast<char32_t>(rng() % 3000);
      std::vector<double> per_dim(static_cast<std::size_t>(d));
      for (auto& s : per_dim) s = 0.5 + (rng() % 1000) / 37.0;
      for (const auto& scale : {std::vector<double>{7.3}, per_dim}) {
        for (const std::size_t count : {codes.size(), codes.size() / 2, std::size_t{0}}) {
          Chunk<double> expected(h, d);
          for (int k = 0; k < h; ++k) {
            for (int j = 0; j < d; ++j) {
              const auto i = static_cast<std::size_t>(k * d + j);
              expected(k, j) = i < count ? (static_cast<double>(codes[i]) - 354.0) /
                                               scale[scale.size() == 1 ? 0 : j]
                                         : 0.0;
            }
          }
          for_each_isa([&](lrft::core::Isa) {
            Chunk<double> out = Chunk<double>::Constant(h, d, 99.0);
            detail::dequantize_codes(codes.data(), count, -354, scale, out);
            EXPECT_EQ(std::memcmp(out.data(), expected.data(),
                                  sizeof(double) * static_cast<std::size_t>(out.size())),
                      0)
                << h << " x " << d << ", " << count << " codes, " << scale.size() << " scales";
          });
        }
      }
    }
  }
}

TEST(QuantizeKernels, FastEncodeAndDecodeEqualThePlainPipeline) {
  // FastTokenizer's encode with each instruction set's DCT, quantization and merge-pass kernels,
  // against the steps one by one (dct_ortho, scale_and_round, to_code_points, the BPE on the
  // UTF-8 text) with the baseline's; its decode against the baseline's decode, bit for bit.
  std::mt19937 rng(11);
  std::normal_distribution<double> step(0.0, 0.05);
  for (const auto& shape : {std::pair{10, 7}, std::pair{50, 14}}) {
    const int h = shape.first;  // not a structured binding: the lambda below captures it
    const int d = shape.second;
    std::vector<lrft::core::ActionChunk> chunks;
    for (int c = 0; c < 120; ++c) {
      lrft::core::ActionChunk chunk(h, d);
      for (int j = 0; j < d; ++j) {
        double x = 0.0;
        for (int t = 0; t < h; ++t) chunk(t, j) = x += step(rng);
      }
      chunks.push_back(chunk);
    }
    FastFitOptions fit;
    fit.vocab_size = 400;
    fit.threads = 1;
    const FastTokenizer tok = FastTokenizer::fit(std::span(chunks).first(100), fit);
    // The plain pipeline, and the decode, with the baseline kernels.
    std::vector<lrft::core::ActionChunk> inputs;
    std::vector<lrft::core::TokenIds> expected_ids;
    std::vector<lrft::core::Result<lrft::core::ActionChunk>> expected_decodes;
    {
      const lrft::core::IsaLimit baseline(lrft::core::Isa::sse2);
      for (auto chunk : chunks) {
        chunk(h / 2, d - 1) *= 4;  // some coefficients outside the fitted range
        Chunk<double> coeff(h, d);
        dct_ortho<double>(chunk, coeff);
        std::vector<char32_t> codes;
        ASSERT_TRUE(two_steps(coeff, tok.scale(), tok.min_token(), codes));
        std::string text;
        code_points_to_utf8(codes, text);
        inputs.push_back(chunk);
        expected_ids.push_back(tok.bpe().encode(text));
        // (A few decode to a coefficient less, as in the reference: a word's text can lose a
        // character in the byte-level round trip. Their failure must be the same on every path.)
        expected_decodes.push_back(tok.decode(expected_ids.back(), {h, d}));
      }
    }
    for_each_isa([&](lrft::core::Isa) {
      FastTokenizer::Scratch scratch;
      lrft::core::TokenIds ids;
      lrft::core::ActionChunk out;
      std::size_t decoded_chunks = 0;
      for (std::size_t i = 0; i < inputs.size(); ++i) {
        ASSERT_TRUE(tok.encode_into(inputs[i], ids, scratch));
        EXPECT_EQ(ids, expected_ids[i]) << i;
        const auto& expected = expected_decodes[i];
        const auto decoded = tok.decode_into(expected_ids[i], {h, d}, out, scratch);
        ASSERT_EQ(static_cast<bool>(decoded), static_cast<bool>(expected)) << i;
        if (!expected) {
          EXPECT_EQ(decoded.error(), expected.error()) << i;
          continue;
        }
        ++decoded_chunks;
        EXPECT_EQ(std::memcmp(out.data(), expected->data(),
                              sizeof(double) * static_cast<std::size_t>(out.size())),
                  0)
            << i;
      }
      EXPECT_GE(decoded_chunks, inputs.size() * 3 / 4);
      // A coefficient that shifts to a surrogate: the same error as the two steps name.
      lrft::core::ActionChunk bad = chunks[0];
      bad(0, 0) = 1e6;
      const auto r = tok.encode_into(bad, ids, scratch);
      ASSERT_FALSE(r);
      Chunk<double> coeff(h, d);
      dct_ortho<double>(bad, coeff);
      std::vector<char32_t> codes;
      const auto expected = two_steps(coeff, tok.scale(), tok.min_token(), codes);
      ASSERT_FALSE(expected);
      EXPECT_EQ(r.error(), expected.error());
    });
  }
}

}  // namespace
