// `lrft`: the command line. Subcommands register themselves (command.hpp); this file only
// prints the help and dispatches, through run_command, which turns what a subcommand throws
// into a message and an exit status (guard.hpp).

#include "cli/command.hpp"

#include <lrft/core/version.hpp>

#include <algorithm>
#include <iostream>
#include <span>
#include <string>
#include <vector>

namespace {

#if defined(LRFT_CLI_WITH_CERES)
// lrft-ceres: the commands that need Ceres (fit --tune-scales), which lrft runs in its place.
constexpr const char* kProgram = "lrft-ceres";
constexpr const char* kPurpose =
    "the commands of lrft that need Ceres (lrft fit --tune-scales runs here)";
#else
constexpr const char* kProgram = "lrft";
constexpr const char* kPurpose = "reinforcement fine-tuning of VLA policies (LifeLong-RFT)";
#endif

void print_help(std::ostream& out) {
  out << kProgram << " " << lrft::kVersion << ": " << kPurpose << "\n\nusage: " << kProgram
      << " <command> [options]\n\ncommands:\n";
  for (const auto& command : lrft::cli::registry()) {
    out << "  " << command.name
        << std::string(12 - std::min<std::size_t>(command.name.size(), 11), ' ') << command.summary
        << "\n";
  }
  out << "\n`" << kProgram << " <command> --help` describes a command's options.\n";
}

}  // namespace

int main(int argc, char** argv) {
  // std::cin and std::cout with their own buffers, not character by character through C's
  // stdio: the JSON Lines subcommands read their input in blocks (cli/io.hpp, LineReader, which
  // flushes std::cout before it waits for input). Nothing in lrft writes to C's stdout.
  std::ios::sync_with_stdio(false);
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    print_help(args.empty() ? std::cerr : std::cout);
    return args.empty() ? 2 : 0;
  }
  if (args[0] == "--version") {
    std::cout << "lrft " << lrft::kVersion << "\n";
    return 0;
  }
  for (const auto& command : lrft::cli::registry()) {
    if (command.name != args[0]) continue;
    return lrft::cli::run_command(command, std::span<const std::string>(args).subspan(1),
                                  lrft::cli::Io{std::cin, std::cout, std::cerr});
  }
  std::cerr << kProgram << ": unknown command '" << args[0] << "'\n";
  print_help(std::cerr);
  return 2;
}
