// The fast path of the `lrft` JSON Lines (cli/json_fast.hpp): it reads numbers to the same
// doubles as nlohmann::json, rejects what the JSON grammar rejects (so that the full reader
// reports it), and its writers print nlohmann::json::dump's bytes but for the digits of some
// doubles (the shortest that read back: cli/json_double.hpp). End to end, `lrft encode`,
// `decode` and `score` print the same bytes for a line read by the fast path as for its twin
// that only the full reader reads (a UTF-8 byte order mark in front), and the same message as
// before for a bad line.
#include "cli/decode_command.hpp"
#include "cli/encode_command.hpp"
#include "cli/json_fast.hpp"
#include "cli/score_command.hpp"

#include "support/process.hpp"

#include <lrft/core/npy.hpp>
#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace lrft::cli {
namespace {

using testing_support::TempDir;

// The double the fast reader gives for `text`, or nullopt where it leaves it to the full reader.
std::optional<double> fast_number(const std::string& text) {
  json_fast::Cursor c(text);
  double v = 0;
  if (!c.number(v) || !c.at_end()) return std::nullopt;
  return v;
}

std::uint64_t bits(double v) {
  return std::bit_cast<std::uint64_t>(v);
}

TEST(CliJsonFast, NumbersReadAsTheFullReaderReadsThem) {
  const char* accepted[] = {"0",
                            "-0",
                            "-0.0",
                            "0.0",
                            "1",
                            "-17",
                            "1.5",
                            "1e5",
                            "1E5",
                            "1e+5",
                            "-2.5e-3",
                            "0.1",
                            "123456789012345678",
                            "9007199254740993",
                            "-9223372036854775808",
                            "18446744073709551615",
                            "18446744073709551617",
                            "123456789012345678901234567890",
                            "4.9406564584124654e-324",
                            "2.2250738585072011e-308",
                            "1.7976931348623157e308",
                            "0.30000000000000004",
                            "1e-300",
                            "   3.25"};
  for (const char* text : accepted) {
    const auto fast = fast_number(text);
    ASSERT_TRUE(fast.has_value()) << text;
    const double full = nlohmann::json::parse(text).get<double>();
    EXPECT_EQ(bits(*fast), bits(full)) << text;
  }
  // What the JSON grammar rejects, or what from_chars cannot read exactly, goes to the full
  // reader, which reports it (or, for 1e-400, reads it as strtod does).
  const char* refused[] = {"01",   "+1",  ".5",    "1.",     "1.e5", "1e",     "-",   "--1", "NaN",
                           "-NaN", "inf", "1e999", "-1e999", "0x10", "1e-400", "1_0", ""};
  for (const char* text : refused) EXPECT_FALSE(fast_number(text).has_value()) << text;

  // Random doubles in their shortest form and in %.17g, with exponents from 1e-30 to 1e30.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> mantissa(-1.0, 1.0);
  std::uniform_int_distribution<int> exponent(-30, 30);
  for (int i = 0; i < 20000; ++i) {
    const double v = mantissa(rng) * std::pow(10.0, exponent(rng));
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "%.17g", v);
    for (const std::string& text : {std::string(buffer), nlohmann::json(v).dump()}) {
      const auto fast = fast_number(text);
      ASSERT_TRUE(fast.has_value()) << text;
      EXPECT_EQ(bits(*fast), bits(nlohmann::json::parse(text).get<double>())) << text;
    }
  }
}

// cli/decimal.hpp decides most numbers without from_chars; where it decides, it must give
// strtod's double (nlohmann's) for the hard cases too: decimals within a hair of the midpoint
// between two doubles, exact midpoints (ties to even), mantissas of 17 to 19 digits.
TEST(CliJsonFast, DecimalsNearAndAtMidpointsRoundAsStrtod) {
  auto expect_as_strtod = [](const std::string& text) {
    const auto fast = fast_number(text);
    ASSERT_TRUE(fast.has_value()) << text;
    EXPECT_EQ(bits(*fast), bits(std::strtod(text.c_str(), nullptr))) << text;
  };
  std::mt19937_64 rng(11);
  char buffer[64];
  // The midpoint between a double and the next, printed to 19, 18 and 17 significant digits
  // (long double holds it exactly), over the magnitudes of action values.
  std::uniform_real_distribution<double> unit(0.5, 1.0);
  std::uniform_int_distribution<int> exponent(-22, 3);
  for (int i = 0; i < 100000; ++i) {
    const double y = std::ldexp(unit(rng), exponent(rng) * 3);
    const long double mid = (static_cast<long double>(y) + std::nextafter(y, 2 * y)) / 2;  // exact
    for (int digits : {19, 18, 17}) {
      std::snprintf(buffer, sizeof buffer, "%.*Le", digits - 1, (i % 2 ? -1 : 1) * mid);
      expect_as_strtod(buffer);
    }
  }
  // Exact midpoints with at most 19 digits: in [2^50, 2^51) doubles are 0.25 apart, so
  // n + 0.125 + 0.25 j is a tie written with three decimals; in [2^52, 2^53), n + 0.5 with one.
  std::uniform_int_distribution<std::uint64_t> offset(0, (std::uint64_t{1} << 50) - 1);
  for (int i = 0; i < 20000; ++i) {
    const std::uint64_t n = (std::uint64_t{1} << 50) + offset(rng);
    std::snprintf(buffer, sizeof buffer, "%llu.%03d", static_cast<unsigned long long>(n),
                  125 + 250 * (i % 4));
    expect_as_strtod(buffer);
    const std::uint64_t big = (std::uint64_t{1} << 52) + offset(rng);
    std::snprintf(buffer, sizeof buffer, "%llu.5", static_cast<unsigned long long>(big));
    expect_as_strtod(buffer);
  }
  // Random mantissas of 17 to 19 digits, up to 22 places after the point.
  std::uniform_int_distribution<std::uint64_t> mantissa(std::uint64_t{10000000000000000},
                                                        std::uint64_t{9999999999999999999u});
  std::uniform_int_distribution<int> places(1, 22);
  for (int i = 0; i < 100000; ++i) {
    std::snprintf(buffer, sizeof buffer, "%llue-%d", static_cast<unsigned long long>(mantissa(rng)),
                  places(rng));
    expect_as_strtod(buffer);
  }
}

TEST(CliJsonFast, Int32AsTheFullReaderChecksIt) {
  auto fast = [](const std::string& text) -> std::optional<std::int32_t> {
    json_fast::Cursor c(text);
    std::int32_t v = 0;
    if (!c.int32(v) || !c.at_end()) return std::nullopt;
    return v;
  };
  EXPECT_EQ(fast("0"), 0);
  EXPECT_EQ(fast("-0"), 0);
  EXPECT_EQ(fast("2147483647"), 2147483647);
  EXPECT_EQ(fast("-2147483648"), std::numeric_limits<std::int32_t>::min());
  for (const char* text : {"2147483648", "-2147483649", "1.0", "1e2", "01", "+1", "1.5", ""}) {
    EXPECT_FALSE(fast(text).has_value()) << text;
  }
}

TEST(CliJsonFast, WritersPrintWhatDumpPrintsInTheShortestDigits) {
  std::vector<double> values = {0.0,
                                -0.0,
                                1.0,
                                -1.0,
                                0.1,
                                1e-5,
                                1e-4,
                                123456789.0,
                                1e15,
                                1e16,
                                1e17,
                                1.5e300,
                                5e-324,
                                std::numeric_limits<double>::max(),
                                std::numeric_limits<double>::min(),
                                std::numeric_limits<double>::quiet_NaN(),
                                std::numeric_limits<double>::infinity(),
                                -std::numeric_limits<double>::infinity()};
  std::mt19937_64 rng(9);
  for (int i = 0; i < 20000; ++i) {
    values.push_back(std::bit_cast<double>(rng()));  // every exponent, NaNs included
    values.push_back(std::uniform_real_distribution<double>(-1.0, 1.0)(rng));
  }
  for (const double v : values) {
    std::string out;
    json_fast::append_double(out, v);
    if (!std::isfinite(v)) {
      EXPECT_EQ(out, "null");  // as dump prints it
      continue;
    }
    // cli_json_double_test.cpp checks the digits and the layout against dump's
    char buffer[json_double::kBufferChars];
    EXPECT_EQ(out, std::string(buffer, json_double::write(buffer, v)));
    EXPECT_EQ(nlohmann::json::parse(out).get<double>(), v) << out;
  }
  for (const std::int64_t v :
       {std::int64_t{0}, std::int64_t{-1}, std::int64_t{70},
        std::numeric_limits<std::int64_t>::min(), std::numeric_limits<std::int64_t>::max()}) {
    std::string out;
    json_fast::append_int(out, v);
    EXPECT_EQ(out, nlohmann::json(v).dump());
  }
  const core::TokenIds ids = {0, 5, -3, 2147483647};
  std::string out;
  json_fast::append_ids(out, ids);
  EXPECT_EQ(out, nlohmann::json(ids).dump());
  core::ActionChunk chunk(3, 2);
  chunk << 0.0, -0.0, 1e-7, 0.25, -3.0, 1e21;
  out.clear();
  json_fast::append_chunk(out, chunk);
  EXPECT_EQ(out, chunk_to_json(chunk).dump());
  // Written in place after what `out` holds, the longest texts and a NaN (null) included.
  core::ActionChunk longest(10, 7);
  longest.setConstant(-1.2345678901234568e-300);
  longest(4, 5) = std::numeric_limits<double>::quiet_NaN();
  std::string expected = "{\"actions\":[";
  for (core::Index t = 0; t < longest.rows(); ++t) {
    expected += t == 0 ? "[" : ",[";
    for (core::Index k = 0; k < longest.cols(); ++k) {
      if (k != 0) expected += ',';
      json_fast::append_double(expected, longest(t, k));
    }
    expected += ']';
  }
  expected += ']';
  out = "{\"actions\":";
  json_fast::append_chunk(out, longest);
  EXPECT_EQ(out, expected);
  EXPECT_EQ(out.substr(out.find("null") - 25, 30), "-1.2345678901234568e-300,null,");
}

TEST(CliJsonFast, LinesOfOtherShapesAreLeftToTheFullReader) {
  std::vector<double> values;
  core::Index rows = 0;
  core::Index cols = 0;
  EXPECT_TRUE(
      json_fast::read_actions_line(" { \"actions\" :[[1, -0],\t[2e0,3]] }\r", values, rows, cols));
  EXPECT_EQ(rows, 2);
  EXPECT_EQ(cols, 2);
  EXPECT_EQ(values, (std::vector<double>{1, 0, 2, 3}));
  EXPECT_FALSE(std::signbit(values[1]));
  for (const char* text :
       {"{\"actions\": [[1]], \"x\": 0}", "{\"x\": 0, \"actions\": [[1]]}", "{\"actions\": []}",
        "{\"actions\": [[]]}", "{\"actions\": [[1, 2], [3]]}", "{\"actions\": [[1]]} x",
        "{\"act\\u0069ons\": [[1]]}", "\xEF\xBB\xBF{\"actions\": [[1]]}", "{\"actions\": [[1,]]}",
        "{\"actions\": [[1]],}", "{\"actions\": [[null]]}", "[[1]]", "{\"actions\": [[1]]"}) {
    EXPECT_FALSE(json_fast::read_actions_line(text, values, rows, cols)) << text;
  }
  core::TokenIds ids;
  EXPECT_TRUE(json_fast::read_ids_line("{\"ids\": []}", ids));
  EXPECT_TRUE(ids.empty());
  EXPECT_TRUE(json_fast::read_ids_line("{\"ids\":[1,-0, 7 ]}", ids));
  EXPECT_EQ(ids, (core::TokenIds{1, 0, 7}));
  for (const char* text : {"{\"ids\": [1.0]}", "{\"ids\": [1e2]}", "{\"ids\": [99999999999]}",
                           "{\"ids\": [1], \"ids\": [2]}", "{\"ids\": [1], \"x\": 1}", "{}"}) {
    EXPECT_FALSE(json_fast::read_ids_line(text, ids)) << text;
  }
}

struct Run {
  int status;
  std::string out;
  std::string err;
};

template <typename F>
Run run_with(F&& command, std::vector<std::string> args, const std::string& input) {
  std::istringstream in(input);
  std::ostringstream out;
  std::ostringstream err;
  const int status = command(args, Io{in, out, err});
  return {status, out.str(), err.str()};
}

// A FAST tokenizer fitted on random 4 x 3 chunks, in a scratch directory.
class CliFastPath : public ::testing::Test {
 protected:
  void SetUp() override {
    core::Rng rng(3);
    for (int i = 0; i < 120; ++i) {
      core::ActionChunk c(4, 3);
      for (core::Index k = 0; k < c.size(); ++k) c(k) = rng.uniform(-1.0, 1.0);
      chunks_.push_back(c);
    }
    tokenizer::FastFitOptions fit;
    fit.vocab_size = 300;
    fit.alphabet_margin = 8;
    tokenizer::FastTokenizer::fit(chunks_, fit).save(dir_ / "tok");
  }
  std::string tok() const { return (dir_ / "tok").string(); }
  // Each line, and its twin behind a byte order mark, which only the full reader reads.
  static std::string with_twins(const std::vector<std::string>& lines) {
    std::string text;
    for (const auto& line : lines) text += line + "\n\xEF\xBB\xBF" + line + "\n";
    return text;
  }
  // The output lines come in equal pairs.
  static void expect_twins_equal(const std::string& out, std::size_t count) {
    std::istringstream lines(out);
    std::string a;
    std::string b;
    std::size_t n = 0;
    while (std::getline(lines, a)) {
      ASSERT_TRUE(std::getline(lines, b));
      EXPECT_EQ(a, b);
      ++n;
    }
    EXPECT_EQ(n, count);
  }
  TempDir dir_;
  std::vector<core::ActionChunk> chunks_;
};

TEST_F(CliFastPath, EncodePrintsTheFullReadersBytes) {
  std::vector<std::string> lines;
  for (int i = 0; i < 20; ++i) {
    lines.push_back(nlohmann::json{{"actions", chunk_to_json(chunks_[i])}}.dump());
  }
  lines.push_back("{\"actions\": [[0, -0, 1], [1e-1, -2.5E-1, 0.5e0], [3e-1, 0, 0], [0, 0, 0]]}");
  lines.push_back("  {\"actions\" : [ [0.1,0.2,0.3] , [ 0.4 , 0.5 , 0.6 ] ] }  \t");
  lines.push_back("{\"actions\": [[0.123456789012345678901234567890, -0.0, 1], [1, 1, 1]]}");
  lines.push_back("{\"actions\": [[0.5, 0.5, 0.5]], \"extra\": [1, 2]}");  // extra keys: full
  const auto r = run_with(run_encode, {"--tokenizer", tok()}, with_twins(lines));
  ASSERT_EQ(r.status, 0) << r.err;
  expect_twins_equal(r.out, lines.size());
  EXPECT_NE(r.out.find("{\"ids\":["), std::string::npos);
}

TEST_F(CliFastPath, DecodeAndScorePrintTheFullReadersBytes) {
  std::vector<core::TokenIds> ids;
  const auto tokenizer = tokenizer::FastTokenizer::load(tok());
  for (int i = 0; i < 20; ++i) ids.push_back(*tokenizer.encode(chunks_[i]));
  std::vector<std::string> lines;
  for (const auto& x : ids) lines.push_back(nlohmann::json{{"ids", x}}.dump());
  lines.push_back("{\"ids\": []}");
  lines.push_back("{\"ids\": [99999]}");
  lines.push_back("{\"ids\": [-0, 1]}");
  lines.push_back("{ \"ids\" : [ " + std::to_string(ids[0][0]) + " ] , \"extra\": 1}");
  for (const char* mode : {"strict", "reference", "pad-or-truncate", "prefix-rows"}) {
    const auto r =
        run_with(run_decode, {"--tokenizer", tok(), "--horizon", "4", "--dim", "3", "--mode", mode},
                 with_twins(lines));
    ASSERT_EQ(r.status, 0) << r.err;
    expect_twins_equal(r.out, lines.size());
  }

  std::vector<std::string> score_lines;
  for (std::size_t i = 0; i + 1 < ids.size(); ++i) {
    score_lines.push_back(nlohmann::json{
        {"pred", ids[i + 1]},
        {"target", ids[i]},
        {"horizon", 4},
        {"dim", 3}}.dump());
    score_lines.push_back(
        nlohmann::json{{"pred", ids[i]}, {"target_actions", chunk_to_json(chunks_[i])}}.dump());
  }
  score_lines.push_back("{\"dim\": 3, \"horizon\": 4, \"target\": " +
                        nlohmann::json(ids[0]).dump() + ", \"pred\": [1, 2]}");
  score_lines.push_back("{\"pred\": [], \"target_actions\": [[0, 0, 0], [1, 1, 1]], \"dim\": 3}");
  score_lines.push_back("{\"pred\": [99999], \"target\": " + nlohmann::json(ids[1]).dump() +
                        ", \"horizon\": 4, \"dim\": 3}");
  const auto s = run_with(run_score, {"--tokenizer", tok()}, with_twins(score_lines));
  ASSERT_EQ(s.status, 0) << s.err;
  expect_twins_equal(s.out, score_lines.size());
}

TEST_F(CliFastPath, BadLinesGetTheMessagesOfBefore) {
  // The messages lrft printed before the fast path, for lines it leaves to the full reader.
  const std::pair<std::string, std::string> encode_cases[] = {
      {"{\"actions\": [[1, 2, 3]] ",
       "line 2: malformed JSON: [json.exception.parse_error.101] parse error at line 1, column "
       "25: syntax error while parsing object - unexpected end of input; expected '}'\n"},
      {"{\"actions\": [[1e999, 0, 0]]}",
       "line 2: malformed JSON: [json.exception.out_of_range.406] number overflow parsing "
       "'1e999'\n"},
      {"{\"actions\": []}", "line 2: actions: expected a non-empty array of rows\n"},
      {"{\"actions\": [[]]}", "line 2: actions: row 0 is not a non-empty array of numbers\n"},
      {"{\"actions\": [[1,2],[3]]}", "line 2: actions: row 1 does not have 2 values\n"},
      {"{\"actions\": [[1,\"x\"]]}",
       "line 2: actions: row 0, dimension 1 is not a finite number\n"},
      {"[1]", "line 2: expected an object with field \"actions\"\n"},
      {"{\"actions\": [[01]]}",
       "line 2: malformed JSON: [json.exception.parse_error.101] parse error at line 1, column "
       "16: syntax error while parsing array - unexpected number literal; expected ']'\n"},
      {"{\"actions\": [[NaN]]}",
       "line 2: malformed JSON: [json.exception.parse_error.101] parse error at line 1, column "
       "15: syntax error while parsing value - invalid literal; last read: '\"actions\": [[N'\n"}};
  const std::string good = "{\"actions\": [[0.1, 0.2, 0.3]]}\n";
  for (const auto& [line, message] : encode_cases) {
    const auto r = run_with(run_encode, {"--tokenizer", tok()}, good + line + "\n" + good);
    EXPECT_EQ(r.status, 1) << line;
    EXPECT_EQ(r.err, message) << line;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << line;
  }
  const std::pair<std::string, std::string> decode_cases[] = {
      {"{\"ids\": [1.5]}", "line 1: ids[0] is not a 32-bit integer\n"},
      {"{\"ids\": [99999999999]}", "line 1: ids[0] is not a 32-bit integer\n"},
      {"{}", "line 1: expected an object with an array field \"ids\"\n"},
      {"{\"ids\": [1,]}",
       "line 1: malformed JSON: [json.exception.parse_error.101] parse error at line 1, column "
       "12: syntax error while parsing value - unexpected ']'; expected '[', '{', or a literal\n"}};
  for (const auto& [line, message] : decode_cases) {
    const auto r =
        run_with(run_decode, {"--tokenizer", tok(), "--horizon", "4", "--dim", "3"}, line + "\n");
    EXPECT_EQ(r.status, 1) << line;
    EXPECT_EQ(r.err, message) << line;
  }
  const std::pair<std::string, std::string> score_cases[] = {
      {"{\"pred\": [1], \"target\": [1]}", "line 1: \"horizon\" must be a positive integer\n"},
      {"{\"pred\": [1], \"target\": [1], \"horizon\": 0, \"dim\": 3}",
       "line 1: \"horizon\" must be a positive integer\n"},
      {"{\"pred\": [1], \"tgt\": [1]}", "line 1: unknown field \"tgt\"\n"},
      {"{\"pred\": [1], \"target\": [1], \"target_actions\": [[1, 2, 3]]}",
       "line 1: give \"target\" or \"target_actions\", not both\n"},
      {"{\"pred\": [1], \"target_actions\": [[1, 2, 3]], \"horizon\": 2}",
       "line 1: \"horizon\" disagrees with target_actions\n"},
      {"{\"pred\": [1.5], \"target\": [1], \"horizon\": 4, \"dim\": 3}",
       "line 1: \"pred\"[0] is not a 32-bit integer id\n"}};
  for (const auto& [line, message] : score_cases) {
    const auto r = run_with(run_score, {"--tokenizer", tok()}, line + "\n");
    EXPECT_EQ(r.status, 1) << line;
    EXPECT_EQ(r.err, message) << line;
  }
}

TEST_F(CliFastPath, NpyInAndOut) {
  std::vector<double> values;
  for (int i = 0; i < 10; ++i) {
    for (core::Index t = 0; t < 4; ++t) {
      for (core::Index k = 0; k < 3; ++k) values.push_back(chunks_[i](t, k));
    }
  }
  const std::vector<std::size_t> shape{10, 4, 3};
  core::write_npy(dir_ / "chunks.npy", shape, values);
  const std::string npy = (dir_ / "chunks.npy").string();
  const auto jsonl = run_with(run_encode, {"--tokenizer", tok(), "--actions", npy}, "");
  ASSERT_EQ(jsonl.status, 0) << jsonl.err;
  std::string lines;
  for (int i = 0; i < 10; ++i) {
    lines += nlohmann::json{{"actions", chunk_to_json(chunks_[i])}}.dump() + "\n";
  }
  EXPECT_EQ(jsonl.out, run_with(run_encode, {"--tokenizer", tok()}, lines).out);
  const std::string ids_npy = (dir_ / "ids.npy").string();
  const auto to_npy =
      run_with(run_encode, {"--tokenizer", tok(), "--actions", npy, "--out", ids_npy}, "");
  ASSERT_EQ(to_npy.status, 0) << to_npy.err;
  EXPECT_EQ(to_npy.out, "");
  const auto ids = core::read_npy(ids_npy);
  EXPECT_EQ(ids.dtype, "<i4");
  ASSERT_EQ(ids.shape.size(), 2U);
  EXPECT_EQ(ids.shape[0], 10U);
  std::istringstream id_lines(jsonl.out);
  std::string line;
  for (std::size_t i = 0; std::getline(id_lines, line); ++i) {
    const auto expected = nlohmann::json::parse(line)["ids"].get<core::TokenIds>();
    for (std::size_t j = 0; j < ids.shape[1]; ++j) {
      EXPECT_EQ(ids.data[i * ids.shape[1] + j], j < expected.size() ? expected[j] : -1);
    }
  }
  const std::vector<std::string> decode = {"--tokenizer", tok(), "--horizon", "4", "--dim", "3"};
  auto with = [&](std::vector<std::string> more) {
    auto args = decode;
    args.insert(args.end(), more.begin(), more.end());
    return args;
  };
  const auto from_npy = run_with(run_decode, with({"--ids", ids_npy}), "");
  ASSERT_EQ(from_npy.status, 0) << from_npy.err;
  EXPECT_EQ(from_npy.out, run_with(run_decode, decode, jsonl.out).out);
  const std::string out_npy = (dir_ / "out.npy").string();
  const std::string valid_npy = (dir_ / "valid.npy").string();
  const auto chunks_npy =
      run_with(run_decode, with({"--ids", ids_npy, "--out", out_npy, "--valid", valid_npy}), "");
  ASSERT_EQ(chunks_npy.status, 0) << chunks_npy.err;
  EXPECT_EQ(chunks_npy.err, "");
  const auto decoded = core::read_npy(out_npy);
  EXPECT_EQ(decoded.dtype, "<f8");
  EXPECT_EQ(decoded.shape, shape);
  std::istringstream decoded_lines(from_npy.out);
  for (std::size_t i = 0; std::getline(decoded_lines, line); ++i) {
    const auto rows = nlohmann::json::parse(line)["actions"];
    for (std::size_t t = 0; t < 4; ++t) {
      for (std::size_t k = 0; k < 3; ++k) {
        EXPECT_EQ(decoded.data[(i * 4 + t) * 3 + k], rows[t][k].get<double>());
      }
    }
  }
  const auto valid = core::read_npy(valid_npy);
  EXPECT_EQ(valid.dtype, "|b1");
  EXPECT_EQ(valid.data, std::vector<double>(10, 1.0));

  // A row that does not decode: zeros, false in --valid, counted on stderr; float32 on request.
  const std::vector<std::size_t> id_shape{2, 2};
  core::write_npy_int32(dir_ / "bad.npy", id_shape, std::vector<std::int32_t>{99999, -1, -1, -1});
  const auto bad = run_with(run_decode,
                            with({"--ids", (dir_ / "bad.npy").string(), "--out", out_npy,
                                  "--float32", "--valid", valid_npy}),
                            "");
  ASSERT_EQ(bad.status, 0) << bad.err;
  EXPECT_EQ(
      bad.err.rfind("lrft decode: 2 of 2 did not decode; the first, row 0: id_out_of_range", 0), 0U)
      << bad.err;
  EXPECT_EQ(core::read_npy(out_npy).dtype, "<f4");
  EXPECT_EQ(core::read_npy(out_npy).data, std::vector<double>(2 * 4 * 3, 0.0));
  EXPECT_EQ(core::read_npy(valid_npy).data, std::vector<double>(2, 0.0));

  // --out ids.jsonl holds what the standard output would.
  const auto to_file =
      run_with(run_encode, {"--tokenizer", tok(), "--out", (dir_ / "ids.jsonl").string()}, lines);
  ASSERT_EQ(to_file.status, 0) << to_file.err;
  EXPECT_EQ(testing_support::read_file(dir_ / "ids.jsonl"), jsonl.out);

  // Errors: a non-finite action names the chunk; ids that are not integers; usage.
  values[5] = std::numeric_limits<double>::quiet_NaN();
  core::write_npy(dir_ / "nan.npy", shape, values);
  const auto nan =
      run_with(run_encode, {"--tokenizer", tok(), "--actions", (dir_ / "nan.npy").string()}, "");
  EXPECT_EQ(nan.status, 1);
  EXPECT_NE(nan.err.find("chunk 0, step 1, dimension 2 is not finite"), std::string::npos)
      << nan.err;
  EXPECT_EQ(run_with(run_decode, with({"--ids", npy}), "").status, 1);  // float64 ids
  EXPECT_EQ(run_with(run_decode, with({"--float32"}), "").status, 2);

  // The chunks are read from the file as they encode: a file cut short is named before any
  // work, and so is one whose header is cut.
  const std::string whole = testing_support::read_file(dir_ / "chunks.npy");
  for (const std::size_t cut : {whole.size() - 1, std::size_t{40}}) {
    testing_support::write_file(dir_ / "cut.npy", whole.substr(0, cut));
    const auto cut_run =
        run_with(run_encode, {"--tokenizer", tok(), "--actions", (dir_ / "cut.npy").string()}, "");
    EXPECT_EQ(cut_run.status, 1);
    EXPECT_EQ(cut_run.out, "");
    EXPECT_NE(cut_run.err.find("cut.npy"), std::string::npos) << cut_run.err;
    EXPECT_NE(cut_run.err.find("truncated"), std::string::npos) << cut_run.err;
  }
  // --out chunks.npy is written as the rows decode; a line that fails stops the command and
  // leaves the file that was there.
  testing_support::write_file(dir_ / "keep.npy", "old");
  const auto stopped = run_with(run_decode, with({"--out", (dir_ / "keep.npy").string()}),
                                jsonl.out + "{\"ids\": [1,\n");
  EXPECT_EQ(stopped.status, 1);
  EXPECT_EQ(testing_support::read_file(dir_ / "keep.npy"), "old");
  EXPECT_FALSE(std::filesystem::exists(dir_ / "keep.npy.tmp"));
  // An --out that cannot be written is an error naming it.
  const auto unwritable = run_with(
      run_decode, with({"--ids", ids_npy, "--out", (dir_ / "no" / "out.npy").string()}), "");
  EXPECT_EQ(unwritable.status, 1);
  EXPECT_NE(unwritable.err.find("out.npy"), std::string::npos) << unwritable.err;
}

}  // namespace
}  // namespace lrft::cli
