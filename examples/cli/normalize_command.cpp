// Registers `lrft normalize` (cli/normalize_command.hpp).

#include "cli/normalize_command.hpp"

namespace lrft::cli {
namespace {

const Registration normalize_registration{normalize_command()};

}  // namespace
}  // namespace lrft::cli
