#include "support/bpe_json.hpp"
#include "support/chunks.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace {

using lrft::core::ActionChunk;
using lrft::core::ChunkShape;
using lrft::core::Errc;
using lrft::core::TokenIds;
using lrft::testing_support::noisy_ramps;
using namespace lrft::tokenizer;

// A byte-level BPE with no merges whose token for byte b has id b: ids are then the UTF-8
// bytes of the coefficient string, which lets the tests write any decoded text directly.
nlohmann::json byte_vocab_tokenizer_json() {
  nlohmann::json vocab = nlohmann::json::object();
  for (int b = 0; b < 256; ++b) {
    std::string token;
    append_utf8(detail::kByteToChar[static_cast<std::size_t>(b)], token);
    vocab[token] = b;
  }
  return lrft::testing_support::byte_level_bpe_json(vocab);
}

// scale 10, alphabet [-5, 20] (code points 0..25), shape 2 x 3.
FastTokenizer byte_tokenizer(std::vector<double> scale = {10.0}, bool clean_up = false) {
  ProcessorConfig config;
  config.scale = std::move(scale);
  config.min_token = -5;
  config.max_token = 20;
  config.vocab_size = 256;
  config.time_horizon = 2;
  config.action_dim = 3;
  TokenizerConfig tc;
  tc.clean_up_tokenization_spaces = clean_up;
  return FastTokenizer(BpeTokenizer::from_json(byte_vocab_tokenizer_json(), "test"), config, tc);
}

TokenIds ids_of(const std::vector<char32_t>& codes) {
  std::string bytes;
  code_points_to_utf8(codes, bytes);
  TokenIds ids;
  for (unsigned char b : bytes) ids.push_back(b);
  return ids;
}

// The chunk whose coefficients (frequency-major) are (codes + min_token) / scale.
ActionChunk expected_chunk(const std::vector<char32_t>& codes, double scale, ChunkShape shape,
                           int min_token = -5) {
  ActionChunk coeff = ActionChunk::Zero(shape.horizon, shape.dim);
  for (std::size_t i = 0; i < codes.size() && i < static_cast<std::size_t>(shape.size()); ++i) {
    coeff(static_cast<long>(i) / shape.dim, static_cast<long>(i) % shape.dim) =
        (static_cast<double>(codes[i]) + min_token) / scale;
  }
  return idct_ortho<double>(coeff);
}

constexpr ChunkShape kShape{2, 3};

TEST(FastTokenizer, EncodesConstantColumnsToKnownCodePoints) {
  const auto tok = byte_tokenizer();
  // A constant column v has the single coefficient v * sqrt(H) at frequency 0.
  ActionChunk chunk(2, 3);
  const std::vector<int> q{3, -7, 12};
  for (int d = 0; d < 3; ++d)
    chunk.col(d).setConstant(q[static_cast<std::size_t>(d)] / (10.0 * std::sqrt(2.0)));
  auto ids = tok.encode(chunk);
  ASSERT_TRUE(ids) << ids.error().message;
  // -7 is below min_token -5 and clamps to code point 0, as the reference's np.maximum does.
  EXPECT_EQ(*ids, ids_of({8, 0, 17, 5, 5, 5}));
}

TEST(FastTokenizer, DecodesValidIdsExactly) {
  const auto tok = byte_tokenizer();
  const std::vector<char32_t> codes{0, 25, 7, 5, 13, 1};
  FastTokenizer::Scratch scratch;
  ActionChunk out;
  ASSERT_TRUE(tok.decode_into(ids_of(codes), kShape, out, scratch));
  EXPECT_LE((out - expected_chunk(codes, 10.0, kShape)).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_TRUE(tok.check(ids_of(codes), kShape, scratch));
}

TEST(FastTokenizer, RoundTripWithinTheQuantizationStep) {
  const auto tok = byte_tokenizer({10.0, 20.0, 5.0});
  lrft::core::Rng rng(7);
  FastTokenizer::Scratch scratch;
  TokenIds ids;
  ActionChunk out;
  for (int trial = 0; trial < 200; ++trial) {
    ActionChunk chunk(2, 3);
    for (int d = 0; d < 3; ++d) {
      for (int t = 0; t < 2; ++t) chunk(t, d) = rng.uniform(-0.1, 0.3);
    }
    ASSERT_TRUE(tok.encode_into(chunk, ids, scratch));
    const auto decoded = tok.decode_into(ids, kShape, out, scratch);
    ASSERT_TRUE(decoded) << decoded.error().message;
    const std::vector<double> scale{10.0, 20.0, 5.0};
    for (int d = 0; d < 3; ++d) {
      // Each coefficient moves by at most half a step; the orthonormal DCT keeps that in L2.
      EXPECT_LE((out.col(d) - chunk.col(d)).norm(),
                0.5 / scale[static_cast<std::size_t>(d)] * std::sqrt(2.0) + 1e-12);
    }
  }
}

TEST(FastTokenizer, EncodeRejectsBadChunks) {
  const auto tok = byte_tokenizer();
  ActionChunk nan = ActionChunk::Zero(2, 3);
  nan(1, 2) = std::numeric_limits<double>::quiet_NaN();
  auto r = tok.encode(nan);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::non_finite);
  nan(1, 2) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(tok.encode(nan).error().code, Errc::non_finite);
  EXPECT_EQ(tok.encode(ActionChunk(0, 3)).error().code, Errc::empty_input);
  EXPECT_EQ(tok.encode(ActionChunk(2, 0)).error().code, Errc::empty_input);
  const auto per_dim = byte_tokenizer({10.0, 10.0, 10.0});
  EXPECT_EQ(per_dim.encode(ActionChunk::Zero(2, 4)).error().code, Errc::shape_mismatch);
  // Any H and D work with a scalar scale, as in the reference.
  EXPECT_TRUE(tok.encode(ActionChunk::Zero(5, 1)));
}

TEST(FastTokenizer, EncodeRejectsCoefficientsThatAreNotScalarValues) {
  const auto tok = byte_tokenizer();
  for (const double q : {55291.0 /* 0xD800 + min_token */, 57338.0 /* 0xDFFF - 5 */,
                         1114107.0 /* 0x110000 - 5 */, 1e18}) {
    ActionChunk chunk = ActionChunk::Zero(2, 3);
    chunk.col(1).setConstant(q / (10.0 * std::sqrt(2.0)));
    auto r = tok.encode(chunk);
    ASSERT_FALSE(r) << q;
    EXPECT_EQ(r.error().code, Errc::not_scalar_value) << q;
  }
  ActionChunk fine = ActionChunk::Zero(2, 3);
  fine.col(1).setConstant(55290.0 / (10.0 * std::sqrt(2.0)));  // U+D7FF is a scalar value
  EXPECT_TRUE(tok.encode(fine));
}

TEST(FastTokenizer, StrictDecodeNamesEveryFailure) {
  const auto tok = byte_tokenizer();
  FastTokenizer::Scratch scratch;
  ActionChunk out;
  const auto code = [&](const TokenIds& ids, DecodeMode mode = DecodeMode::strict) {
    auto r = tok.decode_into(ids, kShape, out, scratch, DecodeOptions{mode});
    auto c = tok.check(ids, kShape, scratch, DecodeOptions{mode});
    EXPECT_EQ(r.has_value(), c.has_value());
    if (!r) {
      EXPECT_EQ(r.error().code, c.error().code);
      EXPECT_EQ(out, ActionChunk::Zero(2, 3));
      EXPECT_FALSE(r.error().message.empty());
    }
    return r ? std::optional<Errc>() : std::optional<Errc>(r.error().code);
  };
  EXPECT_EQ(code({}), Errc::empty_input);
  EXPECT_EQ(code({1, 2, 256}), Errc::id_out_of_range);
  EXPECT_EQ(code({-1, 2, 3}), Errc::id_out_of_range);
  EXPECT_EQ(code({1, 2, 3, 4, 5, 0x80}), Errc::invalid_utf8);
  EXPECT_EQ(code({1, 2, 3, 4, 5, 0xC3}), Errc::invalid_utf8);
  EXPECT_EQ(code(ids_of({1, 2, 3, 4, 5, 26})), Errc::out_of_alphabet);
  EXPECT_EQ(code(ids_of({1, 2, 3, 4, 5})), Errc::wrong_count);
  EXPECT_EQ(code(ids_of({1, 2, 3, 4, 5, 6, 7})), Errc::wrong_count);
  EXPECT_EQ(code(ids_of({1, 2, 3, 4, 5, 6})), std::nullopt);
}

TEST(FastTokenizer, NonFiniteResultIsAnError) {
  const auto tok = byte_tokenizer({1e-310});
  auto r = tok.decode(ids_of({25, 25, 25, 25, 25, 25}), kShape);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::non_finite);
}

TEST(FastTokenizer, PadOrTruncateRepairsTheCount) {
  const auto tok = byte_tokenizer();
  const DecodeOptions relaxed{DecodeMode::pad_or_truncate};
  auto shorter = tok.decode(ids_of({9, 8, 7, 6}), kShape, relaxed);
  ASSERT_TRUE(shorter);
  // Missing coefficients are zero coefficients (code point 5 = -min_token).
  EXPECT_LE((*shorter - expected_chunk({9, 8, 7, 6, 5, 5}, 10.0, kShape)).cwiseAbs().maxCoeff(),
            1e-14);
  auto longer = tok.decode(ids_of({9, 8, 7, 6, 5, 4, 3, 2}), kShape, relaxed);
  ASSERT_TRUE(longer);
  EXPECT_LE((*longer - expected_chunk({9, 8, 7, 6, 5, 4}, 10.0, kShape)).cwiseAbs().maxCoeff(),
            1e-14);
  EXPECT_EQ(tok.decode(ids_of({9, 26}), kShape, relaxed).error().code, Errc::out_of_alphabet);
  EXPECT_EQ(tok.decode({}, kShape, relaxed).error().code, Errc::empty_input);
}

TEST(FastTokenizer, PrefixRowsDecodesWholeLowFrequencyRows) {
  const auto tok = byte_tokenizer();
  const DecodeOptions prefix{DecodeMode::prefix_rows};
  auto one_row = tok.decode(ids_of({9, 8, 7}), kShape, prefix);
  ASSERT_TRUE(one_row);
  EXPECT_LE((*one_row - expected_chunk({9, 8, 7, 5, 5, 5}, 10.0, kShape)).cwiseAbs().maxCoeff(),
            1e-14);
  EXPECT_EQ(tok.decode(ids_of({9, 8, 7, 6}), kShape, prefix).error().code, Errc::wrong_count);
  EXPECT_EQ(tok.decode(ids_of({9, 8, 7, 6, 5, 4, 3, 2, 1}), kShape, prefix).error().code,
            Errc::wrong_count);
  EXPECT_TRUE(tok.decode(ids_of({9, 8, 7, 6, 5, 4}), kShape, prefix));
}

TEST(FastTokenizer, ReferenceModeReproducesThePythonOutputs) {
  const auto tok = byte_tokenizer();
  const DecodeOptions reference{DecodeMode::reference};
  // Invalid UTF-8 becomes U+FFFD, decoded as the coefficient 65533 + min_token.
  auto lossy = tok.decode(TokenIds{1, 2, 3, 4, 5, 0x80}, kShape, reference);
  ASSERT_TRUE(lossy);
  EXPECT_LE((*lossy - expected_chunk({1, 2, 3, 4, 5, 0xFFFD}, 10.0, kShape)).cwiseAbs().maxCoeff(),
            1e-9);
  // No alphabet check.
  EXPECT_TRUE(tok.decode(ids_of({1, 2, 3, 4, 5, 200}), kShape, reference));
  // Ids past the vocabulary are skipped, as Hugging Face's decode skips them.
  auto skipped = tok.decode(TokenIds{1, 2, 999, 3, 4, 5, 6}, kShape, reference);
  ASSERT_TRUE(skipped);
  EXPECT_LE((*skipped - expected_chunk({1, 2, 3, 4, 5, 6}, 10.0, kShape)).cwiseAbs().maxCoeff(),
            1e-14);
  // Where Python returns zeros, so does lrft, and says why.
  FastTokenizer::Scratch scratch;
  ActionChunk out = ActionChunk::Constant(2, 3, 7.0);
  auto wrong = tok.decode_into(ids_of({1, 2, 3}), kShape, out, scratch, reference);
  ASSERT_FALSE(wrong);
  EXPECT_EQ(wrong.error().code, Errc::wrong_count);
  EXPECT_EQ(out, ActionChunk::Zero(2, 3));
  EXPECT_EQ(
      tok.decode_into(TokenIds{-3, 1, 2, 3, 4, 5}, kShape, out, scratch, reference).error().code,
      Errc::id_out_of_range);
  EXPECT_EQ(tok.decode_into({}, kShape, out, scratch, reference).error().code, Errc::empty_input);
}

TEST(FastTokenizer, ReferenceModeAppliesCleanUpTokenizationSpaces) {
  const auto tok = byte_tokenizer({10.0}, true);
  const DecodeOptions reference{DecodeMode::reference};
  // " ." -> "." and " 's" -> "'s": 8 code points become 6.
  auto r = tok.decode(ids_of({' ', '.', 1, 2, ' ', '\'', 's', 3}), kShape, reference);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_LE((*r - expected_chunk({'.', 1, 2, '\'', 's', 3}, 10.0, kShape)).cwiseAbs().maxCoeff(),
            1e-12);
  // Without the flag nothing is rewritten.
  EXPECT_EQ(byte_tokenizer()
                .decode(ids_of({' ', '.', 1, 2, ' ', '\'', 's', 3}), kShape, reference)
                .error()
                .code,
            Errc::wrong_count);
}

TEST(FastTokenizer, BadShapesAreInvalidArguments) {
  const auto tok = byte_tokenizer();
  FastTokenizer::Scratch scratch;
  ActionChunk out;
  EXPECT_THROW((void)tok.decode_into(ids_of({1}), ChunkShape{0, 3}, out, scratch),
               lrft::core::InvalidArgument);
  EXPECT_THROW((void)tok.decode(ids_of({1}), ChunkShape{2, 0}), lrft::core::InvalidArgument);
  EXPECT_THROW((void)byte_tokenizer({1.0, 2.0}), lrft::core::InvalidArgument);
  EXPECT_THROW((void)byte_tokenizer({10.0, 10.0, 10.0}).decode(ids_of({1}), ChunkShape{2, 4}),
               lrft::core::InvalidArgument);
}

TEST(FastTokenizer, BatchesEqualSingleCalls) {
  const auto tok = byte_tokenizer();
  lrft::core::Rng rng(3);
  std::vector<ActionChunk> chunks;
  for (int i = 0; i < 64; ++i) {
    ActionChunk c(2, 3);
    for (int d = 0; d < 3; ++d) {
      for (int t = 0; t < 2; ++t) c(t, d) = rng.uniform(-0.3, 0.9);
    }
    chunks.push_back(c);
  }
  chunks[5](0, 0) = std::nan("");
  const auto encoded = tok.encode_batch(chunks, 4);
  ASSERT_EQ(encoded.size(), chunks.size());
  std::vector<TokenIds> ids;
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    const auto single = tok.encode(chunks[i]);
    ASSERT_EQ(single.has_value(), encoded[i].has_value());
    ids.push_back(single ? *single : TokenIds{});
    if (single) {
      EXPECT_EQ(*single, *encoded[i]);
    }
  }
  const auto decoded = tok.decode_batch(ids, kShape, {}, 3);
  for (std::size_t i = 0; i < ids.size(); ++i) {
    const auto single = tok.decode(ids[i], kShape);
    ASSERT_EQ(single.has_value(), decoded[i].has_value());
    if (single) {
      EXPECT_EQ(*single, *decoded[i]);
    }
  }
  EXPECT_FALSE(decoded[5]);
}

TEST(FastTokenizerFit, MinTokenIsTheSmallestRoundedCoefficient) {
  const auto chunks = noisy_ramps(300, 10, 7, 11);
  const auto tok = FastTokenizer::fit(chunks, FastFitOptions{.vocab_size = 512});
  double lo = 1e300;
  double hi = -1e300;
  for (const auto& c : chunks) {
    Eigen::MatrixXd q(10, 7);
    scale_and_round<double>(dct_ortho<double>(c), std::vector<double>{10.0}, q);
    lo = std::min(lo, q.minCoeff());
    hi = std::max(hi, q.maxCoeff());
  }
  EXPECT_EQ(tok.min_token(), static_cast<std::int64_t>(lo));
  ASSERT_TRUE(tok.max_token());
  EXPECT_GE(*tok.max_token(), static_cast<std::int64_t>(hi));
  EXPECT_EQ(tok.shape(), (ChunkShape{10, 7}));
  EXPECT_EQ(tok.scale(), std::vector<double>{10.0});
  FastTokenizer::Scratch scratch;
  TokenIds ids;
  ActionChunk out;
  for (const auto& c : chunks) {
    ASSERT_TRUE(tok.encode_into(c, ids, scratch));
    ASSERT_TRUE(tok.decode_into(ids, tok.shape(), out, scratch))
        << "every training chunk round-trips";
    EXPECT_LE((out - c).norm(), 0.5 / 10.0 * std::sqrt(70.0) + 1e-12);
  }
}

TEST(FastTokenizerFit, PerDimensionScale) {
  const auto chunks = noisy_ramps(100, 5, 3, 12);
  const auto tok =
      FastTokenizer::fit(chunks, FastFitOptions{.vocab_size = 4096, .scale = {10.0, 50.0, 5.0}});
  EXPECT_EQ(tok.scale(), (std::vector<double>{10.0, 50.0, 5.0}));
  const auto ids = tok.encode(chunks[0]);
  ASSERT_TRUE(ids);
  const auto back = tok.decode(*ids, {5, 3});
  ASSERT_TRUE(back);
  EXPECT_LE((back->col(1) - chunks[0].col(1)).norm(), 0.5 / 50.0 * std::sqrt(5.0) + 1e-12);
}

TEST(FastTokenizerFit, AlphabetMarginKeepsChunksBeyondTheFittingDataExact) {
  const auto chunks = noisy_ramps(200, 10, 3, 21);
  const auto plain = FastTokenizer::fit(chunks, FastFitOptions{.vocab_size = 512});
  const auto wide =
      FastTokenizer::fit(chunks, FastFitOptions{.vocab_size = 512, .alphabet_margin = 6});
  ASSERT_TRUE(plain.max_token() && wide.max_token());
  EXPECT_EQ(wide.min_token(), plain.min_token() - 6);
  EXPECT_EQ(*wide.max_token(), *plain.max_token() + 6);
  // A chunk whose first DC coefficient lies 5 steps above the fitting data's largest: the
  // reference's alphabet has no character for it, the widened one does.
  ActionChunk beyond = chunks[0];
  Eigen::MatrixXd q(10, 3);
  scale_and_round<double>(dct_ortho<double>(beyond), std::vector<double>{10.0}, q);
  const double shift =
      (static_cast<double>(*plain.max_token()) + 5.0 - q(0, 0)) / 10.0 / std::sqrt(10.0);
  beyond.col(0).array() +=
      shift;  // the DC coefficient of column 0 grows by shift * sqrt(H) * scale
  const auto strict_plain = plain.encode(beyond);
  ASSERT_TRUE(strict_plain);
  EXPECT_FALSE(plain.decode(*strict_plain, {10, 3})) << "outside the reference's alphabet";
  const auto ids = wide.encode(beyond);
  ASSERT_TRUE(ids);
  const auto back = wide.decode(*ids, {10, 3});
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_LE((*back - beyond).norm(), 0.5 / 10.0 * std::sqrt(30.0) + 1e-12);
  // Every training chunk still round-trips with the margin.
  for (const auto& c : chunks) {
    const auto i = wide.encode(c);
    ASSERT_TRUE(i);
    EXPECT_TRUE(wide.decode(*i, {10, 3}));
  }
}

TEST(FastTokenizerFit, RejectsBadInput) {
  EXPECT_THROW((void)FastTokenizer::fit({}), lrft::core::InvalidArgument);
  auto chunks = noisy_ramps(10, 4, 2, 1);
  chunks[3] = ActionChunk::Zero(5, 2);
  EXPECT_THROW((void)FastTokenizer::fit(chunks), lrft::core::InvalidArgument);
  chunks[3] = ActionChunk::Zero(4, 2);
  chunks[4](1, 1) = std::numeric_limits<double>::infinity();
  EXPECT_THROW((void)FastTokenizer::fit(chunks), lrft::core::InvalidArgument);
  chunks[4](1, 1) = 0;
  EXPECT_THROW((void)FastTokenizer::fit(chunks, FastFitOptions{.scale = {1.0, 2.0, 3.0}}),
               lrft::core::InvalidArgument);
  EXPECT_THROW((void)FastTokenizer::fit(chunks, FastFitOptions{.vocab_size = 2}),
               lrft::core::InvalidArgument);
  EXPECT_THROW((void)FastTokenizer::fit(chunks, FastFitOptions{.alphabet_margin = -1}),
               lrft::core::InvalidArgument);
  EXPECT_THROW(
      (void)FastTokenizer::fit(
          chunks, FastFitOptions{.initial_alphabet = InitialAlphabet::none, .alphabet_margin = 2}),
      lrft::core::InvalidArgument);
  EXPECT_THROW(
      (void)FastTokenizer::fit(chunks, FastFitOptions{.vocab_size = 64, .alphabet_margin = 40}),
      lrft::core::InvalidArgument);
  const std::vector<ActionChunk> empty_shape{ActionChunk(0, 2)};
  EXPECT_THROW((void)FastTokenizer::fit(empty_shape), lrft::core::InvalidArgument);
}

}  // namespace
