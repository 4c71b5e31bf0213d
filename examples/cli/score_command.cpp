// Registers `lrft score` (cli/score_command.hpp).

#include "cli/score_command.hpp"

namespace lrft::cli {
namespace {

const Registration score_registration{score_command()};

}  // namespace
}  // namespace lrft::cli
