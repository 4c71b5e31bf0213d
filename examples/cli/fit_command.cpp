// Registers `lrft fit` (cli/fit_command.hpp).

#include "cli/fit_command.hpp"

namespace lrft::cli {
namespace {

const Registration fit_registration{fit_command()};

}  // namespace
}  // namespace lrft::cli
