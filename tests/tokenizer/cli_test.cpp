// End-to-end tests of `lrft fit`, `lrft encode` and `lrft decode`, run through their functions
// (cli/<name>_command.hpp) on string streams.
#include "cli/decode_command.hpp"
#include "cli/encode_command.hpp"
#include "cli/fit_command.hpp"

#include <lrft/core/npy.hpp>
#include <lrft/core/rng.hpp>

#include "support/chunks.hpp"
#include "support/process.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

namespace {

using lrft::testing_support::TempDir;
using lrft::testing_support::write_file;

struct Run {
  int status;
  std::string out;
  std::string err;
};

template <typename F>
Run run(F&& command, std::vector<std::string> args, const std::string& input = "") {
  std::istringstream in(input);
  std::ostringstream out;
  std::ostringstream err;
  const int status = command(args, lrft::cli::Io{in, out, err});
  return {status, out.str(), err.str()};
}

// `n` uniform chunks of h x d (drawn time step by time step), one {"actions": rows} a line.
std::string chunks_jsonl(int n, int h, int d, std::uint64_t seed) {
  using lrft::testing_support::FillOrder;
  std::string text;
  for (const auto& c : lrft::testing_support::uniform_chunks(n, h, d, seed, FillOrder::by_row)) {
    nlohmann::json rows = nlohmann::json::array();
    for (lrft::core::Index t = 0; t < c.rows(); ++t) {
      nlohmann::json row = nlohmann::json::array();
      for (lrft::core::Index k = 0; k < c.cols(); ++k) row.push_back(c(t, k));
      rows.push_back(row);
    }
    text += nlohmann::json{{"actions", rows}}.dump() + "\n";
  }
  return text;
}

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    write_file(dir_ / "chunks.jsonl", chunks_jsonl(150, 4, 3, 1));
    const auto r =
        run(lrft::cli::run_fit, {"--actions", (dir_ / "chunks.jsonl").string(), "--out", tok()});
    ASSERT_EQ(r.status, 0) << r.err;
    fit_output_ = r.out;
  }
  std::string tok() const { return (dir_ / "tok").string(); }
  TempDir dir_;
  std::string fit_output_;
};

TEST_F(Cli, FitPrintsASummaryAndWritesTheDirectory) {
  for (const char* key : {"chunks:               150", "alphabet size:", "vocabulary size:",
                          "mean tokens / chunk:", "RMSE per dimension:", "time:"}) {
    EXPECT_NE(fit_output_.find(key), std::string::npos) << key << "\n" << fit_output_;
  }
  EXPECT_TRUE(std::filesystem::exists(dir_ / "tok" / "tokenizer.json"));
  EXPECT_TRUE(std::filesystem::exists(dir_ / "tok" / "processor_config.json"));
}

TEST_F(Cli, FitReadsNpyAndHonoursOptions) {
  lrft::core::Rng rng(2);
  std::vector<double> values(60 * 4 * 3);
  for (double& v : values) v = rng.uniform(-1.0, 1.0);
  const std::vector<std::size_t> shape{60, 4, 3};
  lrft::core::write_npy(dir_ / "a.npy", shape, values);
  const auto r = run(lrft::cli::run_fit,
                     {"--actions", (dir_ / "a.npy").string(), "--out", (dir_ / "t2").string(),
                      "--vocab-size", "600", "--scale", "10,20,30", "--min-frequency", "3",
                      "--initial-alphabet", "none", "--max-token-length", "4"});
  ASSERT_EQ(r.status, 0) << r.err;
  const auto tok = lrft::tokenizer::FastTokenizer::load(dir_ / "t2");
  EXPECT_EQ(tok.scale(), (std::vector<double>{10, 20, 30}));
  EXPECT_EQ(tok.config().vocab_size, 600U);
  for (lrft::core::TokenId id = 0; id < static_cast<lrft::core::TokenId>(tok.vocab_size()); ++id) {
    std::vector<char32_t> cps;
    ASSERT_TRUE(lrft::tokenizer::decode_utf8(tok.bpe().id_to_token(id),
                                             lrft::tokenizer::Utf8Errors::reject, cps));
    EXPECT_LE(cps.size(), 4U);
  }
  const auto m = run(lrft::cli::run_fit,
                     {"--actions", (dir_ / "a.npy").string(), "--out", (dir_ / "t3").string(),
                      "--vocab-size", "600", "--alphabet-margin", "4"});
  ASSERT_EQ(m.status, 0) << m.err;
  const auto plain = run(lrft::cli::run_fit, {"--actions", (dir_ / "a.npy").string(), "--out",
                                              (dir_ / "t4").string(), "--vocab-size", "600"});
  ASSERT_EQ(plain.status, 0) << plain.err;
  EXPECT_EQ(lrft::tokenizer::FastTokenizer::load(dir_ / "t3").min_token(),
            lrft::tokenizer::FastTokenizer::load(dir_ / "t4").min_token() - 4);
}

// --tune-scales in the process (a program with Ceres: lrft-ceres, and these tests); `lrft`
// hands it to lrft-ceres (tests/examples/cli_program_test.cpp).
TEST_F(Cli, FitTunesScalesWhereCeresIs) {
  const auto r =
      run(lrft::cli::run_fit, {"--actions", (dir_ / "chunks.jsonl").string(), "--out",
                               (dir_ / "tuned").string(), "--tune-scales", "--token-budget", "8"});
#if defined(LRFT_CLI_WITH_CERES)
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("tuned scales (budget 8.00 tokens per chunk)"), std::string::npos) << r.out;
  EXPECT_EQ(lrft::tokenizer::FastTokenizer::load(dir_ / "tuned").scale().size(), 3U);
#else
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--tune-scales needs Ceres"), std::string::npos) << r.err;
#endif
  // The tuning options without --tune-scales, with or without Ceres: a usage error.
  const auto bad = run(lrft::cli::run_fit, {"--actions", "x", "--out", "y", "--max-error", "0.1"});
  EXPECT_EQ(bad.status, 2);
  EXPECT_NE(bad.err.find("--tune-scales"), std::string::npos) << bad.err;
}

TEST_F(Cli, FitUsageAndDataErrors) {
  EXPECT_EQ(run(lrft::cli::run_fit, {}).status, 2);
  EXPECT_EQ(run(lrft::cli::run_fit, {"--actions", "x.npy"}).status, 2);
  EXPECT_EQ(
      run(lrft::cli::run_fit, {"--actions", "x", "--out", "y", "--initial-alphabet", "all"}).status,
      2);
  EXPECT_EQ(
      run(lrft::cli::run_fit, {"--actions", "x", "--out", "y", "--alphabet-margin", "-1"}).status,
      2);
  EXPECT_EQ(run(lrft::cli::run_fit, {"--actions", "x", "--out", "y", "--alphabet-margin", "3",
                                     "--initial-alphabet", "none"})
                .status,
            2);
  EXPECT_EQ(run(lrft::cli::run_fit, {"--actions", "x", "--out", "y", "--vocab-size", "ten"}).status,
            2);
  EXPECT_EQ(run(lrft::cli::run_fit, {"--actions", "x", "--out", "y", "--bogus", "1"}).status, 2);
  const auto missing =
      run(lrft::cli::run_fit, {"--actions", (dir_ / "none.jsonl").string(), "--out", tok()});
  EXPECT_EQ(missing.status, 1);
  EXPECT_NE(missing.err.find("none.jsonl"), std::string::npos);
  write_file(dir_ / "bad.jsonl", chunks_jsonl(2, 4, 3, 1) + "{\"actions\": [[1, 2, \"x\"]]}\n");
  const auto bad =
      run(lrft::cli::run_fit, {"--actions", (dir_ / "bad.jsonl").string(), "--out", tok()});
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.err.find("line 3"), std::string::npos) << bad.err;
  write_file(dir_ / "empty.jsonl", "");
  EXPECT_EQ(run(lrft::cli::run_fit, {"--actions", (dir_ / "empty.jsonl").string(), "--out", tok()})
                .status,
            1);
  EXPECT_EQ(run(lrft::cli::run_fit, {"--actions", (dir_ / "chunks.jsonl").string(), "--out", tok(),
                                     "--vocab-size", "3"})
                .status,
            1);
  EXPECT_EQ(run(lrft::cli::run_fit, {"--help"}).status, 0);
}

TEST_F(Cli, EncodeThenDecodeRoundTrips) {
  const std::string input = chunks_jsonl(20, 4, 3, 1);
  const auto enc = run(lrft::cli::run_encode, {"--tokenizer", tok()}, input);
  ASSERT_EQ(enc.status, 0) << enc.err;
  const auto dec =
      run(lrft::cli::run_decode, {"--tokenizer", tok(), "--horizon", "4", "--dim", "3"}, enc.out);
  ASSERT_EQ(dec.status, 0) << dec.err;
  std::istringstream in_lines(input);
  std::istringstream out_lines(dec.out);
  std::string a;
  std::string b;
  int n = 0;
  while (std::getline(in_lines, a) && std::getline(out_lines, b)) {
    const auto original = nlohmann::json::parse(a)["actions"];
    const auto decoded = nlohmann::json::parse(b);
    ASSERT_TRUE(decoded["valid"].get<bool>()) << b;
    for (int t = 0; t < 4; ++t) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(decoded["actions"][t][k].get<double>(), original[t][k].get<double>(), 0.05 * 2);
      }
    }
    ++n;
  }
  EXPECT_EQ(n, 20);

  // With the tokenizer passed loaded (as a program running many commands, or the fuzz target,
  // does): the same lines, and no --tokenizer beside it.
  const auto loaded = lrft::tokenizer::FastTokenizer::load(tok());
  const auto enc_loaded = run(
      [&](const auto& args, lrft::cli::Io io) { return lrft::cli::encode_main(args, io, &loaded); },
      {}, input);
  ASSERT_EQ(enc_loaded.status, 0) << enc_loaded.err;
  EXPECT_EQ(enc_loaded.out, enc.out);
  const auto decode_loaded = [&](std::vector<std::string> args) {
    return run(
        [&](const auto& a, lrft::cli::Io io) { return lrft::cli::decode_main(a, io, &loaded); },
        std::move(args), enc.out);
  };
  const auto dec_loaded = decode_loaded({"--horizon", "4", "--dim", "3"});
  ASSERT_EQ(dec_loaded.status, 0) << dec_loaded.err;
  EXPECT_EQ(dec_loaded.out, dec.out);
  EXPECT_THROW((void)decode_loaded({"--tokenizer", tok(), "--horizon", "4", "--dim", "3"}),
               lrft::cli::UsageError);

  // The printed doubles read back to the library's decode of the same ids, bit for bit.
  std::istringstream ids_lines(enc.out);
  std::istringstream chunk_lines(dec.out);
  lrft::tokenizer::FastTokenizer::Scratch scratch;
  lrft::core::ActionChunk chunk;
  int compared = 0;
  while (std::getline(ids_lines, a) && std::getline(chunk_lines, b)) {
    const auto ids = nlohmann::json::parse(a)["ids"].get<lrft::core::TokenIds>();
    ASSERT_TRUE(loaded.decode_into(ids, {4, 3}, chunk, scratch));
    const auto printed = nlohmann::json::parse(b)["actions"];
    for (int t = 0; t < 4; ++t) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(std::bit_cast<std::uint64_t>(printed[t][k].get<double>()),
                  std::bit_cast<std::uint64_t>(chunk(t, k)))
            << b;
      }
    }
    ++compared;
  }
  EXPECT_EQ(compared, 20);
}

TEST_F(Cli, DecodeReportsInvalidIdsPerLine) {
  const auto r = run(lrft::cli::run_decode, {"--tokenizer", tok(), "--horizon", "4", "--dim", "3"},
                     "{\"ids\": []}\n{\"ids\": [99999]}\n\n{\"ids\": [0]}\n");
  ASSERT_EQ(r.status, 0) << r.err;
  std::istringstream lines(r.out);
  std::string line;
  std::vector<std::string> errors;
  while (std::getline(lines, line)) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_FALSE(j["valid"].get<bool>());
    errors.push_back(j["error"].get<std::string>());
  }
  ASSERT_EQ(errors.size(), 3U);
  EXPECT_EQ(errors[0].rfind("empty_input", 0), 0U) << errors[0];
  EXPECT_EQ(errors[1].rfind("id_out_of_range", 0), 0U) << errors[1];
  EXPECT_EQ(errors[2].rfind("wrong_count", 0), 0U) << errors[2];
  const auto ref =
      run(lrft::cli::run_decode,
          {"--tokenizer", tok(), "--horizon", "4", "--dim", "3", "--mode", "reference"},
          "{\"ids\": [0]}\n");
  ASSERT_EQ(ref.status, 0);
  const auto j = nlohmann::json::parse(ref.out);
  EXPECT_FALSE(j["valid"].get<bool>());
  EXPECT_EQ(j["actions"][3][2], 0.0);
}

TEST_F(Cli, BadLinesAreNamedByNumber) {
  const auto enc =
      run(lrft::cli::run_encode, {"--tokenizer", tok()}, chunks_jsonl(1, 4, 3, 1) + "not json\n");
  EXPECT_EQ(enc.status, 1);
  EXPECT_NE(enc.err.find("line 2"), std::string::npos) << enc.err;
  const auto nan =
      run(lrft::cli::run_encode, {"--tokenizer", tok()}, "{\"actions\": [[null, 0, 0]]}\n");
  EXPECT_EQ(nan.status, 1);
  EXPECT_NE(nan.err.find("line 1"), std::string::npos) << nan.err;
  const auto ids =
      run(lrft::cli::run_decode, {"--tokenizer", tok(), "--horizon", "4", "--dim", "3"},
          "{\"ids\": [1]}\n{\"ids\": [1.5]}\n");
  EXPECT_EQ(ids.status, 1);
  EXPECT_NE(ids.err.find("line 2"), std::string::npos) << ids.err;
  const auto huge =
      run(lrft::cli::run_decode, {"--tokenizer", tok(), "--horizon", "4", "--dim", "3"},
          "{\"ids\": [99999999999]}\n");
  EXPECT_EQ(huge.status, 1);
  const auto no_field =
      run(lrft::cli::run_decode, {"--tokenizer", tok(), "--horizon", "4", "--dim", "3"}, "{}\n");
  EXPECT_EQ(no_field.status, 1);
  // No input at all is not an error.
  EXPECT_EQ(run(lrft::cli::run_encode, {"--tokenizer", tok()}, "").status, 0);
  EXPECT_EQ(
      run(lrft::cli::run_decode, {"--tokenizer", tok(), "--horizon", "4", "--dim", "3"}, "").status,
      0);
}

TEST_F(Cli, UsageErrors) {
  EXPECT_EQ(run(lrft::cli::run_encode, {}).status, 2);
  EXPECT_EQ(run(lrft::cli::run_decode, {"--tokenizer", tok()}).status, 2);
  EXPECT_EQ(
      run(lrft::cli::run_decode, {"--tokenizer", tok(), "--horizon", "0", "--dim", "3"}).status, 2);
  EXPECT_EQ(run(lrft::cli::run_decode,
                {"--tokenizer", tok(), "--horizon", "4", "--dim", "3", "--mode", "lax"})
                .status,
            2);
  EXPECT_EQ(run(lrft::cli::run_encode, {"--tokenizer", (dir_ / "nope").string()}).status, 1);
}

}  // namespace
