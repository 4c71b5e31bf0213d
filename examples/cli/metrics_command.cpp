// `lrft metrics`: continual-learning metrics FWT, NBT, AUC of a success matrix; the logic is in
// reward_commands.hpp.

#include "cli/command.hpp"
#include "cli/reward_commands.hpp"

namespace lrft::cli {
namespace {

const Registration metrics_registration{
    {"metrics", "continual-learning metrics FWT, NBT, AUC of a success matrix", run_metrics}};

}  // namespace
}  // namespace lrft::cli
