#pragma once
// The `lrft` command line's subcommands. Each subcommand NAME has two files:
//
// - cli/NAME_command.hpp: its usage text, its options parsing and its entry point
//   `NAME_main(args, io)`, which returns the exit status and throws on errors (UsageError for
//   a bad command line); `NAME_command()`, its Command; and `run_NAME(args, io)`, which runs it
//   through run_command as main does (what tests call).
// - cli/NAME_command.cpp: its registration, a file-scope
//
//       const lrft::cli::Registration fit_registration{fit_command()};
//
// so that adding a subcommand touches no other file. Helpers shared by several subcommands
// live in args.hpp (the options parser), io.hpp (chunks and JSON Lines) and guard.hpp (errors
// to exit statuses).

#include "cli/guard.hpp"

#include <functional>
#include <iosfwd>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lrft::cli {

/// The streams a subcommand reads and writes (std::cin / std::cout / std::cerr in the program,
/// string streams in tests).
struct Io {
  std::istream& in;
  std::ostream& out;
  std::ostream& err;
};

/// One subcommand: its name, a one-line summary for `lrft --help`, its entry point, which gets
/// the arguments after the subcommand's name, returns the exit status and may throw, and what
/// follows the message of a usage error (its usage text, or a pointer to its --help).
struct Command {
  std::string_view name;
  std::string_view summary;
  std::function<int(std::span<const std::string> args, Io io)> run;
  std::string_view usage_tail;
};

/// Runs `command` on `args`; what it throws becomes a message on io.err, prefixed with
/// "lrft <name>", and an exit status (guarded: 2 for a usage error, 1 for any other error).
inline int run_command(const Command& command, std::span<const std::string> args, Io io) {
  const std::string program = "lrft " + std::string(command.name);
  return guarded(io.err, ErrorReport{program, command.usage_tail},
                 [&] { return command.run(args, io); });
}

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
