#pragma once
// Test support: running the reference implementations (Python with numpy/scipy, Node with
// Hugging Face tokenizers) as child processes, feeding them a file and reading what they print.

#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <sstream>
#include <string>

#include <sys/wait.h>

namespace lrft::testing_support {

/// A scratch directory unique to this test, removed at destruction.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "lrft";
    for (char& c : name) {
      if (c == '/' || c == ' ') c = '_';
    }
    std::random_device device;
    path_ = std::filesystem::temp_directory_path() /
            ("lrft-test-" + name + "-" + std::to_string(device()));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  [[nodiscard]] const std::filesystem::path& path() const { return path_; }
  [[nodiscard]] std::filesystem::path operator/(const std::string& name) const {
    return path_ / name;
  }

 private:
  std::filesystem::path path_;
};

/// Writes `text` to `path`.
inline void write_file(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

/// Reads the whole file at `path`.
inline std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// What a child process printed and how it ended.
struct ProcessOutput {
  int exit_code = -1;
  std::string out;
  std::string err;
};

/// Runs `command` (a shell command line) with `input` on its standard input.
inline ProcessOutput run_command(const std::string& command, const std::string& input = "") {
  TempDir dir;
  write_file(dir / "stdin", input);
  const std::string line = command + " < '" + (dir / "stdin").string() + "' > '" +
                           (dir / "stdout").string() + "' 2> '" + (dir / "stderr").string() + "'";
  const int status = std::system(line.c_str());
  ProcessOutput output;
  output.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  output.out = read_file(dir / "stdout");
  output.err = read_file(dir / "stderr");
  return output;
}

/// Runs a Python script with Debian's /usr/bin/python3 (numpy, scipy); fails the test when the
/// script cannot run, since a reference test that cannot reach its reference must not pass.
inline std::string run_python(const std::string& script, const std::string& input) {
  TempDir dir;
  write_file(dir / "script.py", script);
  auto output = run_command(
      std::string("'") + test_path("LRFT_PYTHON") + "' '" + (dir / "script.py").string() + "'",
      input);
  EXPECT_EQ(output.exit_code, 0) << "python reference failed:\n" << output.err;
  return output.out;
}

/// Runs a Node script with the npm package `tokenizers` installed in the build tree.
inline std::string run_node(const std::string& script, const std::string& input) {
  TempDir dir;
  write_file(dir / "script.js", script);
  auto output = run_command(std::string("NODE_PATH='") + test_path("LRFT_NODE_MODULES") + "' '" +
                                test_path("LRFT_NODE") + "' '" + (dir / "script.js").string() + "'",
                            input);
  EXPECT_EQ(output.exit_code, 0) << "node reference failed:\n" << output.err;
  return output.out;
}

}  // namespace lrft::testing_support
