#pragma once
// Running a command in a companion program. `lrft` links no Ceres, so that a run of it starts
// in about 10 ms instead of 17 (the dynamic loader would map and relocate Ceres and the twenty
// libraries it brings: BLAS, LAPACK, SuiteSparse, glog, gflags...). The one command that needs
// Ceres, `lrft fit --tune-scales`, it hands to `lrft-ceres`, built from the same sources with
// Ceres beside it (examples/CMakeLists.txt): the process is replaced, so the streams, the exit
// status and the signals are the companion's, as if `lrft` had run the command itself.

#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <ostream>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace lrft::cli {

/// The file of the program `name` in the folder of the running program (/proc/self/exe); throws
/// std::runtime_error when the running program cannot be found.
inline std::filesystem::path companion_path(std::string_view name) {
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) {
    throw std::runtime_error("cannot find the running program (/proc/self/exe): " + ec.message());
  }
  return self.parent_path() / name;
}

/// Replaces the process with the program `name` (companion_path) run as `name command args...`,
/// after flushing `out`. Returns only by throwing std::runtime_error, which names the program,
/// the reason and `what`, the work that needs it.
[[noreturn]] inline void exec_companion(std::string_view name, std::string_view command,
                                        std::span<const std::string> args, std::ostream& out,
                                        std::string_view what) {
  const auto path = companion_path(name);
  std::vector<std::string> words{std::string(name), std::string(command)};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  argv.reserve(words.size() + 1);
  for (auto& word : words) argv.push_back(word.data());
  argv.push_back(nullptr);
  out.flush();
  ::execv(path.c_str(), argv.data());
  const int error = errno;
  throw std::runtime_error(
      std::string(what) + " runs in " + std::string(name) +
      ", which cannot be run: " + path.string() + ": " + std::generic_category().message(error) +
      (error == ENOENT ? " (it is built beside lrft where Ceres is found)" : ""));
}

}  // namespace lrft::cli
