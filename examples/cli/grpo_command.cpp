// `lrft grpo`: GRPO advantages, loss and d loss / d logp of a batch (TRL / verl math); the logic is
// in reward_commands.hpp.

#include "cli/command.hpp"
#include "cli/reward_commands.hpp"

namespace lrft::cli {
namespace {

const Registration grpo_registration{
    {"grpo", "GRPO advantages, loss and d loss / d logp of a batch (TRL / verl math)", run_grpo}};

}  // namespace
}  // namespace lrft::cli
