// The `lrft` command line's argument parser: strict about everything it is given.
#include "cli/args.hpp"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace lrft::cli {
namespace {

Args parse(std::vector<std::string> argv) {
  return Args(argv, {"out", "seed", "scale"}, {"npy", "help"});
}

TEST(CliArgs, ReadsValuesFlagsAndInlineValues) {
  const Args args = parse({"--out", "a.jsonl", "--npy", "--seed=7"});
  EXPECT_EQ(args.required("out"), "a.jsonl");
  EXPECT_TRUE(args.flag("npy"));
  EXPECT_FALSE(args.flag("help"));
  EXPECT_EQ(args.get_int("seed", 0), 7);
  EXPECT_DOUBLE_EQ(args.get_double("scale", 10.0), 10.0);
}

TEST(CliArgs, RejectsWhatItWasNotAskedFor) {
  EXPECT_THROW(parse({"--outt", "a"}), UsageError);           // unknown option
  EXPECT_THROW(parse({"--npy", "chunks.npy"}), UsageError);   // a flag given a stray value
  EXPECT_THROW(parse({"--npy=yes"}), UsageError);             // a flag with an inline value
  EXPECT_THROW(parse({"--out"}), UsageError);                 // a missing value
  EXPECT_THROW(parse({"stray"}), UsageError);                 // a positional argument
  EXPECT_THROW((void)parse({}).required("out"), UsageError);  // a required option left out
}

TEST(CliArgs, NumbersAreCheckedAndNamed) {
  const Args args = parse({"--seed", "7x", "--scale", "nan"});
  try {
    (void)args.get_int("seed", 0);
    FAIL() << "accepted 7x";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("--seed"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)args.get_double("scale", 1.0), UsageError);
  EXPECT_EQ(Args::parse_double_list("max-error", "0.01,0.02"), (std::vector<double>{0.01, 0.02}));
  EXPECT_EQ(Args::parse_int_list("state-dims", "5,6"), (std::vector<long long>{5, 6}));
  EXPECT_THROW((void)Args::parse_int_list("state-dims", "5,,6"), UsageError);
}

}  // namespace
}  // namespace lrft::cli
