#include "cli/grpo_command.hpp"
#include "cli/metrics_command.hpp"
#include "cli/score_command.hpp"

#include "support/chunks.hpp"
#include "support/process.hpp"

#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

namespace lrft::cli {
namespace {

using testing_support::TempDir;
using testing_support::write_file;

struct Run {
  int status;
  std::string out;
  std::string err;
};

template <typename Fn>
Run run(Fn fn, std::vector<std::string> args, const std::string& input = "") {
  std::istringstream in(input);
  std::ostringstream out, err;
  const int status = fn(args, Io{in, out, err});
  return {status, out.str(), err.str()};
}

TEST(GrpoCommand, MatchesTheLibraryByHand) {
  // Two groups of two: rewards {1, 2} and {3, 3}. Group 0: A = -+0.5 / (sqrt(0.5) + 1e-4);
  // group 1 has zero variance: A = 0.
  const std::string batch = R"({"rewards": [1, 2, 3, 3], "group": [0, 0, 1, 1],
    "logp": [[-1.0, -2.0], [-0.5, -0.5], [-1.0, -1.0], [-2.0, -2.0]],
    "mask": [[1, 1], [1, 0], [1, 1], [1, 1]]})";
  TempDir dir;
  write_file(dir / "grpo.json", R"({"kl_coef": 0})");
  const auto r = run(run_grpo, {"--config", (dir / "grpo.json").string()}, batch);
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  const double a = 0.5 / (std::sqrt(0.5) + 1e-4);
  EXPECT_NEAR(j["advantages"][0].get<double>(), -a, 1e-12);
  EXPECT_NEAR(j["advantages"][1].get<double>(), a, 1e-12);
  EXPECT_EQ(j["advantages"][2].get<double>(), 0.0);
  // old_logp defaults to logp: every ratio is 1, per-token loss -A. grpo aggregation:
  // mean over rows of the row mean = (a + (-a) + 0 + 0) / 4 = 0; d loss / d logp = -A / (4 len).
  EXPECT_NEAR(j["loss"].get<double>(), 0.0, 1e-12);
  EXPECT_NEAR(j["grad_logp"][0][0].get<double>(), a / (4 * 2), 1e-12);
  EXPECT_NEAR(j["grad_logp"][1][0].get<double>(), -a / (4 * 1), 1e-12);
  EXPECT_EQ(j["grad_logp"][1][1].get<double>(), 0.0);  // padding
  EXPECT_EQ(j["tokens"].get<int>(), 7);
}

TEST(GrpoCommand, BadInput) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"rewards": [1, 2], "group": [0], "logp": [[0], [0]], "ref_logp": [[0], [0]]})", "group"},
      {R"({"rewards": [1, 2], "group": [0, 0], "logp": [[0], [0]], "ref_logp": [[0], [0]], "mask": [[1], [1, 1]]})",
       "mask[1]"},
      {R"({"rewards": [1, 2], "group": [0, 0], "logp": [[0], [0]]})", "ref_logp"},
      {R"({"rewards": [], "group": [], "logp": []})", "empty"},
      {R"({"rewards": [1, 2], "group": [0, 0], "logp": [[0], ["x"]], "ref_logp": [[0], [0]]})",
       "logp[1][0]"},
      {R"({"rewards": [1, 2], "group": [0, 0], "logp": [[0], [0]], "ref_logp": [[0], [0]], "extra": 1})",
       "extra"},
      {R"({"rewards": [1, 2], "group": [0, 0], "logp": [[0], [0]], "ref_logp": [[0], [0]], "mask": [[1], [2]]})",
       "neither 0 nor 1"},
      {"not json", "malformed"}};
  for (const auto& [input, expected] : cases) {
    const auto r = run(run_grpo, {}, input);
    EXPECT_EQ(r.status, 1) << input;
    EXPECT_NE(r.err.find(expected), std::string::npos) << input << "\n" << r.err;
  }
  TempDir dir;
  write_file(dir / "grpo.json", R"({"loss": "grpo"})");
  const auto r = run(run_grpo, {"--config", (dir / "grpo.json").string()}, "{}");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("unknown key"), std::string::npos) << r.err;
  EXPECT_EQ(run(run_grpo, {"--bogus"}).status, 2);
  EXPECT_EQ(run(run_grpo, {"--help"}).status, 0);
}

TEST(MetricsCommand, HandComputed) {
  TempDir dir;
  write_file(dir / "s.json", R"({"success": [[0.8, null], [0.6, 0.9]]})");
  const auto r = run(run_metrics, {"--success", (dir / "s.json").string()});
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  // Task 0: FWT 0.8, NBT 0.2, AUC 0.7. Task 1: FWT 0.9, NBT 0, AUC 0.9.
  EXPECT_NEAR(j["fwt"].get<double>(), 0.85, 1e-12);
  EXPECT_NEAR(j["nbt"].get<double>(), 0.1, 1e-12);
  EXPECT_NEAR(j["auc"].get<double>(), 0.8, 1e-12);
  EXPECT_EQ(j["tasks"][1]["learned_stage"].get<int>(), 1);
  write_file(dir / "bad.json", R"({"success": [[0.8, "x"]]})");
  const auto bad = run(run_metrics, {"--success", (dir / "bad.json").string()});
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.err.find("success[0][1]"), std::string::npos) << bad.err;
  write_file(dir / "never.json", R"({"success": [[0.8, null]]})");
  const auto never = run(run_metrics, {"--success", (dir / "never.json").string()});
  EXPECT_EQ(never.status, 1);
  EXPECT_NE(never.err.find("never learned"), std::string::npos) << never.err;
  EXPECT_EQ(run(run_metrics, {}).status, 2);
}

// Random smooth 10 x 7 chunks whose last dimension is a gripper (+1 or -1), for a FAST tokenizer
// fitted on them and saved in the Hugging Face layout.
std::vector<core::ActionChunk> smooth_chunks(std::uint64_t seed, int count) {
  core::Rng rng(seed);
  auto chunks = testing_support::smooth_sine_chunks(rng, count);
  for (auto& c : chunks) {
    c.col(6) = (c.col(6).array() > 0.0)
                   .select(core::ActionChunk::Ones(10, 1), -core::ActionChunk::Ones(10, 1));
  }
  return chunks;
}

TEST(ScoreCommand, ScoresAgainstIdsAndActions) {
  const auto chunks = smooth_chunks(11, 200);
  tokenizer::FastFitOptions fit;
  fit.vocab_size = 600;
  const auto tok = tokenizer::FastTokenizer::fit(chunks, fit);
  TempDir dir;
  tok.save(dir / "tok");
  const auto target_ids = *tok.encode(chunks[3]);
  const nlohmann::json same = {
      {"pred", target_ids}, {"target", target_ids}, {"horizon", 10}, {"dim", 7}};
  const nlohmann::json from_actions = {{"pred", target_ids},
                                       {"target_actions", chunk_to_json(chunks[3])}};
  core::TokenIds cut(target_ids.begin(), target_ids.end() - 1);
  const nlohmann::json invalid = {
      {"pred", cut}, {"target", target_ids}, {"horizon", 10}, {"dim", 7}};
  const std::string input = same.dump() + "\n" + from_actions.dump() + "\n" + invalid.dump() + "\n";
  const auto r = run(run_score, {"--tokenizer", (dir / "tok").string()}, input);
  ASSERT_EQ(r.status, 0) << r.err;
  // With the tokenizer passed loaded (as a program running many commands, or the fuzz target,
  // does): the same lines, and no --tokenizer beside it.
  const auto preloaded = [&](std::vector<std::string> args) {
    return run([&](const auto& a, Io io) { return score_main(a, io, &tok); }, std::move(args),
               input);
  };
  const auto loaded = preloaded({});
  ASSERT_EQ(loaded.status, 0) << loaded.err;
  EXPECT_EQ(loaded.out, r.out);
  EXPECT_THROW((void)preloaded({"--tokenizer", (dir / "tok").string()}), UsageError);
  std::istringstream lines(r.out);
  std::string line;
  std::vector<nlohmann::json> out;
  while (std::getline(lines, line)) out.push_back(nlohmann::json::parse(line));
  ASSERT_EQ(out.size(), 3U);
  EXPECT_TRUE(out[0]["valid"].get<bool>());
  EXPECT_DOUBLE_EQ(out[0]["qacr"].get<double>(), 1.0);
  EXPECT_NEAR(out[0]["reward"].get<double>(), 1.1, 1e-12);
  // Against the raw actions the decoded chunk differs by the quantization: CTAR slightly below 1.
  EXPECT_DOUBLE_EQ(out[1]["qacr"].get<double>(), 1.0);
  EXPECT_GT(out[1]["ctar"].get<double>(), 0.9);
  EXPECT_LE(out[1]["ctar"].get<double>(), 1.0);
  EXPECT_FALSE(out[2]["valid"].get<bool>());
  EXPECT_EQ(out[2]["reward"].get<double>(), 0.0);
  EXPECT_TRUE(out[2]["error"].is_string());

  // A config with the NORA map: the same ids are no longer action tokens.
  write_file(dir / "reward.json", R"({"lm_map": {"offset": 151665}})");
  const auto mapped =
      run(run_score,
          {"--tokenizer", (dir / "tok").string(), "--config", (dir / "reward.json").string()},
          same.dump());
  ASSERT_EQ(mapped.status, 0) << mapped.err;
  EXPECT_EQ(nlohmann::json::parse(mapped.out)["error"], "id_out_of_range");

  const auto bad =
      run(run_score, {"--tokenizer", (dir / "tok").string()}, R"({"pred": [1], "target": [1]})");
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.err.find("line 1"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("horizon"), std::string::npos) << bad.err;
  const auto unknown =
      run(run_score, {"--tokenizer", (dir / "tok").string()}, R"({"pred": [1], "tgt": [1]})");
  EXPECT_EQ(unknown.status, 1);
  EXPECT_NE(unknown.err.find("tgt"), std::string::npos) << unknown.err;
  EXPECT_EQ(run(run_score, {"--tokenizer", (dir / "missing").string()}, "").status, 1);
}

}  // namespace
}  // namespace lrft::cli
