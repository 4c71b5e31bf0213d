// `lrft score`: score completions with the process reward (FCR, QACR, CTAR); the logic is in
// reward_commands.hpp.

#include "cli/command.hpp"
#include "cli/reward_commands.hpp"

namespace lrft::cli {
namespace {

const Registration score_registration{
    {"score", "score completions with the process reward (FCR, QACR, CTAR)", run_score}};

}  // namespace
}  // namespace lrft::cli
