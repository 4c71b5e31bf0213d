#pragma once
// The `lrft` command line's subcommand registry. Each subcommand lives in its own
// examples/cli/<name>_command.cpp and registers itself with a file-scope
//
//     const lrft::cli::Registration registration{{"fit", "fit a FAST tokenizer", run_fit}};
//
// so that adding a subcommand touches no other file.

#include <functional>
#include <iosfwd>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::cli {

/// The streams a subcommand reads and writes (std::cin / std::cout / std::cerr in the program,
/// string streams in tests).
struct Io {
  std::istream& in;
  std::ostream& out;
  std::ostream& err;
};

/// One subcommand: its name, a one-line summary for `lrft --help`, and its entry point, which
/// gets the arguments after the subcommand's name and returns the exit status.
struct Command {
  std::string_view name;
  std::string_view summary;
  std::function<int(std::span<const std::string> args, Io io)> run;
};

/// Every registered subcommand, in registration order.
inline std::vector<Command>& registry() {
  static std::vector<Command> commands;
  return commands;
}

/// Registers a subcommand at static-initialization time.
struct Registration {
  explicit Registration(Command command) { registry().push_back(std::move(command)); }
};

}  // namespace lrft::cli
