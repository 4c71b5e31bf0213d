// Registers `lrft decode` (cli/decode_command.hpp).

#include "cli/decode_command.hpp"

namespace lrft::cli {
namespace {

const Registration decode_registration{decode_command()};

}  // namespace
}  // namespace lrft::cli
