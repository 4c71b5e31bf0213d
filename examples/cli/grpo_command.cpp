// Registers `lrft grpo` (cli/grpo_command.hpp).

#include "cli/grpo_command.hpp"

namespace lrft::cli {
namespace {

const Registration grpo_registration{grpo_command()};

}  // namespace
}  // namespace lrft::cli
