// `lrft decode`: decode FAST token ids (JSON Lines) to action chunks; the logic is in
// cli/tokenizer_commands.hpp.

#include "cli/tokenizer_commands.hpp"

namespace lrft::cli {
namespace {

const Registration decode_registration{
    {"decode", "decode FAST token ids (JSON Lines) to action chunks", run_decode}};

}  // namespace
}  // namespace lrft::cli
