#include "lrft/core/json_io.hpp"

#include "support/process.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace lrft::core {
namespace {

using testing_support::TempDir;

FileError catch_file_error(const std::function<void()>& body) {
  try {
    body();
  } catch (const FileError& e) {
    return e;
  }
  ADD_FAILURE() << "no FileError thrown";
  return FileError("", "", "");
}

TEST(JsonObjectReader, ReadsTypedFieldsWithDefaults) {
  const auto j = nlohmann::json::parse(R"({"a": 1, "b": 2.5, "c": "x", "d": [1, 2], "e": true})");
  JsonObjectReader r(j, "config.json");
  EXPECT_EQ(r.required<int>("a"), 1);
  EXPECT_DOUBLE_EQ(r.required<double>("b"), 2.5);
  EXPECT_EQ(r.required<std::string>("c"), "x");
  EXPECT_EQ(r.required<std::vector<int>>("d"), (std::vector<int>{1, 2}));
  EXPECT_TRUE(r.get("e", false));
  EXPECT_EQ(r.get("missing", 7), 7);
  EXPECT_FALSE(r.maybe<int>("missing"));
  EXPECT_NO_THROW(r.reject_unknown());
}

TEST(JsonObjectReader, ErrorsNameFileAndField) {
  const auto j =
      nlohmann::json::parse(R"({"a": "one", "b": 1.5, "n": {"x": [1, "y"]}, "big": 1e20})");
  JsonObjectReader r(j, "config.json");
  auto e = catch_file_error([&] { (void)r.required<int>("a"); });
  EXPECT_EQ(e.file(), "config.json");
  EXPECT_EQ(e.field(), "a");
  EXPECT_NE(std::string(e.what()).find("expected an integer"), std::string::npos) << e.what();
  EXPECT_EQ(catch_file_error([&] { (void)r.required<int>("b"); }).field(), "b");
  EXPECT_EQ(catch_file_error([&] { (void)r.required<int>("zzz"); }).field(), "zzz");
  EXPECT_EQ(catch_file_error([&] { (void)r.required<int>("big"); }).field(), "big");
  JsonObjectReader nested(j.at("n"), "config.json", "n");
  EXPECT_EQ(catch_file_error([&] { (void)nested.required<std::vector<int>>("x"); }).field(),
            "n.x[1]");
}

TEST(JsonObjectReader, IntegralFloatsAreIntegers) {
  const auto j = nlohmann::json::parse(R"({"a": 3.0, "b": -300})");
  JsonObjectReader r(j, "f");
  EXPECT_EQ(r.required<int>("a"), 3);
  EXPECT_THROW((void)r.required<std::uint8_t>("b"), FileError);
}

TEST(JsonObjectReader, UnsignedFieldsTakeTheirWholeRange) {
  const auto j = nlohmann::json::parse(R"({"seed": 18446744073709551615, "small": 4294967296})");
  JsonObjectReader r(j, "f");
  EXPECT_EQ(r.required<std::uint64_t>("seed"), std::numeric_limits<std::uint64_t>::max());
  EXPECT_THROW((void)r.required<std::int64_t>("seed"), FileError);
  EXPECT_THROW((void)r.required<std::uint32_t>("small"), FileError);
  EXPECT_EQ(r.required<std::uint64_t>("small"), 4294967296ULL);
}

TEST(JsonObjectReader, RejectsUnknownKeys) {
  const auto j = nlohmann::json::parse(R"({"alpha": 1, "alpah": 2})");
  JsonObjectReader r(j, "reward.json");
  (void)r.get("alpha", 5.0);
  EXPECT_EQ(catch_file_error([&] { r.reject_unknown(); }).field(), "alpah");
}

TEST(JsonObjectReader, FinishRejectsUnknownKeysThenReportsValidationAsAFileError) {
  const auto j = nlohmann::json::parse(R"({"low": 2, "high": 1})");
  JsonObjectReader r(j, "range.json", "limits");
  const int low = r.get("low", 0);
  const int high = r.get("high", 0);
  auto check = [&] {
    if (low > high) throw InvalidArgument("low must not exceed high");
  };
  const FileError e = catch_file_error([&] { r.finish(check); });
  EXPECT_EQ(e.file(), "range.json");
  EXPECT_EQ(e.field(), "limits");
  EXPECT_NE(std::string(e.what()).find("low must not exceed high"), std::string::npos);
  JsonObjectReader unread(j, "range.json");
  (void)unread.get("low", 0);
  EXPECT_EQ(catch_file_error([&] { unread.finish([] {}); }).field(), "high");  // before validate
}

TEST(JsonObjectReader, RejectsNonObject) {
  const auto j = nlohmann::json::parse("[1]");
  EXPECT_THROW(JsonObjectReader(j, "f"), FileError);
}

TEST(JsonFiles, AtomicWriteAndRead) {
  TempDir dir;
  write_json_file(dir / "a.json", {{"k", 1}});
  EXPECT_EQ(read_json_file(dir / "a.json").at("k"), 1);
  EXPECT_FALSE(std::filesystem::exists(dir / "a.json.tmp"));
  testing_support::write_file(dir / "bad.json", "{\"k\": ");
  EXPECT_NE(std::string(catch_file_error([&] { (void)read_json_file(dir / "bad.json"); }).what())
                .find("bad.json"),
            std::string::npos);
  testing_support::write_file(dir / "huge.json", "{\"k\": 1e999}");  // no double holds it
  EXPECT_NE(std::string(catch_file_error([&] { (void)read_json_file(dir / "huge.json"); }).what())
                .find("huge.json"),
            std::string::npos);
  EXPECT_THROW((void)read_json_file(dir / "none.json"), FileError);
  EXPECT_THROW(write_json_file(dir / "no" / "such" / "dir.json", {}), FileError);
}

}  // namespace
}  // namespace lrft::core
