// Registers `lrft metrics` (cli/metrics_command.hpp).

#include "cli/metrics_command.hpp"

namespace lrft::cli {
namespace {

const Registration metrics_registration{metrics_command()};

}  // namespace
}  // namespace lrft::cli
