// Tests of FormatConstraint: completions sampled under the constraint always decode strictly;
// on small vocabularies the mask equals a brute-force search over continuations; the end of
// sequence is allowed exactly where the strict decode succeeds; LM maps; bad input; no
// allocation in the queries.
#include "support/bpe_json.hpp"
#include "support/chunks.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/byte_level.hpp>
#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/format_constraint.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <new>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

// AddressSanitizer's build: GCC says so by __SANITIZE_ADDRESS__, clang by __has_feature.
#if defined(__SANITIZE_ADDRESS__)
#define LRFT_TEST_ADDRESS_SANITIZER 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define LRFT_TEST_ADDRESS_SANITIZER 1
#endif
#endif

#if !defined(LRFT_TEST_ADDRESS_SANITIZER)
// Counts the allocations of the calling thread while enabled (the sanitizer build keeps its own
// allocator, and the test that reads the counter is compiled out there).
namespace {
thread_local bool g_count_allocations = false;
thread_local long g_allocations = 0;
}  // namespace

// The replacements pair malloc with free; GCC, seeing new's result reach free, would warn.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t size) {
  if (g_count_allocations) ++g_allocations;
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
  return ::operator new(size);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
#pragma GCC diagnostic pop
#endif

namespace {

using lrft::core::ActionChunk;
using lrft::core::ChunkShape;
using lrft::core::Errc;
using lrft::core::TokenId;
using lrft::core::TokenIds;
using namespace lrft::tokenizer;

// Smooth random walks in [-1, 1], one per chunk.
std::vector<ActionChunk> constraint_walks(int n, long h, long d, std::uint64_t seed) {
  return lrft::testing_support::random_walks(n, h, d, seed, {.start = 0.9, .step = 0.1});
}

constexpr ChunkShape kConstraintShape{5, 7};

// FAST's own fit: the range alphabet (every coefficient a token), codes past 127 (two bytes).
const FastTokenizer& fast_fit_vocabulary() {
  static const FastTokenizer tok = FastTokenizer::fit(
      constraint_walks(400, 5, 7, 1), FastFitOptions{.vocab_size = 512, .scale = {60.0}});
  return tok;
}

// Hugging Face's trainer's style: the alphabet is the byte-level characters of the data only, so
// tokens can hold part of a two-byte character and no alphabet bound is derived.
const FastTokenizer& hf_style_vocabulary() {
  static const FastTokenizer tok = FastTokenizer::fit(
      constraint_walks(400, 5, 7, 2),
      FastFitOptions{
          .vocab_size = 512, .scale = {60.0}, .initial_alphabet = InitialAlphabet::none});
  return tok;
}

// FAST+'s layout: min_token -354, scale 10, no shape in the config, the alphabet bound derived
// from the vocabulary (a wide range alphabet, 2048 tokens).
const FastTokenizer& fast_plus_vocabulary() {
  static const FastTokenizer tok = [] {
    const FastTokenizer fitted = FastTokenizer::fit(
        constraint_walks(300, 5, 7, 3), FastFitOptions{.vocab_size = 2048, .scale = {150.0}});
    ProcessorConfig config;
    config.scale = {10.0};
    config.min_token = -354;
    config.vocab_size = 2048;
    return FastTokenizer(fitted.bpe(), config);
  }();
  return tok;
}

// Whether the strict decode of `ids` is a chunk of `shape`.
bool strictly_valid(const FastTokenizer& tok, const TokenIds& ids, ChunkShape shape,
                    FastTokenizer::Scratch& scratch, ActionChunk& out) {
  return static_cast<bool>(tok.decode_into(ids, shape, out, scratch, {.mode = DecodeMode::strict}));
}

TEST(FormatConstraint, TheVocabulariesCoverTheirCases) {
  // FAST's fit: every code point up to the top is a token.
  const FastTokenizer& fit = fast_fit_vocabulary();
  ASSERT_TRUE(fit.max_token());
  EXPECT_GT(*fit.max_token() - fit.min_token(), 127);
  // The HF-style fit has tokens that are not UTF-8 on their own and no alphabet bound.
  const FastTokenizer& hf = hf_style_vocabulary();
  EXPECT_FALSE(hf.max_token());
  int partial = 0;
  std::string bytes;
  std::vector<char32_t> codes;
  for (TokenId id = 0; id < static_cast<TokenId>(hf.vocab_size()); ++id) {
    ASSERT_TRUE(hf.bpe().decode_bytes(lrft::core::TokenSpan(&id, 1), bytes));
    if (!decode_utf8(bytes, Utf8Errors::reject, codes)) ++partial;
  }
  EXPECT_GT(partial, 0);
  EXPECT_EQ(fast_plus_vocabulary().min_token(), -354);
  EXPECT_EQ(fast_plus_vocabulary().shape(), (ChunkShape{0, 0}));
}

// Cumulative softmax of random logits (one of several temperatures), the last entry the eos.
struct LogitTable {
  std::vector<double> cdf;
};

std::vector<LogitTable> random_logit_tables(std::size_t vocab, int count, std::uint64_t seed) {
  lrft::core::Rng rng(seed);
  std::vector<LogitTable> tables(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    const double sigma = (i % 3 == 0) ? 0.5 : (i % 3 == 1) ? 2.0 : 5.0;
    std::vector<double> w(vocab + 1);
    double top = -std::numeric_limits<double>::infinity();
    for (double& x : w) {
      x = rng.normal(0.0, sigma);
      top = std::max(top, x);
    }
    double sum = 0;
    auto& cdf = tables[static_cast<std::size_t>(i)].cdf;
    cdf.resize(w.size());
    for (std::size_t k = 0; k < w.size(); ++k) {
      sum += std::exp(w[k] - top);
      cdf[k] = sum;
    }
  }
  return tables;
}

// Samples `n` completions under the constraint from random logits (drawn from the softmax and
// redrawn while the draw is not allowed, which samples the renormalized masked softmax; after
// 64 refusals a uniform draw among the allowed), and checks each decodes strictly to H x D.
void sample_and_check(const FastTokenizer& tok, int n, std::uint64_t seed) {
  const auto eos = static_cast<TokenId>(tok.vocab_size());
  const FormatConstraint constraint(tok, kConstraintShape, {.eos_id = eos});
  const auto tables = random_logit_tables(tok.vocab_size(), 48, seed);
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<std::uint64_t> bits((tok.vocab_size() + 63) / 64);
  FastTokenizer::Scratch scratch;
  ActionChunk out;
  TokenIds ids;
  long tokens = 0;
  for (int c = 0; c < n; ++c) {
    const auto& cdf = tables[gen() % tables.size()].cdf;
    FormatState state = constraint.start(
        c % 4 == 0 ? std::optional<std::int64_t>(constraint.min_tokens() + 6) : std::nullopt);
    ids.clear();
    while (!state.ended()) {
      TokenId id = -1;
      for (int attempt = 0; attempt < 64 && id < 0; ++attempt) {
        const double u = unit(gen) * cdf.back();
        const auto k =
            static_cast<TokenId>(std::upper_bound(cdf.begin(), cdf.end(), u) - cdf.begin());
        const TokenId pick = std::min<TokenId>(k, eos);
        if (constraint.allowed(state, pick)) id = pick;
      }
      if (id < 0) {
        if (constraint.can_end(state)) {
          id = eos;
        } else {
          constraint.allowed_actions(state, bits);
          long count = 0;
          for (const std::uint64_t w : bits) count += std::popcount(w);
          ASSERT_GT(count, 0) << "no token allowed after " << ids.size() << " tokens";
          long pick = static_cast<long>(gen() % static_cast<std::uint64_t>(count));
          for (std::size_t w = 0; w < bits.size() && id < 0; ++w) {
            for (std::uint64_t b = bits[w]; b != 0; b &= b - 1) {
              if (pick-- == 0) {
                id = static_cast<TokenId>(w * 64 + static_cast<std::size_t>(std::countr_zero(b)));
                break;
              }
            }
          }
        }
      }
      ASSERT_TRUE(constraint.advance(state, id));
      if (id != eos) ids.push_back(id);
      ASSERT_LE(state.tokens(), 4 * kConstraintShape.size() + 1);
    }
    tokens += static_cast<long>(ids.size());
    ASSERT_TRUE(strictly_valid(tok, ids, kConstraintShape, scratch, out)) << "completion " << c;
    ASSERT_EQ(out.rows(), kConstraintShape.horizon);
    ASSERT_EQ(out.cols(), kConstraintShape.dim);
    if (const auto limit = state.max_tokens()) {
      ASSERT_LE(state.tokens(), *limit);
    }
  }
  EXPECT_GT(tokens, n);  // more than one token per completion on average
}

TEST(FormatConstraint, SampledCompletionsDecodeStrictlyFastFit) {
  sample_and_check(fast_fit_vocabulary(), 34000, 11);
}
TEST(FormatConstraint, SampledCompletionsDecodeStrictlyHfStyle) {
  sample_and_check(hf_style_vocabulary(), 34000, 12);
}
TEST(FormatConstraint, SampledCompletionsDecodeStrictlyFastPlus) {
  sample_and_check(fast_plus_vocabulary(), 34000, 13);
}

// The logits API end to end: mask a random row, sample from the masked softmax, float and double.
template <typename Scalar>
void sample_through_logits(const FastTokenizer& tok, const LmMap& map, TokenId eos,
                           std::size_t row_size, int n) {
  const FormatConstraint constraint(tok, kConstraintShape, {.lm_map = map, .eos_id = eos});
  ASSERT_LE(constraint.min_row_size(), row_size);
  std::mt19937_64 gen(5);
  std::normal_distribution<double> normal(0.0, 3.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Scalar> row(row_size);
  FastTokenizer::Scratch scratch;
  ActionChunk out;
  TokenIds actions;
  for (int c = 0; c < n; ++c) {
    FormatState state = constraint.start();
    actions.clear();
    while (!state.ended()) {
      for (Scalar& x : row) x = static_cast<Scalar>(normal(gen));
      constraint.mask_logits(state, std::span<Scalar>(row));
      double total = 0;
      for (std::size_t i = 0; i < row.size(); ++i) {
        const bool finite = std::isfinite(static_cast<double>(row[i]));
        ASSERT_EQ(finite, constraint.allowed(state, static_cast<TokenId>(i))) << "id " << i;
        if (finite) total += std::exp(static_cast<double>(row[i]));
      }
      ASSERT_GT(total, 0.0);
      double u = unit(gen) * total;
      TokenId id = -1;
      for (std::size_t i = 0; i < row.size(); ++i) {
        if (!std::isfinite(static_cast<double>(row[i]))) continue;
        id = static_cast<TokenId>(i);  // the last finite entry when rounding leaves u above 0
        u -= std::exp(static_cast<double>(row[i]));
        if (u <= 0) break;
      }
      ASSERT_TRUE(constraint.advance(state, id));
      if (id != eos) actions.push_back(map.to_action(id, tok.vocab_size()));
    }
    ASSERT_TRUE(strictly_valid(tok, actions, kConstraintShape, scratch, out));
  }
}

TEST(FormatConstraint, MaskedLogitsSampleValidChunksThroughEveryLmMap) {
  const FastTokenizer& tok = fast_fit_vocabulary();
  const auto v = static_cast<TokenId>(tok.vocab_size());
  sample_through_logits<float>(tok, LmMap(), v, static_cast<std::size_t>(v) + 1, 60);
  sample_through_logits<double>(tok, LmMap(), v, static_cast<std::size_t>(v) + 1, 60);
  // NORA: <robot_action_k> = 1000 + k here, eos 3, room for ids past the action tokens.
  sample_through_logits<float>(tok, LmMap::offset(1000), 3, static_cast<std::size_t>(1000 + v + 20),
                               50);
  // pi0-FAST: k -> vocab - 1 - 128 - k, eos 1.
  sample_through_logits<double>(tok, LmMap::from_end(v + 300, 128), 1,
                                static_cast<std::size_t>(v + 300), 50);
  std::vector<TokenId> table(static_cast<std::size_t>(v));
  for (TokenId k = 0; k < v; ++k) table[static_cast<std::size_t>(k)] = 7 + 3 * k;
  std::shuffle(table.begin(), table.end(), std::mt19937(8));  // scattered, with gaps
  sample_through_logits<float>(tok, LmMap::table(table), 2, static_cast<std::size_t>(7 + 3 * v),
                               50);
}

TEST(FormatConstraint, MaskLogitsLeavesAllowedEntriesUntouched) {
  const FastTokenizer& tok = fast_fit_vocabulary();
  const auto v = static_cast<TokenId>(tok.vocab_size());
  const FormatConstraint constraint(tok, kConstraintShape,
                                    {.lm_map = LmMap::offset(10), .eos_id = 2});
  std::vector<double> row(static_cast<std::size_t>(v) + 15);
  for (std::size_t i = 0; i < row.size(); ++i) row[i] = 0.25 * static_cast<double>(i);
  const FormatState s = constraint.start();
  constraint.mask_logits(s, std::span<double>(row));
  for (std::size_t i = 0; i < row.size(); ++i) {
    if (constraint.allowed(s, static_cast<TokenId>(i))) {
      EXPECT_EQ(row[i], 0.25 * static_cast<double>(i));
    } else {
      EXPECT_EQ(row[i], -std::numeric_limits<double>::infinity());
    }
  }
  EXPECT_FALSE(constraint.allowed(s, 2));       // eos before any coefficient
  EXPECT_FALSE(constraint.allowed(s, 9));       // below the action tokens
  EXPECT_FALSE(constraint.allowed(s, 10 + v));  // past them
}

// ---------------------------------------------------------------------------------------------
// Brute force on small vocabularies.

// A byte-level BPE whose token k decodes to the bytes tokens[k] (no merges: only decoding matters).
FastTokenizer bytes_tokenizer(const std::vector<std::string>& tokens, std::int64_t top,
                              std::int64_t min_token = 0) {
  nlohmann::json vocab = nlohmann::json::object();
  for (std::size_t k = 0; k < tokens.size(); ++k) {
    std::string text;
    for (const unsigned char b : tokens[k]) append_utf8(detail::kByteToChar[b], text);
    vocab[text] = k;
  }
  ProcessorConfig config;
  config.scale = {1.0};
  config.min_token = min_token;
  config.max_token = min_token + top;
  config.vocab_size = tokens.size();
  return FastTokenizer(
      BpeTokenizer::from_json(lrft::testing_support::byte_level_bpe_json(vocab), "test"), config);
}

// Bytes around every boundary of UTF-8 and of the alphabets below.
const std::vector<unsigned char>& interesting_bytes() {
  static const std::vector<unsigned char> bytes = {
      0x00, 0x01, 0x05, 0x09, 0x0A, 0x41, 0x7F, 0x80, 0x81, 0x8F, 0x90, 0x9F, 0xA0,
      0xBF, 0xC0, 0xC2, 0xC3, 0xDF, 0xE0, 0xED, 0xEF, 0xF0, 0xF4, 0xF5, 0xFF};
  return bytes;
}

struct BruteCase {
  std::vector<std::string> tokens;
  std::int64_t top = 0;
  ChunkShape shape;
};

BruteCase random_case(std::mt19937& rng) {
  static const std::int64_t kTops[] = {9,     0x41,   0x80,   0xC5,   0x7FF,   0x800,
                                       0x8A0, 0xD7FF, 0xFFFD, 0xFFFF, 0x10000, 0x10FFFF};
  static const ChunkShape kShapes[] = {{1, 2}, {2, 1}, {1, 3}, {3, 1}};
  BruteCase c;
  c.top = kTops[rng() % std::size(kTops)];
  c.shape = kShapes[rng() % std::size(kShapes)];
  const auto& bytes = interesting_bytes();
  const std::size_t v = 5 + rng() % 3;
  while (c.tokens.size() < v) {
    std::string t;
    const int roll = static_cast<int>(rng() % 10);
    if (roll < 3) {  // one whole character, sometimes above the top
      const char32_t cps[] = {0x05,  0x41,   0x7F,   0x80,   0xC5,    0x7FF,   0x800,
                              0x8A0, 0xD7FF, 0xE000, 0xFFFD, 0x10000, 0x10FFFF};
      append_utf8(cps[rng() % std::size(cps)], t);
    } else {
      const std::size_t len = 1 + rng() % 3;
      for (std::size_t i = 0; i < len; ++i)
        t.push_back(static_cast<char>(bytes[rng() % bytes.size()]));
    }
    if (std::find(c.tokens.begin(), c.tokens.end(), t) == c.tokens.end()) c.tokens.push_back(t);
  }
  // Always a few ASCII digits below every top, so that some chunk is reachable.
  for (const char* t : {"\x01", "\x05\x01"}) {
    if (std::find(c.tokens.begin(), c.tokens.end(), t) == c.tokens.end()) c.tokens.push_back(t);
  }
  return c;
}

// DFS over every sequence of at most `depth` tokens: for each prefix, the fewest further tokens
// to a strictly valid sequence (within the bound), compared at every prefix with the constraint
// under every token limit (and with its end-of-sequence rule).
class BruteForce {
 public:
  BruteForce(const FastTokenizer& tok, ChunkShape shape, int depth)
      : tok_(tok),
        shape_(shape),
        depth_(depth),
        plain_(tok, shape),
        with_eos_(tok, shape, {.eos_id = kEos}) {}

  void run() {
    std::vector<std::optional<FormatState>> limited(static_cast<std::size_t>(depth_) + 1);
    for (int m = 0; m <= depth_; ++m) {
      if (m >= plain_.min_tokens()) limited[static_cast<std::size_t>(m)] = plain_.start(m);
    }
    std::optional<FormatState> eos_state = with_eos_.start();
    prefix_.clear();
    (void)visit(limited, eos_state);
  }

  long checks() const noexcept { return checks_; }

 private:
  static constexpr TokenId kEos = 1000;
  static constexpr int kNever = 1 << 20;

  // Returns the fewest tokens after prefix_ to a valid sequence within the depth (kNever: none).
  int visit(const std::vector<std::optional<FormatState>>& limited,
            const std::optional<FormatState>& eos_state) {
    ++checks_;
    const bool valid =
        !prefix_.empty() && static_cast<bool>(tok_.decode_into(prefix_, shape_, out_, scratch_));
    if (eos_state) {
      EXPECT_EQ(with_eos_.can_end(*eos_state), valid) << describe();
      EXPECT_EQ(with_eos_.allowed(*eos_state, kEos), valid) << describe();
    } else {
      EXPECT_FALSE(valid) << "the constraint refused a prefix of a valid sequence: " << describe();
    }
    const int here = static_cast<int>(prefix_.size());
    int best = valid ? 0 : kNever;
    if (here == depth_) return best;
    std::vector<int> after(plain_.action_vocab_size());
    for (std::size_t k = 0; k < after.size(); ++k) {
      const auto id = static_cast<TokenId>(k);
      std::vector<std::optional<FormatState>> next(limited.size());
      for (std::size_t m = 0; m < limited.size(); ++m) {
        if (!limited[m] || !plain_.allowed(*limited[m], id)) continue;
        next[m] = *limited[m];
        EXPECT_TRUE(plain_.advance(*next[m], id));
      }
      std::optional<FormatState> next_eos;
      if (eos_state && with_eos_.allowed(*eos_state, id)) {
        next_eos = *eos_state;
        EXPECT_TRUE(with_eos_.advance(*next_eos, id));
      } else if (eos_state) {
        FormatState copy = *eos_state;
        EXPECT_FALSE(with_eos_.advance(copy, id));
        EXPECT_EQ(copy, *eos_state) << "a refused id changed the state";
      }
      prefix_.push_back(id);
      after[k] = visit(next, next_eos);
      prefix_.pop_back();
      if (after[k] != kNever) best = std::min(best, after[k] + 1);
    }
    // Under a limit of m tokens, token k is allowed exactly when a valid sequence of at most m
    // tokens starts with prefix_ + k.
    for (std::size_t m = 0; m < limited.size(); ++m) {
      if (!limited[m]) continue;
      for (std::size_t k = 0; k < after.size(); ++k) {
        const bool brute = after[k] != kNever && here + 1 + after[k] <= static_cast<int>(m);
        EXPECT_EQ(plain_.allowed(*limited[m], static_cast<TokenId>(k)), brute)
            << describe() << " + " << k << ", limit " << m;
      }
    }
    return best;
  }

  std::string describe() const {
    std::string s = "prefix [";
    for (const TokenId id : prefix_) s += " " + std::to_string(id);
    return s + " ]";
  }

  const FastTokenizer& tok_;
  ChunkShape shape_;
  int depth_;
  FormatConstraint plain_;
  FormatConstraint with_eos_;
  TokenIds prefix_;
  FastTokenizer::Scratch scratch_;
  ActionChunk out_;
  long checks_ = 0;
};

TEST(FormatConstraint, MaskEqualsBruteForceOnSmallVocabularies) {
  std::mt19937 rng(2024);
  long checks = 0;
  int cases = 0;
  while (cases < 16) {
    const BruteCase c = random_case(rng);
    const FastTokenizer tok = bytes_tokenizer(c.tokens, c.top);
    try {
      BruteForce brute(tok, c.shape, 5);
      brute.run();
      checks += brute.checks();
      ++cases;
    } catch (const lrft::core::InvalidArgument&) {
      // No valid chunk in this vocabulary: the constructor says so (tested below).
    }
    if (HasFailure()) {
      std::string tokens;
      for (const auto& t : c.tokens) {
        tokens += " [";
        for (const unsigned char b : t) tokens += " " + std::to_string(b);
        tokens += " ]";
      }
      FAIL() << "tokens" << tokens << ", top " << c.top << ", shape " << c.shape.horizon << " x "
             << c.shape.dim;
    }
  }
  EXPECT_GT(checks, 50000);
}

TEST(FormatConstraint, MaskEqualsBruteForceOverSingleBytesAtEveryTop) {
  // One token per byte on either side of each UTF-8 boundary (overlong forms, surrogates,
  // U+10FFFF, lead and continuation ranges) and one coefficient: every character of up to four
  // bytes is explored, at alphabet tops on the boundaries.
  std::vector<std::string> tokens;
  for (const int b : {0x05, 0x41, 0x7F, 0x80, 0x8F, 0x90, 0x9F, 0xA0, 0xBF, 0xC1, 0xC2, 0xDF, 0xE0,
                      0xED, 0xF0, 0xF4, 0xF5}) {
    tokens.emplace_back(1, static_cast<char>(b));
  }
  for (const std::int64_t top :
       {0x41, 0x7F, 0x80, 0x7FF, 0x800, 0xD7FF, 0xE000, 0xFFFF, 0x10000, 0x3FFFF, 0x10FFFF}) {
    const FastTokenizer tok = bytes_tokenizer(tokens, top);
    BruteForce brute(tok, {1, 1}, 4);
    brute.run();
    if (HasFailure()) FAIL() << "top " << top;
  }
}

TEST(FormatConstraint, MaskEqualsBruteForceOnAFastFitVocabulary) {
  // A small fit (alphabet of 12 codes, 20 tokens) over a 1 x 3 chunk.
  const FastTokenizer tok = FastTokenizer::fit(constraint_walks(200, 1, 3, 4),
                                               FastFitOptions{.vocab_size = 20, .scale = {5.0}});
  ASSERT_LE(tok.vocab_size(), 30u);
  BruteForce brute(tok, {1, 3}, 4);
  brute.run();
}

TEST(FormatConstraint, SplitCharactersAndTheAlphabetTop) {
  // Tokens: 0 = lead 0xC3, 1 = continuation 0x85 (with 0 the code point 0xC5), 2 = 'A',
  // 3 = lead 0xDF (every completion above the top 0xC5), 4 = 0xC3 0x85 whole.
  const FastTokenizer tok = bytes_tokenizer({"\xC3", "\x85", "A", "\xDF", "\xC3\x85"}, 0xC5);
  const FormatConstraint c(tok, {1, 2}, {.eos_id = 5});
  FormatState s = c.start();
  EXPECT_TRUE(c.allowed(s, 0));
  EXPECT_FALSE(c.allowed(s, 1));  // a continuation byte cannot start a character
  EXPECT_FALSE(c.allowed(s, 3));
  ASSERT_TRUE(c.advance(s, 0));
  EXPECT_TRUE(s.pending());
  EXPECT_EQ(s.pending_bytes(), 1);
  EXPECT_EQ(s.count(), 0);
  EXPECT_FALSE(c.can_end(s));
  EXPECT_TRUE(c.allowed(s, 1));
  EXPECT_FALSE(c.allowed(s, 2));  // 'A' after a lead byte is invalid UTF-8
  ASSERT_TRUE(c.advance(s, 1));
  EXPECT_FALSE(s.pending());
  EXPECT_EQ(s.count(), 1);
  ASSERT_TRUE(c.advance(s, 4));
  EXPECT_EQ(s.count(), 2);
  EXPECT_TRUE(c.can_end(s));
  EXPECT_FALSE(c.allowed(s, 2));  // a third coefficient
  ASSERT_TRUE(c.advance(s, 5));
  EXPECT_TRUE(s.ended());
  EXPECT_TRUE(c.allowed(s, 5));  // a finished row keeps the eos
  EXPECT_FALSE(c.allowed(s, 2));
}

TEST(FormatConstraint, RefusedIdsSayWhyAndLeaveTheState) {
  const FastTokenizer tok =
      bytes_tokenizer({"\xC3", "\x85", "A", "\xDF", "\xC3\x85", "\x80\x80"}, 0xC5);
  const FormatConstraint c(tok, {1, 2}, {.eos_id = 6});
  FormatState s = c.start();
  const FormatState before = s;
  const auto expect_refused = [&](TokenId id, Errc code) {
    FormatState copy = s;
    const auto r = c.advance(copy, id);
    ASSERT_FALSE(r) << "id " << id;
    EXPECT_EQ(r.error().code, code) << r.error().message;
    EXPECT_FALSE(r.error().message.empty());
    EXPECT_EQ(copy, s);
  };
  expect_refused(-1, Errc::id_out_of_range);
  expect_refused(7, Errc::id_out_of_range);
  expect_refused(1, Errc::invalid_utf8);
  expect_refused(3, Errc::out_of_alphabet);
  expect_refused(6, Errc::wrong_count);  // eos before any coefficient
  ASSERT_TRUE(c.advance(s, 0));
  expect_refused(6, Errc::wrong_count);  // eos inside a character
  expect_refused(2, Errc::invalid_utf8);
  ASSERT_TRUE(c.advance(s, 1));
  ASSERT_TRUE(c.advance(s, 2));
  expect_refused(2, Errc::wrong_count);  // a third coefficient
  ASSERT_TRUE(c.advance(s, 6));
  expect_refused(2, Errc::invalid_argument);  // after the end
  EXPECT_TRUE(c.advance(s, 6));               // eos again: a finished row
  EXPECT_NE(before, s);
}

TEST(FormatConstraint, TokenLimitKeepsTheEndReachable) {
  // 'A' (one coefficient) and "AAA" (three): 4 coefficients in at most 3 tokens and the eos.
  const FastTokenizer tok = bytes_tokenizer({"A", "AAA"}, 0x41);
  const FormatConstraint c(tok, {2, 2}, {.eos_id = 2});
  EXPECT_EQ(c.min_tokens(), 2);
  EXPECT_THROW((void)c.start(2), lrft::core::InvalidArgument);  // 2 tokens and the eos at least
  FormatState s = c.start(4);
  EXPECT_TRUE(c.allowed(s, 0));  // A AAA eos
  EXPECT_TRUE(c.allowed(s, 1));  // AAA A eos
  ASSERT_TRUE(c.advance(s, 0));
  EXPECT_TRUE(c.allowed(s, 1));
  EXPECT_FALSE(c.allowed(s, 0));  // A A leaves 2 coefficients for 1 token
  const auto r = c.advance(s, 0);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::wrong_count);
  EXPECT_NE(r.error().message.find("max_tokens"), std::string::npos) << r.error().message;
  FormatState unlimited = c.start();
  ASSERT_TRUE(c.advance(unlimited, 0));
  EXPECT_TRUE(c.allowed(unlimited, 0));  // A A A A eos
  EXPECT_EQ(c.min_tokens_to_end(unlimited), 1);
}

TEST(FormatConstraint, BadArgumentsThrow) {
  const FastTokenizer& tok = fast_fit_vocabulary();
  using lrft::core::InvalidArgument;
  EXPECT_THROW(FormatConstraint(tok, {0, 7}), InvalidArgument);
  EXPECT_THROW(FormatConstraint(tok, {5, -1}), InvalidArgument);
  const auto v = static_cast<TokenId>(tok.vocab_size());
  EXPECT_THROW(FormatConstraint(tok, kConstraintShape, {.eos_id = 3}),
               InvalidArgument);  // eos is an action token
  EXPECT_THROW(FormatConstraint(tok, kConstraintShape, {.eos_id = -2}),
               InvalidArgument);  // negative
  EXPECT_THROW(FormatConstraint(tok, kConstraintShape, {.lm_map = LmMap::table({1, 2, 3})}),
               InvalidArgument);
  EXPECT_THROW(FormatConstraint(tok, kConstraintShape, {.lm_map = LmMap::from_end(v, 128)}),
               InvalidArgument);
  // A per-dimension scale of another size than D.
  const FastTokenizer per_dim = FastTokenizer::fit(
      constraint_walks(100, 5, 3, 9), FastFitOptions{.vocab_size = 256, .scale = {10, 20, 30}});
  EXPECT_THROW(FormatConstraint(per_dim, {5, 7}), InvalidArgument);
  EXPECT_NO_THROW(FormatConstraint(per_dim, {5, 3}));
  // No valid chunk: every token is above the top.
  EXPECT_THROW(FormatConstraint(bytes_tokenizer({"A", "B"}, 0x20), {1, 2}), InvalidArgument);
  // A scale so small that a chunk can decode to infinity.
  ProcessorConfig tiny;
  tiny.scale = {1e-306};
  tiny.min_token = -300;
  EXPECT_THROW(FormatConstraint(FastTokenizer(tok.bpe(), tiny), kConstraintShape), InvalidArgument);

  const FormatConstraint c(tok, kConstraintShape, {.eos_id = v});
  const FormatState s = c.start();
  std::vector<float> short_row(static_cast<std::size_t>(v));  // no room for the eos
  EXPECT_THROW(c.mask_logits(s, std::span<float>(short_row)), InvalidArgument);
  std::vector<std::uint64_t> bits(3);
  EXPECT_THROW(c.allowed_actions(s, bits), InvalidArgument);
  EXPECT_THROW((void)c.start(0), InvalidArgument);
}

TEST(FormatConstraint, StateIsAPlainValue) {
  static_assert(std::is_trivially_copyable_v<FormatState>);
  const FastTokenizer& tok = fast_fit_vocabulary();
  const FormatConstraint c(tok, kConstraintShape);
  EXPECT_EQ(c.start(), FormatState{});
  FormatState s = c.start();
  const FormatState copy = s;
  ASSERT_TRUE(c.advance(s, 0));
  EXPECT_NE(s, copy);
  EXPECT_EQ(s.tokens(), 1);
}

#if !defined(LRFT_TEST_ADDRESS_SANITIZER)
TEST(FormatConstraint, QueriesAndUpdatesAllocateNothing) {
  for (const FastTokenizer* tok : {&fast_fit_vocabulary(), &hf_style_vocabulary()}) {
    const auto v = static_cast<TokenId>(tok->vocab_size());
    for (const std::size_t limit :
         {std::size_t{64} << 20, std::size_t{0}}) {  // bitsets, token by token
      const FormatConstraint c(*tok, kConstraintShape, {.eos_id = v, .max_table_bytes = limit});
      std::vector<float> row_f(static_cast<std::size_t>(v) + 1);
      std::vector<double> row_d(static_cast<std::size_t>(v) + 1);
      std::vector<std::uint64_t> bits((static_cast<std::size_t>(v) + 63) / 64);
      std::mt19937 rng(3);
      g_allocations = 0;
      g_count_allocations = true;
      for (int n = 0; n < 200; ++n) {
        FormatState s = c.start(n % 2 == 0 ? std::optional<std::int64_t>(40) : std::nullopt);
        while (!s.ended()) {
          c.mask_logits(s, std::span<float>(row_f));
          c.mask_logits(s, std::span<double>(row_d));
          c.allowed_actions(s, bits);
          TokenId id = c.can_end(s) ? v : -1;
          while (id < 0) {
            const auto k = static_cast<TokenId>(rng() % static_cast<unsigned>(v));
            if (c.allowed(s, k)) id = k;
          }
          if (!c.advance(s, id)) break;
        }
      }
      g_count_allocations = false;
      EXPECT_EQ(g_allocations, 0);
    }
  }
}
#endif

}  // namespace
