// The `lrft` command line's JSON Lines loop: every bad line is reported with its number, and
// the replies are written in blocks, none lost.
#include "cli/io.hpp"

#include <gtest/gtest.h>

#include <sstream>
#include <string>

namespace lrft::cli {
namespace {

struct Outcome {
  int status;
  std::string out;
  std::string err;
};

Outcome echo(const std::string& input) {
  std::istringstream in(input);
  std::ostringstream out, err;
  const int status =
      for_each_json_line(Io{in, out, err}, [](const nlohmann::json& line, std::size_t) {
        if (!line.is_object()) throw std::runtime_error("not an object");
        return line;
      });
  return {status, out.str(), err.str()};
}

TEST(CliJsonLines, EchoesEveryLineAndSkipsBlankOnes) {
  const auto r = echo("{\"a\":1}\n\n  \n{\"b\":[2]}\n");
  EXPECT_EQ(r.status, 0);
  EXPECT_EQ(r.out, "{\"a\":1}\n{\"b\":[2]}\n");
  EXPECT_EQ(r.err, "");
}

TEST(CliJsonLines, ABadLineStopsTheLoopAndIsNamed) {
  const std::pair<std::string, std::string> cases[] = {
      {"{\"a\":1}\n{\"a\":\n", "line 2: malformed JSON"},
      {"{\"a\":1}\n{\"a\":1e999}\n", "line 2: malformed JSON"},  // a number no double holds
      {"{\"a\":1}\n[1]\n{\"a\":2}\n", "line 2: not an object"}};
  for (const auto& [input, expected] : cases) {
    const auto r = echo(input);
    EXPECT_EQ(r.status, 1) << input;
    EXPECT_EQ(r.out, "{\"a\":1}\n") << input;
    EXPECT_NE(r.err.find(expected), std::string::npos) << input << "\n" << r.err;
  }
}

TEST(CliLineWriter, GathersLinesUntilABlockOrAFlushAndWritesTheRestAtTheEnd) {
  std::ostringstream out;
  const std::string block(70000, 'x');  // past the 64 KiB of a block
  {
    LineWriter lines(out);
    lines.line("a");
    lines.line("");  // nothing, not even the newline
    lines.line("b");
    EXPECT_EQ(out.str(), "");
    lines.flush();
    EXPECT_EQ(out.str(), "a\nb\n");
    lines.line(block);
    EXPECT_EQ(out.str(), "a\nb\n" + block + "\n");
    lines.line("c");
    EXPECT_EQ(out.str(), "a\nb\n" + block + "\n");
  }
  EXPECT_EQ(out.str(), "a\nb\n" + block + "\nc\n");
}

}  // namespace
}  // namespace lrft::cli
