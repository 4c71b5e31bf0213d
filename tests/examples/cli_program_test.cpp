// `lrft encode`, `decode` and `score` run as a user runs them: the built program as a child
// process, its standard input a file or a pipe. The JSON Lines a file gives and the ones a pipe
// gives in pieces get the same bytes; .npy in and out round-trip; a program that writes one
// line and waits for the reply (a coprocess) gets it before it closes the input; a bad line
// ends the run with the message and status of before. Nothing of the CLI is linked in.
#include "support/paths.hpp"
#include "support/process.hpp"

#include <lrft/core/npy.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <gtest/gtest.h>

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

// Named, so that a unity batch of test files cannot hand these names another file's.
namespace cli_program_test {
namespace {

using lrft::testing_support::read_file;
using lrft::testing_support::run_command;
using lrft::testing_support::TempDir;
using lrft::testing_support::write_file;

std::string lrft_program() {
  return "'" + (lrft::testing_support::bin_dir() / "lrft").string() + "'";
}

// Random walks of 10 x 7, as numbers of every form JSON allows in a line's text.
std::string chunk_line(int i) {
  std::string line = "{\"actions\": [";
  double x = 0;
  for (int t = 0; t < 10; ++t) {
    line += t == 0 ? "[" : ", [";
    for (int k = 0; k < 7; ++k) {
      x = std::sin(0.37 * i + 0.11 * t + 0.7 * k) * 0.9;
      char number[40];
      const int form = (i + t + k) % 4;
      if (form == 0) std::snprintf(number, sizeof number, "%.17g", x);
      if (form == 1) std::snprintf(number, sizeof number, "%.3e", x);
      if (form == 2) std::snprintf(number, sizeof number, "%.2f", x);
      if (form == 3) std::snprintf(number, sizeof number, "%d", static_cast<int>(x * 2));
      line += (k == 0 ? "" : ", ") + std::string(number);
    }
    line += "]";
  }
  return line + "]}";
}

class CliProgram : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string text;
    for (int i = 0; i < 300; ++i) text += chunk_line(i) + "\n";
    write_file(dir_ / "chunks.jsonl", text);
    const auto fit = run_command(lrft_program() + " fit --actions '" + path("chunks.jsonl") +
                                 "' --out '" + path("tok") + "' --vocab-size 400");
    ASSERT_EQ(fit.exit_code, 0) << fit.err;
  }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  std::string run_ok(const std::string& args, const std::string& input = "") {
    const auto r = run_command(lrft_program() + " " + args, input);
    EXPECT_EQ(r.exit_code, 0) << args << "\n" << r.err;
    return r.out;
  }
  TempDir dir_;
};

TEST_F(CliProgram, FilesAndPipesGiveTheSameBytes) {
  const std::string tok = "--tokenizer '" + path("tok") + "'";
  const auto ids = run_ok("encode " + tok, read_file(dir_ / "chunks.jsonl"));
  ASSERT_EQ(std::count(ids.begin(), ids.end(), '\n'), 300);
  // Through a pipe written in small pieces (dd's 7-byte blocks), as from another program (in a
  // subshell, which run_command's redirection of the standard input then goes to).
  const auto pieces = run_command("(dd bs=7 status=none if='" + path("chunks.jsonl") + "' | " +
                                  lrft_program() + " encode " + tok + ")");
  EXPECT_EQ(pieces.exit_code, 0) << pieces.err;
  EXPECT_EQ(pieces.out, ids);
  write_file(dir_ / "ids.jsonl", ids);
  const auto decoded = run_ok("decode " + tok + " --horizon 10 --dim 7", ids);
  const auto decoded_pieces =
      run_command("(dd bs=5 status=none if='" + path("ids.jsonl") + "' | " + lrft_program() +
                  " decode " + tok + " --horizon 10 --dim 7)");
  EXPECT_EQ(decoded_pieces.out, decoded);
  EXPECT_EQ(std::count(decoded.begin(), decoded.end(), '\n'), 300);

  // .npy in and out: the ids padded with -1, decoded back to the chunks of the JSON Lines.
  run_ok("encode " + tok + " --actions '" + path("chunks.jsonl") + "' --out '" + path("ids.npy") +
         "'");
  const auto array = lrft::core::read_npy(dir_ / "ids.npy");
  EXPECT_EQ(array.dtype, "<i4");
  ASSERT_EQ(array.shape.size(), 2U);
  EXPECT_EQ(array.shape[0], 300U);
  EXPECT_EQ(run_ok("decode " + tok + " --horizon 10 --dim 7 --ids '" + path("ids.npy") + "'"),
            decoded);
  run_ok("decode " + tok + " --horizon 10 --dim 7 --ids '" + path("ids.npy") + "' --out '" +
         path("out.npy") + "'");
  const auto chunks = lrft::core::read_npy(dir_ / "out.npy");
  EXPECT_EQ(chunks.shape, (std::vector<std::size_t>{300, 10, 7}));
  run_ok("encode " + tok + " --actions '" + path("out.npy") + "' --out '" + path("again.jsonl") +
         "'");
  EXPECT_EQ(read_file(dir_ / "again.jsonl"), run_ok("encode " + tok, [&] {
              std::string text;
              for (std::size_t i = 0; i < 300; ++i) {
                text += "{\"actions\": [";
                for (std::size_t t = 0; t < 10; ++t) {
                  text += t == 0 ? "[" : ", [";
                  for (std::size_t k = 0; k < 7; ++k) {
                    char number[40];
                    std::snprintf(number, sizeof number, "%.17g",
                                  chunks.data[(i * 10 + t) * 7 + k]);
                    text += (k == 0 ? "" : ", ") + std::string(number);
                  }
                  text += "]";
                }
                text += "]}\n";
              }
              return text;
            }()));

  // A bad line: the lines before it, then the message and status 1.
  const auto bad = run_command(lrft_program() + " encode " + tok,
                               chunk_line(0) + "\n{\"actions\": [[1, 2], [3]]}\n" + chunk_line(1));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_EQ(bad.err, "line 2: actions: row 1 does not have 2 values\n");
  EXPECT_EQ(std::count(bad.out.begin(), bad.out.end(), '\n'), 1);
}

// A coprocess: lrft reads from one pipe and writes to another; each reply arrives while the
// input stays open.
TEST_F(CliProgram, RepliesBeforeTheInputEnds) {
  int to_child[2];
  int from_child[2];
  ASSERT_EQ(::pipe(to_child), 0);
  ASSERT_EQ(::pipe(from_child), 0);
  const std::string program = (lrft::testing_support::bin_dir() / "lrft").string();
  const std::string tok = path("tok");
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(to_child[0], STDIN_FILENO);
    ::dup2(from_child[1], STDOUT_FILENO);
    ::close(to_child[1]);
    ::close(from_child[0]);
    ::execl(program.c_str(), program.c_str(), "encode", "--tokenizer", tok.c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ASSERT_GT(pid, 0);
  struct Reaper {  // kills the child if a failed assertion returns early
    pid_t pid;
    bool done = false;
    ~Reaper() {
      if (!done) {
        ::kill(pid, SIGKILL);
        ::waitpid(pid, nullptr, 0);
      }
    }
  } reaper{pid};
  ::close(to_child[0]);
  ::close(from_child[1]);
  for (int i = 0; i < 3; ++i) {
    const std::string line = chunk_line(i) + "\n";
    ASSERT_EQ(::write(to_child[1], line.data(), line.size()), static_cast<ssize_t>(line.size()));
    std::string reply;
    while (reply.empty() || reply.back() != '\n') {
      pollfd p{from_child[0], POLLIN, 0};
      ASSERT_EQ(::poll(&p, 1, 20000), 1) << "no reply to line " << i + 1;
      char buffer[4096];
      const ssize_t n = ::read(from_child[0], buffer, sizeof buffer);
      ASSERT_GT(n, 0);
      reply.append(buffer, static_cast<std::size_t>(n));
    }
    EXPECT_EQ(reply.rfind("{\"ids\":[", 0), 0U) << reply;
  }
  ::close(to_child[1]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  reaper.done = true;
  ::close(from_child[0]);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

// `lrft` links no Ceres, so that it starts faster; `lrft fit --tune-scales` runs in lrft-ceres
// beside it (examples/cli/companion.hpp), which replaces the process: its report on the
// standard output, its tokenizer written, its usage error's message and status as lrft's.
TEST_F(CliProgram, ScaleTuningRunsInTheProgramWithCeres) {
  const auto elf = run_command("readelf -d " + lrft_program());
  ASSERT_EQ(elf.exit_code, 0) << elf.err;
  EXPECT_NE(elf.out.find("(NEEDED)"), std::string::npos) << elf.out;
  EXPECT_EQ(elf.out.find("libceres"), std::string::npos) << elf.out;

  const auto tuned = run_command(lrft_program() + " fit --actions '" + path("chunks.jsonl") +
                                 "' --out '" + path("tuned") + "' --tune-scales --token-budget 30");
  const auto bad = run_command(lrft_program() + " fit --actions x --out y --max-error 0.1");
  EXPECT_EQ(bad.exit_code, 2);
  if (lrft::testing_support::built_with_ceres()) {
    ASSERT_EQ(tuned.exit_code, 0) << tuned.err;
    EXPECT_NE(tuned.out.find("tuned scales (budget 30.00 tokens per chunk)"), std::string::npos)
        << tuned.out;
    EXPECT_EQ(lrft::tokenizer::FastTokenizer::load(dir_ / "tuned").scale().size(), 7U);
    EXPECT_NE(bad.err.find("lrft fit: --max-error, --token-budget, --state-dims and "
                           "--compare-scalar need --tune-scales"),
              std::string::npos)
        << bad.err;
    EXPECT_NE(bad.err.find("usage: lrft fit"), std::string::npos) << bad.err;
    // An lrft without its companion beside it says which program it needs, where.
    std::filesystem::create_directories(dir_ / "alone");
    std::filesystem::copy_file(lrft::testing_support::bin_dir() / "lrft", dir_ / "alone" / "lrft");
    const auto alone =
        run_command("'" + path("alone/lrft") + "' fit --actions '" + path("chunks.jsonl") +
                    "' --out '" + path("t2") + "' --tune-scales --token-budget 30");
    EXPECT_EQ(alone.exit_code, 1);
    EXPECT_NE(alone.err.find("lrft fit: error: lrft fit --tune-scales runs in lrft-ceres, which "
                             "cannot be run: " +
                             path("alone/lrft-ceres") + ": No such file or directory"),
              std::string::npos)
        << alone.err;
    EXPECT_FALSE(std::filesystem::exists(dir_ / "t2"));
    // The companion's help names it and the one command it has.
    const auto help =
        run_command("'" + (lrft::testing_support::bin_dir() / "lrft-ceres").string() + "' --help");
    EXPECT_EQ(help.exit_code, 0) << help.err;
    EXPECT_NE(help.out.find("usage: lrft-ceres <command>"), std::string::npos) << help.out;
    EXPECT_NE(help.out.find("  fit "), std::string::npos) << help.out;
    EXPECT_EQ(help.out.find("  encode "), std::string::npos) << help.out;
  } else {
    EXPECT_EQ(tuned.exit_code, 2);
    EXPECT_NE(tuned.err.find("--tune-scales needs Ceres"), std::string::npos) << tuned.err;
  }
}

}  // namespace
}  // namespace cli_program_test
