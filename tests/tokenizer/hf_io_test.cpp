#include <lrft/tokenizer/fast.hpp>

#include "support/chunks.hpp"
#include "support/process.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace {

using lrft::core::FileError;
using lrft::testing_support::FillOrder;
using lrft::testing_support::read_file;
using lrft::testing_support::TempDir;
using lrft::testing_support::uniform_chunks;
using lrft::testing_support::write_file;
using namespace lrft::tokenizer;

const FastTokenizer& fitted() {
  static const FastTokenizer tok = FastTokenizer::fit(
      uniform_chunks(200, 5, 3, 5, FillOrder::by_column), FastFitOptions{.vocab_size = 512});
  return tok;
}

// Expects `f` to throw FileError whose file ends with `file` and whose field is `field`.
template <typename F>
void expect_file_error(F&& f, const std::string& file, const std::string& field) {
  try {
    f();
    ADD_FAILURE() << "no FileError for " << file << " " << field;
  } catch (const FileError& e) {
    EXPECT_NE(e.file().find(file), std::string::npos) << e.what();
    EXPECT_EQ(e.field(), field) << e.what();
  }
}

TEST(HfIo, SaveWritesTheHuggingFaceLayout) {
  TempDir dir;
  fitted().save(dir.path());
  for (const char* name : {"tokenizer.json", "processor_config.json", "tokenizer_config.json",
                           "special_tokens_map.json"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / name)) << name;
  }
  const auto processor = nlohmann::json::parse(read_file(dir / "processor_config.json"));
  EXPECT_EQ(processor["processor_class"], "UniversalActionProcessor");
  // No claim of code the directory does not hold (processing_action_tokenizer.py).
  EXPECT_FALSE(processor.contains("auto_map"));
  EXPECT_EQ(processor["scale"], 10.0);
  EXPECT_TRUE(processor["scale"].is_number());
  EXPECT_EQ(processor["min_token"], fitted().min_token());
  EXPECT_EQ(processor["vocab_size"], 512);
  EXPECT_EQ(processor["time_horizon"], 5);
  EXPECT_EQ(processor["action_dim"], 3);
  EXPECT_FALSE(processor.contains("max_token"));
  const auto config = nlohmann::json::parse(read_file(dir / "tokenizer_config.json"));
  EXPECT_EQ(config["tokenizer_class"], "PreTrainedTokenizerFast");
  EXPECT_EQ(config["clean_up_tokenization_spaces"], false);
  EXPECT_EQ(nlohmann::json::parse(read_file(dir / "special_tokens_map.json")),
            nlohmann::json::object());
}

TEST(HfIo, LoadGivesTheSameTokenizer) {
  TempDir dir;
  fitted().save(dir.path());
  const auto loaded = FastTokenizer::load(dir.path());
  EXPECT_EQ(loaded.min_token(), fitted().min_token());
  EXPECT_EQ(loaded.max_token(), fitted().max_token());
  EXPECT_EQ(loaded.scale(), fitted().scale());
  EXPECT_EQ(loaded.vocab_size(), fitted().vocab_size());
  EXPECT_EQ(loaded.shape(), fitted().shape());
  for (const auto& c : uniform_chunks(50, 5, 3, 5, FillOrder::by_column))
    EXPECT_EQ(*loaded.encode(c), *fitted().encode(c));
}

TEST(HfIo, PerDimensionScaleIsAList) {
  TempDir dir;
  const auto tok = FastTokenizer::fit(uniform_chunks(100, 5, 3, 5, FillOrder::by_column),
                                      FastFitOptions{.vocab_size = 2048, .scale = {10, 20, 5}});
  tok.save(dir.path());
  const auto processor = nlohmann::json::parse(read_file(dir / "processor_config.json"));
  EXPECT_EQ(processor["scale"], nlohmann::json::parse("[10.0, 20.0, 5.0]"));
  EXPECT_EQ(FastTokenizer::load(dir.path()).scale(), (std::vector<double>{10, 20, 5}));
}

TEST(HfIo, ReadsAFastPlusStyleConfig) {
  TempDir dir;
  fitted().save(dir.path());
  // FAST+'s processor_config.json: null shape, integer scale; no tokenizer_config.json needed.
  write_file(
      dir / "processor_config.json",
      R"({"action_dim": null, "auto_map": {"AutoProcessor": "processing_action_tokenizer.UniversalActionProcessor"},
                 "min_token": -354, "processor_class": "UniversalActionProcessor", "scale": 10,
                 "time_horizon": null, "vocab_size": 2048})");
  std::filesystem::remove(dir / "tokenizer_config.json");
  std::filesystem::remove(dir / "special_tokens_map.json");
  const auto tok = FastTokenizer::load(dir.path());
  EXPECT_EQ(tok.min_token(), -354);
  EXPECT_EQ(tok.scale(), std::vector<double>{10.0});
  EXPECT_EQ(tok.shape(), (lrft::core::ChunkShape{0, 0}));
  ASSERT_TRUE(tok.max_token());
  // The bound is derived from the vocabulary's single-character run chr(0) .. chr(m).
  EXPECT_EQ(*tok.max_token() - tok.min_token(), *fitted().max_token() - fitted().min_token());
}

TEST(HfIo, MalformedProcessorConfigNamesTheField) {
  TempDir dir;
  fitted().save(dir.path());
  const auto with = [&](const std::string& text) {
    write_file(dir / "processor_config.json", text);
    return [&] { (void)FastTokenizer::load(dir.path()); };
  };
  expect_file_error(with(R"({"scale": "ten", "min_token": 0})"), "processor_config.json", "scale");
  expect_file_error(with(R"({"scale": 0, "min_token": 0})"), "processor_config.json", "scale");
  expect_file_error(with(R"({"scale": [], "min_token": 0})"), "processor_config.json", "scale");
  expect_file_error(with(R"({"scale": [1, "x"], "min_token": 0})"), "processor_config.json",
                    "scale[1]");
  expect_file_error(with(R"({"min_token": 0})"), "processor_config.json", "scale");
  expect_file_error(with(R"({"scale": 10, "min_token": 1.5})"), "processor_config.json",
                    "min_token");
  expect_file_error(with(R"({"scale": 10, "min_token": 0, "vocab_size": -3})"),
                    "processor_config.json", "vocab_size");
  expect_file_error(with(R"({"scale": 10, "time_horizon": 0})"), "processor_config.json",
                    "time_horizon");
  expect_file_error(with(R"({"scale": 10, "action_dim": "7"})"), "processor_config.json",
                    "action_dim");
  expect_file_error(with(R"({"scale": 10, "processor_class": "Other"})"), "processor_config.json",
                    "processor_class");
  expect_file_error(with(R"({"scale": [1, 2], "action_dim": 3})"), "processor_config.json",
                    "scale");
  expect_file_error(with(R"({"scale": 10, "min_token": 0, "max_token": -1})"),
                    "processor_config.json", "max_token");
  expect_file_error(with(R"([1, 2])"), "processor_config.json", "");
  expect_file_error(with(R"({"scale": 10, "min_tok)"), "processor_config.json", "");
  expect_file_error(with(""), "processor_config.json", "");
  std::filesystem::remove(dir / "processor_config.json");
  expect_file_error([&] { (void)FastTokenizer::load(dir.path()); }, "processor_config.json", "");
}

// read_hf_directory reads the files' texts and parses them with parse_hf_directory; in memory,
// the same tokenizer, and a missing required text is a FileError naming that file.
TEST(HfIo, DirectoryParsesFromTheFilesTexts) {
  TempDir dir;
  fitted().save(dir.path());
  const std::string processor = read_file(dir / "processor_config.json");
  const std::string tokenizer = read_file(dir / "tokenizer.json");
  const std::string config = read_file(dir / "tokenizer_config.json");
  const std::filesystem::path where = "in-memory";
  const auto tok = FastTokenizer::from_hf_directory(
      parse_hf_directory({processor, tokenizer, config, std::nullopt}, where), where);
  const auto loaded = FastTokenizer::load(dir.path());
  EXPECT_EQ(tok.min_token(), loaded.min_token());
  EXPECT_EQ(tok.scale(), loaded.scale());
  EXPECT_EQ(tok.vocab_size(), loaded.vocab_size());
  for (const auto& chunk : uniform_chunks(20, 5, 3, 4, FillOrder::by_row)) {
    const auto ids = tok.encode(chunk);
    const auto expected = loaded.encode(chunk);
    ASSERT_TRUE(ids && expected);
    EXPECT_EQ(*ids, *expected);
  }
  expect_file_error(
      [&] {
        (void)parse_hf_directory({processor, std::nullopt, {}, {}}, where);
      },
      (where / "tokenizer.json").string(), "");
  expect_file_error(
      [&] {
        (void)parse_hf_directory({std::nullopt, tokenizer, {}, {}}, where);
      },
      (where / "processor_config.json").string(), "");
  expect_file_error(
      [&] {
        (void)parse_hf_directory({processor, tokenizer, "[]", {}}, where);
      },
      (where / "tokenizer_config.json").string(), "");
}

TEST(HfIo, MalformedTokenizerFilesAreFileErrors) {
  TempDir dir;
  fitted().save(dir.path());
  const std::string good = read_file(dir / "tokenizer.json");
  write_file(dir / "tokenizer.json", good.substr(0, good.size() / 2));
  EXPECT_THROW((void)FastTokenizer::load(dir.path()), FileError);
  auto doc = nlohmann::json::parse(good);
  doc["model"]["merges"].push_back("notinvocab alsonot");  // merges that disagree with the vocab
  write_file(dir / "tokenizer.json", doc.dump());
  EXPECT_THROW((void)FastTokenizer::load(dir.path()), FileError);
  doc = nlohmann::json::parse(good);
  doc["model"].erase("vocab");
  write_file(dir / "tokenizer.json", doc.dump());
  EXPECT_THROW((void)FastTokenizer::load(dir.path()), FileError);
  std::filesystem::remove(dir / "tokenizer.json");
  expect_file_error([&] { (void)FastTokenizer::load(dir.path()); }, "tokenizer.json", "");
  write_file(dir / "tokenizer.json", good);
  write_file(dir / "tokenizer_config.json", R"({"clean_up_tokenization_spaces": "yes"})");
  expect_file_error([&] { (void)FastTokenizer::load(dir.path()); }, "tokenizer_config.json",
                    "clean_up_tokenization_spaces");
  write_file(dir / "tokenizer_config.json", "{}");
  write_file(dir / "special_tokens_map.json", "[]");
  expect_file_error([&] { (void)FastTokenizer::load(dir.path()); }, "special_tokens_map.json", "");
  expect_file_error([&] { (void)FastTokenizer::load(dir / "missing"); }, "missing", "");
}

}  // namespace
