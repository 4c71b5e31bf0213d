// Registers `lrft sim` (cli/sim_command.hpp).

#include "cli/sim_command.hpp"

namespace lrft::cli {
namespace {

const Registration sim_registration{sim_command()};

}  // namespace
}  // namespace lrft::cli
