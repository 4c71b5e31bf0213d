// `lrft fit`: fit a FAST tokenizer to action chunks (Hugging Face layout); the logic is in
// cli/tokenizer_commands.hpp.

#include "cli/tokenizer_commands.hpp"

namespace lrft::cli {
namespace {

const Registration fit_registration{
    {"fit", "fit a FAST tokenizer to action chunks (Hugging Face layout)", run_fit}};

}  // namespace
}  // namespace lrft::cli
