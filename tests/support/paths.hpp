#pragma once
// Test support: where the tests find what lives outside their binary (the repository's data/,
// the Python with numpy and scipy, node and the npm package `tokenizers`, the example programs).
//
// The paths are read at run time, not compiled in: the configure step writes them to
// lrft_test_paths.txt beside the test binaries (one `KEY=value` a line), so that no compile
// command names a folder of one checkout and ccache can serve the objects of one clone to the
// next. An environment variable of the same name takes precedence (LRFT_DATA_DIR=... runs a
// binary against another data folder).

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>
#include <string>

namespace lrft::testing_support {

/// The value of `key` (LRFT_DATA_DIR, LRFT_PYTHON, LRFT_NODE, LRFT_NODE_MODULES, LRFT_BIN_DIR,
/// LRFT_WITH_CERES):
/// the environment's, else lrft_test_paths.txt's in the running binary's folder. Throws,
/// naming the file, when neither has it.
inline std::string test_path(const std::string& key) {
  if (const char* value = std::getenv(key.c_str()); value != nullptr && *value != '\0') {
    return value;
  }
  static const std::map<std::string, std::string> configured = [] {
    std::map<std::string, std::string> values;
    std::error_code ec;
    const auto binary = std::filesystem::read_symlink("/proc/self/exe", ec);
    std::ifstream in(binary.parent_path() / "lrft_test_paths.txt");
    std::string line;
    while (std::getline(in, line)) {
      const auto eq = line.find('=');
      if (eq != std::string::npos) values[line.substr(0, eq)] = line.substr(eq + 1);
    }
    return values;
  }();
  const auto it = configured.find(key);
  if (it == configured.end()) {
    throw std::runtime_error("test path " + key +
                             " is neither in the environment nor in lrft_test_paths.txt beside "
                             "the test binary (the build's configure step writes that file)");
  }
  return it->second;
}

/// The repository's data/ folder.
inline std::filesystem::path data_dir() {
  return test_path("LRFT_DATA_DIR");
}

/// The folder of the example programs built beside the tests (lrft, lrft_trainer).
inline std::filesystem::path bin_dir() {
  return test_path("LRFT_BIN_DIR");
}

/// Whether the build found Ceres (LRFT_WITH_CERES): the example programs that need it were built.
inline bool built_with_ceres() {
  return test_path("LRFT_WITH_CERES") == "ON";
}

}  // namespace lrft::testing_support
