// The reference trainer (examples/trainer): its data round-trips through the tokenizer, the
// closed-loop evaluation runs and an oracle solves the tasks, RFT raises the process reward,
// runs are deterministic and resumable, results.json is what the metrics layer reads, and bad
// input gets a clear error without losing what was written.
#include "cli/metrics_command.hpp"
#include "support/process.hpp"
#include "trainer/experiment.hpp"

#include <lrft/metrics/continual.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
using namespace lrft::examples::trainer;
using lrft::core::Index;
using lrft::testing_support::TempDir;

// A tiny but complete protocol: 2 WidowX tasks (base stage = 1 task, then 1 more), pretraining
// on one Google Robot task, d_model 16 and 1 layer, a few steps of everything.
TrainerOptions tiny_options() {
  TrainerOptions o;
  o.suite = "simpler_widowx";
  o.tasks = 2;
  o.cl_base_tasks = 1;
  o.pretrain_tasks = "google_robot_pick_horizontal_coke_can";
  o.pretrain_demos = 2;
  o.demos = 2;
  o.cl_base_demos = 2;
  o.cl_demos = 2;
  o.cl_replay = 1;
  o.episodes = 2;
  o.vocab = 128;
  o.d_model = 16;
  o.layers = 1;
  o.heads = 2;
  o.d_ff = 32;
  o.pretrain_steps = 6;
  o.sft_steps = 4;
  o.rft_steps = 3;
  o.cl_base_sft_steps = 3;
  o.cl_base_rft_steps = 2;
  o.cl_sft_steps = 3;
  o.cl_rft_steps = 2;
  o.batch = 8;
  o.rft_batch = 2;
  o.group = 4;
  o.checkpoint_every = 2;
  o.ablations = "no_fcr";
  return o;
}

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

[[maybe_unused]] nlohmann::json run_tiny(const fs::path& out, long stop_after = -1,
                                         TrainerOptions o = tiny_options()) {
  RunFlags flags;
  flags.out = out.string();
  flags.quiet = true;
  flags.progress = false;
  flags.stop_after_steps = stop_after;
  std::ostringstream log;
  Experiment e(o, flags, log);
  return e.run();
}

// One uninterrupted tiny run shared by the tests below.
class TrainerRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    results_ = new nlohmann::json(run_tiny(dir_->path() / "run"));
  }
  static void TearDownTestSuite() {
    delete results_;
    delete dir_;
  }
  static fs::path run_dir() { return dir_->path() / "run"; }
  static TempDir* dir_;
  static nlohmann::json* results_;
};
TempDir* TrainerRun::dir_ = nullptr;
nlohmann::json* TrainerRun::results_ = nullptr;

TEST(TrainerData, ChunksDecodeBackToTheDemoActionsWithinTheQuantizationError) {
  std::vector<Demo> demos;
  for (const char* name : {"widowx_carrot_on_plate", "libero_spatial_0"}) {
    const auto* task = *lrft::sim::find_task(name);
    for (std::uint64_t i = 0; i < 2; ++i)
      demos.push_back(record_demo(*task, episode_seed(3, name, i, false), 0.05));
  }
  for (const Demo& d : demos) {
    EXPECT_TRUE(d.success) << d.task;
    EXPECT_EQ(d.actions.size(), d.observations.size());
  }
  const auto normalizers = Normalizers::fit(demos);
  std::vector<const Demo*> ptrs;
  for (const Demo& d : demos) ptrs.push_back(&d);
  const Index h = 8;
  const double scale = 5.0;
  const auto chunks = demo_chunks(ptrs, h, 1, normalizers);
  lrft::tokenizer::FastFitOptions fit;
  fit.vocab_size = 200;
  fit.scale = {scale};
  const auto tok = lrft::tokenizer::FastTokenizer::fit(chunks, fit);
  const auto words = lrft::examples::policy::WordVocabulary::build(
      std::vector<std::string>{demos[0].instruction, demos[2].instruction});
  const auto eos = static_cast<lrft::core::TokenId>(tok.vocab_size());
  const auto examples = make_examples(ptrs, h, 1, normalizers, tok, words, eos, 200);
  ASSERT_EQ(examples.size(), chunks.size());
  // Orthonormal DCT: rounding each coefficient moves it by at most 0.5 / scale, so one
  // dimension's trajectory moves by at most sqrt(H) * 0.5 / scale in L2, hence in max norm.
  const double bound = std::sqrt(static_cast<double>(h)) * 0.5 / scale + 1e-9;
  double worst = 0;
  for (const Example& e : examples) {
    ASSERT_EQ(e.target.back(), eos);
    ASSERT_EQ(e.state.size(), kStateDim);
    const lrft::core::TokenIds ids(e.target.begin(), e.target.end() - 1);
    const auto decoded = tok.decode(ids, {h, static_cast<Index>(kActionDim)});
    ASSERT_TRUE(decoded) << decoded.error().message;
    worst = std::max(worst, (decoded->array() - e.chunk.array()).abs().maxCoeff());
  }
  EXPECT_LE(worst, bound);
  EXPECT_GT(worst, 0.0);  // the tokens are lossy, so the test compares against the real chunk
  // The normalized chunk is the demo's raw actions where they are not clipped.
  const auto& q = normalizers.action(demos[0].robot);
  Eigen::MatrixXd raw(h, static_cast<Index>(kActionDim));
  ASSERT_TRUE(q.unnormalize<double>(examples[0].chunk, raw));
  for (Index t = 0; t < h; ++t) {
    for (Index d = 0; d < static_cast<Index>(kActionDim); ++d) {
      if (std::abs(examples[0].chunk(t, d)) < 0.999) {
        EXPECT_NEAR(raw(t, d),
                    demos[0].actions[static_cast<std::size_t>(t)][static_cast<std::size_t>(d)],
                    1e-9);
      }
    }
  }
}

TEST(TrainerData, DemoFileRoundTripsAndRejectsCorruption) {
  TempDir dir;
  const auto* task = *lrft::sim::find_task("widowx_stack_cube");
  std::vector<Demo> demos = {record_demo(*task, 2, 0.1), record_demo(*task, 4, 0.1)};
  const auto path = dir.path() / "demos.bin";
  save_demos(path, demos);
  const auto back = load_demos(path);
  ASSERT_EQ(back.size(), 2U);
  EXPECT_EQ(back[1].seed, 4U);
  EXPECT_EQ(back[1].actions, demos[1].actions);
  EXPECT_EQ(back[0].observations, demos[0].observations);
  std::string bytes = read(path);
  bytes[bytes.size() - 3] ^= 0x40;
  std::ofstream(path, std::ios::binary) << bytes;
  try {
    (void)load_demos(path);
    FAIL() << "a corrupted file loaded";
  } catch (const lrft::core::FileError& e) {
    EXPECT_NE(std::string(e.what()).find("demos.bin"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("checksum"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)load_demos(dir.path() / "missing.bin"), lrft::core::FileError);
}

// save_demos writes format_demos' bytes and load_demos parses the file's bytes: in memory, the
// same episodes, and errors name the file given.
TEST(TrainerData, DemoBytesAreTheFile) {
  TempDir dir;
  const auto* task = *lrft::sim::find_task("widowx_stack_cube");
  const std::vector<Demo> demos = {record_demo(*task, 6, 0.1)};
  const auto path = dir.path() / "demos.bin";
  save_demos(path, demos);
  const std::string bytes = format_demos(demos);
  EXPECT_EQ(bytes, read(path));
  const auto parsed = parse_demos(bytes, "in-memory.bin");
  ASSERT_EQ(parsed.size(), 1U);
  EXPECT_EQ(parsed[0].instruction, demos[0].instruction);
  EXPECT_EQ(parsed[0].observations, demos[0].observations);
  EXPECT_EQ(parsed[0].actions, demos[0].actions);
  try {
    (void)parse_demos(std::string_view(bytes).substr(0, bytes.size() - 8), "in-memory.bin");
    FAIL() << "truncated demonstrations parsed";
  } catch (const lrft::core::FileError& e) {
    EXPECT_EQ(e.file(), "in-memory.bin");
    EXPECT_NE(std::string(e.what()).find("checksum"), std::string::npos) << e.what();
  }
}

// A checksummed header whose step count overflows the byte count (found by fuzz/demos_fuzzer).
TEST(TrainerData, DemoFileWithAHugeStepCountIsTruncatedNotAnAllocation) {
  TempDir dir;
  const std::string body = R"([{"task":"t","robot":"r","instruction":"i","seed":1,"success":true,)"
                           R"("steps":2305843009213693952}])"
                           "\n";
  const auto path = dir.path() / "demos.bin";
  std::ofstream(path, std::ios::binary)
      << "lrft-demos 1\nfnv1a64 " << lrft::examples::policy::fingerprint(body) << "\n"
      << body;
  try {
    (void)load_demos(path);
    FAIL() << "a file with 2^61 steps and no payload loaded";
  } catch (const lrft::core::FileError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated payload"), std::string::npos) << e.what();
  }
}

TEST(TrainerEvaluate, OracleSolvesTheTasksAndAnEmptyPolicyNever) {
  std::vector<const lrft::sim::TaskSpec*> tasks = {
      *lrft::sim::find_task("widowx_carrot_on_plate"),
      *lrft::sim::find_task("google_robot_open_top_drawer")};
  std::vector<Demo> demos;
  for (const auto* t : tasks) {
    for (std::uint64_t i = 0; i < 3; ++i)
      demos.push_back(record_demo(*t, episode_seed(0, t->name, i, false), 0.1));
  }
  const auto normalizers = Normalizers::fit(demos);
  std::vector<const Demo*> ptrs;
  for (const Demo& d : demos) ptrs.push_back(&d);
  lrft::tokenizer::FastFitOptions fit;
  fit.vocab_size = 256;
  fit.scale = {10.0};
  const auto tok = lrft::tokenizer::FastTokenizer::fit(demo_chunks(ptrs, 10, 1, normalizers), fit);
  const auto words = lrft::examples::policy::WordVocabulary::build(
      std::vector<std::string>{"put carrot on plate"});
  EvalOptions eo;
  eo.episodes = 5;
  const auto eos = static_cast<lrft::core::TokenId>(tok.vocab_size());
  const auto oracle =
      evaluate(tasks, oracle_source(normalizers, tok, 10), normalizers, tok, words, eos, eo);
  ASSERT_EQ(oracle.size(), 2U);
  for (const auto& r : oracle) {
    EXPECT_EQ(r.episodes, 5);
    EXPECT_GE(r.rate(), 0.8) << r.task;
    EXPECT_GT(r.chunks, 0);
  }
  const ChunkSource nothing = [](std::span<const EpisodeView> views,
                                 std::vector<lrft::core::TokenIds>& out) {
    out.assign(views.size(), {});
  };
  const auto idle = evaluate(tasks, nothing, normalizers, tok, words, eos, eo);
  for (const auto& r : idle) {
    EXPECT_EQ(r.successes, 0) << r.task;
    EXPECT_EQ(r.invalid_chunks, r.chunks);
    EXPECT_DOUBLE_EQ(r.mean_steps, static_cast<double>((*lrft::sim::find_task(r.task))->max_steps));
  }
  eo.execute = 11;
  EXPECT_THROW((void)evaluate(tasks, nothing, normalizers, tok, words, eos, eo),
               lrft::core::InvalidArgument);
}

TEST(TrainerStages, RftRaisesTheMeanProcessReward) {
  const auto* task = *lrft::sim::find_task("widowx_carrot_on_plate");
  std::vector<Demo> demos = {record_demo(*task, 0, 0.0)};
  const auto normalizers = Normalizers::fit(demos);
  std::vector<const Demo*> ptrs = {&demos[0]};
  lrft::tokenizer::FastFitOptions fit;
  fit.vocab_size = 64;
  fit.scale = {3.0};
  const auto tok = lrft::tokenizer::FastTokenizer::fit(demo_chunks(ptrs, 4, 1, normalizers), fit);
  const auto words =
      lrft::examples::policy::WordVocabulary::build(std::vector<std::string>{demos[0].instruction});
  lrft::examples::policy::PolicyConfig c;
  c.action_vocab = static_cast<Index>(tok.vocab_size());
  c.word_vocab = words.size();
  c.state_dim = static_cast<Index>(kStateDim);
  c.max_words = 4;
  c.context = 5 + 40;
  c.d_model = 16;
  c.layers = 1;
  c.heads = 2;
  c.d_ff = 32;
  auto examples = make_examples(ptrs, 4, 1, normalizers, tok, words,
                                static_cast<lrft::core::TokenId>(c.eos_id()), 40);
  examples.resize(2);
  // From a random policy almost no completion is a valid chunk (reward 0, no signal), so a short
  // SFT first makes some valid; then RFT (no KL) must raise the mean process reward.
  lrft::examples::policy::TransformerPolicy<float> model(c, 7);
  StageControl control;
  std::vector<double> losses;
  SftOptions so;
  so.steps = 150;
  so.batch = 8;
  so.lr = 3e-3;
  so.warmup = 0;
  run_sft(model, examples, so, 5, control, losses);
  ASSERT_LT(losses.back(), losses.front());
  const auto reference = model;
  RftOptions o;
  o.steps = 60;
  o.batch = 2;
  o.group = 8;
  o.lr = 2e-3;
  o.kl = 0.0;
  std::vector<RftLogRow> log;
  run_rft(model, reference, examples, tok, o, 11, control, log);
  ASSERT_EQ(log.size(), 60U);
  double first = 0, last = 0;
  for (int i = 0; i < 10; ++i) {
    first += log[static_cast<std::size_t>(i)].total / 10;
    last += log[log.size() - 1 - static_cast<std::size_t>(i)].total / 10;
  }
  EXPECT_GT(last, first + 0.1) << "first " << first << " last " << last;
  EXPECT_NE(model.parameters(), reference.parameters());
}

TEST_F(TrainerRun, ResultsHoldEveryMethodAndTheMetricsLayerReadsThem) {
  const auto& r = *results_;
  for (const char* m : {"pretrained", "sft", "rft", "rft_no_fcr"}) {
    ASSERT_TRUE(r["methods"].contains(m)) << m;
    const auto& entry = r["methods"][m];
    const auto s =
        lrft::cli::success_matrix_from_json({{"success", entry["success"]}}, "results.json");
    ASSERT_EQ(s.size(), 2U);
    EXPECT_FALSE(s[0][1].has_value());
    ASSERT_TRUE(s[1][1].has_value());
    const auto metrics = lrft::metrics::continual_metrics(s);
    EXPECT_DOUBLE_EQ(metrics.fwt, entry["fwt"].get<double>());
    EXPECT_DOUBLE_EQ(metrics.nbt, entry["nbt"].get<double>());
    EXPECT_DOUBLE_EQ(metrics.auc, entry["auc"].get<double>());
    // The per-method file is what `lrft metrics --success` reads.
    const auto file =
        lrft::core::read_json_file(run_dir() / (std::string("success_") + m + ".json"));
    EXPECT_EQ(lrft::cli::success_matrix_from_json(file, "f"), s);
  }
  ASSERT_EQ(r["multitask"]["success"]["sft"].size(), 2U);
  EXPECT_EQ(r["multitask"]["reward_curve"]["rft"].size(), 3U);
  EXPECT_EQ(r["continual"]["reward_curve"]["rft"].size(), 4U);  // 2 stages x 2 steps
  for (const char* f : {"multitask_success.csv", "multitask_success.svg", "rewards_mt_rft.csv",
                        "rewards_cl_rft.svg", "success_sft.csv", "success_rft.svg"}) {
    EXPECT_TRUE(fs::exists(run_dir() / f)) << f;
  }
  const std::string csv = read(run_dir() / "rewards_mt_rft.csv");
  EXPECT_EQ(
      csv.rfind(
          "step,total,qacr,ctar,fcr,validity,kl,clip_fraction,reward_std,zero_variance_groups,"
          "validity_explained,wrong_count,out_of_alphabet,invalid_utf8,other_errors,count_exact,"
          "count_off_1,count_off_2,count_off_3_plus,count_distance\n",
          0),
      0U);
  // Each logged step's format figures partition its completions.
  for (const auto& row : r["multitask"]["reward_curve"]["rft"]) {
    const double failed = row["wrong_count"].get<double>() + row["out_of_alphabet"].get<double>() +
                          row["invalid_utf8"].get<double>() + row["other_errors"].get<double>();
    EXPECT_NEAR(row["validity"].get<double>() + failed, 1.0, 1e-12);
    const double counts = row["count_exact"].get<double>() + row["count_off_1"].get<double>() +
                          row["count_off_2"].get<double>() + row["count_off_3_plus"].get<double>();
    EXPECT_NEAR(counts, 1.0, 1e-12);
    EXPECT_GE(row["validity_explained"].get<double>(), 0.0);
    EXPECT_LE(row["validity_explained"].get<double>(), 1.0);
  }
}

TEST(Trainer, ForgettingTrainsEachSettingFromOneBaseAndEvaluatesEveryTask) {
  TempDir dir;
  TrainerOptions o = tiny_options();
  o.ablations = "";
  o.experiments = "continual,forgetting";
  o.forget_sft_steps = "2,3";
  o.forget_rft_lrs = "1e-4";
  o.forget_rft_steps = 2;
  const auto r = run_tiny(dir.path() / "run", -1, o);
  const auto& fg = r["forgetting"];
  ASSERT_EQ(fg["runs"].size(), 3U);
  const double base = fg["base"]["base_tasks"].get<double>();
  for (const auto& run : fg["runs"]) {
    EXPECT_DOUBLE_EQ(run["base_drop"].get<double>(), base - run["base_tasks"].get<double>());
    EXPECT_EQ(run["success"].size(), 2U);  // every task of the suite
  }
  EXPECT_EQ(fg["runs"][2]["unit"], "fg_rft_1e-4");
  // The base is the continual experiment's stage-0 SFT model: on the base task, the same record.
  const auto fg_base = nlohmann::json::parse(read(dir.path() / "run" / "units" / "fg_base.json"));
  const auto cl_base = nlohmann::json::parse(read(dir.path() / "run" / "units" / "cl_sft_0.json"));
  EXPECT_EQ(fg_base["eval"][0], cl_base["eval"][0]);
  EXPECT_TRUE(fs::exists(dir.path() / "run" / "forgetting.svg"));
  EXPECT_TRUE(fs::exists(dir.path() / "run" / "forgetting.csv"));
  // Alone, it records the demonstrations it needs, and the diagnosis alone too.
  o.experiments = "forgetting";
  EXPECT_EQ(run_tiny(dir.path() / "alone", -1, o)["forgetting"], fg);
  o.experiments = "diagnosis";
  EXPECT_TRUE(run_tiny(dir.path() / "diagnosis", -1, o)["diagnosis"].contains("pretrained"));
  RunFlags flags;
  auto parse = [&](std::vector<std::string> args) { return parse_options(args, flags); };
  EXPECT_THROW(parse({"--forget-sft-steps", "10,x"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--forget-rft-lrs", "-1e-5"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--forget-rft-lrs", ""}), lrft::cli::UsageError);
}

TEST(Trainer, ConstrainedSamplingGivesOnlyStrictlyValidChunksToEveryMethod) {
  TempDir dir;
  TrainerOptions o = tiny_options();
  o.ablations = "";
  o.experiments = "multitask";
  o.constrained = true;
  const auto r = run_tiny(dir.path() / "run", -1, o);
  for (const auto& row : r["multitask"]["reward_curve"]["rft"])
    EXPECT_EQ(row["validity"].get<double>(), 1.0);
  for (const char* unit : {"eval_pretrained", "mt_sft", "mt_rft"}) {
    const auto record =
        nlohmann::json::parse(read(dir.path() / "run" / "units" / (std::string(unit) + ".json")));
    for (const auto& task : record["eval"]) {
      EXPECT_GT(task["chunks"].get<int>(), 0) << unit;
      EXPECT_EQ(task["strict_invalid_chunks"].get<int>(), 0) << unit;
    }
  }
  RunFlags flags;
  EXPECT_TRUE(parse_options(std::vector<std::string>{"--constrained"}, flags).constrained);
}

TEST(Trainer, DiagnosisScoresOneBatchUnderBothDecodesAndTrainsNothing) {
  TempDir dir;
  TrainerOptions o = tiny_options();
  o.ablations = "";
  o.experiments = "multitask,diagnosis";
  o.reward_decode = "pad_or_truncate";
  o.kl_reference = "start";
  const auto r = run_tiny(dir.path() / "run", -1, o);
  for (const char* model : {"pretrained", "sft"}) {
    const auto& strict = r["diagnosis"][model]["strict"];
    const auto& relaxed = r["diagnosis"][model]["pad_or_truncate"];
    // The same completions scored twice: the same validity and counts; the relaxed reading
    // scores CTAR at least where the strict one does.
    EXPECT_EQ(strict["validity"], relaxed["validity"]) << model;
    EXPECT_EQ(strict["count_distance"], relaxed["count_distance"]) << model;
    EXPECT_GE(relaxed["ctar"].get<double>(), strict["ctar"].get<double>()) << model;
    EXPECT_EQ(strict["kl"].get<double>(), 0.0) << model;  // sampled from the model itself
  }
  // The diagnosed models are those the other units used: the pretrained one is unchanged.
  EXPECT_EQ(r["options"]["reward_decode"], "pad_or_truncate");
  EXPECT_TRUE(fs::exists(dir.path() / "run" / "units" / "diag_sft_strict.json"));
}

TEST(Trainer, SftThenRftStartsFromTheSftModelOfEachStage) {
  // With no RFT step, "sft_rft" must be exactly "sft": the RFT half starts from the SFT model
  // of its experiment or stage, and each stage's SFT half draws what plain SFT draws.
  TempDir dir;
  TrainerOptions o = tiny_options();
  o.ablations = "";
  o.sft_then_rft = true;
  o.rft_steps = 0;
  o.cl_base_rft_steps = 0;
  o.cl_rft_steps = 0;
  const auto r = run_tiny(dir.path() / "run", -1, o);
  ASSERT_TRUE(r["methods"].contains("sft_rft"));
  EXPECT_EQ(r["methods"]["sft_rft"], r["methods"]["sft"]);
  EXPECT_EQ(r["multitask"]["success"]["sft_rft"], r["multitask"]["success"]["sft"]);
  EXPECT_TRUE(fs::exists(dir.path() / "run" / "checkpoints" / "cl_sft_rft_1_sft.ckpt"));
  EXPECT_FALSE(fs::exists(dir.path() / "run" / "checkpoints" /
                          "cl_sft_rft_0_sft.ckpt"));  // stage 0 is cl_sft_0
  RunFlags flags;
  const std::vector<std::string> args = {"--sft-then-rft"};
  EXPECT_TRUE(parse_options(args, flags).sft_then_rft);
  EXPECT_FALSE(parse_options(std::vector<std::string>{}, flags).sft_then_rft);
}

TEST_F(TrainerRun, TheSameCommandTwiceGivesByteIdenticalResults) {
  TempDir other;
  (void)run_tiny(other.path() / "run");
  EXPECT_EQ(read(other.path() / "run" / "results.json"), read(run_dir() / "results.json"));
}

TEST_F(TrainerRun, AStoppedRunResumesToTheSameResults) {
  TempDir other;
  const auto out = other.path() / "run";
  // Stop every 7 optimizer steps (inside multi-task SFT, the ablation's RFT, a continual SFT
  // stage and a continual RFT stage: each stop is mid-stage), until the run completes.
  int stops = 0;
  for (;;) {
    try {
      (void)run_tiny(out, 7);
      break;
    } catch (const StopRequested&) {
      ++stops;
      ASSERT_LT(stops, 40);
    }
  }
  EXPECT_GE(stops, 4);
  EXPECT_EQ(read(out / "results.json"), read(run_dir() / "results.json"));
}

TEST_F(TrainerRun, ARestartWithOtherOptionsIsRefusedAndLosesNothing) {
  TempDir other;
  fs::copy(run_dir(), other.path() / "run", fs::copy_options::recursive);
  const std::string before = read(other.path() / "run" / "results.json");
  auto o = tiny_options();
  o.sft_steps = 5;
  try {
    (void)run_tiny(other.path() / "run", -1, o);
    FAIL() << "a different option was accepted";
  } catch (const lrft::core::FileError& e) {
    EXPECT_NE(std::string(e.what()).find("sft_steps"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("options.json"), std::string::npos) << e.what();
  }
  EXPECT_EQ(read(other.path() / "run" / "results.json"), before);
  // The same options finish at once from the stored units, with the same results.
  (void)run_tiny(other.path() / "run");
  EXPECT_EQ(read(other.path() / "run" / "results.json"), before);
}

TEST_F(TrainerRun, CorruptedOrMismatchedFilesAreNamed) {
  auto expect_error = [&](const std::string& mutate, auto&& change, const std::string& needle) {
    TempDir other;
    const auto out = other.path() / "run";
    fs::copy(run_dir(), out, fs::copy_options::recursive);
    fs::remove(out / "units" / "mt_sft.json");  // force the stage to load its checkpoint again
    fs::remove(out / "units" / "cl_sft_1.json");
    change(out);
    const std::string kept = read(out / "units" / "eval_pretrained.json");
    try {
      (void)run_tiny(out);
      ADD_FAILURE() << mutate << ": no error";
    } catch (const lrft::core::FileError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
          << mutate << ": " << e.what();
    }
    EXPECT_EQ(read(out / "units" / "eval_pretrained.json"), kept) << mutate;
  };
  expect_error(
      "corrupted checkpoint",
      [](const fs::path& out) {
        std::string bytes = read(out / "checkpoints" / "mt_sft.ckpt");
        bytes[bytes.size() / 2] ^= 0x10;
        std::ofstream(out / "checkpoints" / "mt_sft.ckpt", std::ios::binary) << bytes;
      },
      "mt_sft.ckpt");
  expect_error(
      "truncated demonstrations",
      [](const fs::path& out) {
        std::string bytes = read(out / "demos.bin");
        std::ofstream(out / "demos.bin", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
      },
      "demos.bin");
  expect_error(
      "a foreign tokenizer",
      [](const fs::path& out) {
        // Another tokenizer in the run directory: the checkpoints were trained with the old one.
        auto json = lrft::core::read_json_file(out / "tokenizer" / "tokenizer.json");
        json["added_tokens"] = nlohmann::json::array();
        lrft::core::write_json_file(out / "tokenizer" / "tokenizer.json", json, 1);
      },
      "tokenizer_fingerprint");
}

TEST(TrainerInput, UnknownSuitesTasksAndBadFlagsAreNamed) {
  TempDir dir;
  auto o = tiny_options();
  o.suite = "libero_spatail";
  try {
    (void)run_tiny(dir.path() / "a", -1, o);
    FAIL();
  } catch (const lrft::core::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("libero_spatail"), std::string::npos) << e.what();
  }
  o = tiny_options();
  o.pretrain_tasks = "widowx_carrot_on_plate,no_such_task";
  try {
    (void)run_tiny(dir.path() / "b", -1, o);
    FAIL();
  } catch (const lrft::core::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("no_such_task"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(dir.path() / "b" / "options.json"));
  RunFlags flags;
  auto parse = [&](std::vector<std::string> args) { return parse_options(args, flags); };
  EXPECT_THROW(parse({"--sft-steps", "ten"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--ablation", "no_kl"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--execute", "11"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--protocol", "huge"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--no-such-flag", "1"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--decode", "loose"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--reward-decode", "relaxed"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--kl-reference", "sft"}), lrft::cli::UsageError);
  EXPECT_THROW(parse({"--experiments", "diagnose"}), lrft::cli::UsageError);
  const auto relaxed = parse({"--reward-decode", "pad_or_truncate", "--kl-reference", "start"});
  EXPECT_EQ(relaxed.reward_decode, "pad_or_truncate");
  EXPECT_EQ(relaxed.kl_reference, "start");
  EXPECT_EQ(parse({}).reward_decode, "strict");
  const auto full = parse({"--protocol", "full", "--episodes", "7"});
  EXPECT_EQ(full.demos, 50);
  EXPECT_EQ(full.cl_base_demos, 50);
  EXPECT_EQ(full.episodes, 7);
}

}  // namespace
