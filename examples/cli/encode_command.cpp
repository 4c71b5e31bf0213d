// Registers `lrft encode` (cli/encode_command.hpp).

#include "cli/encode_command.hpp"

namespace lrft::cli {
namespace {

const Registration encode_registration{encode_command()};

}  // namespace
}  // namespace lrft::cli
