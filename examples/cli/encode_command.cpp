// `lrft encode`: encode action chunks (JSON Lines) to FAST token ids; the logic is in
// cli/tokenizer_commands.hpp.

#include "cli/tokenizer_commands.hpp"

namespace lrft::cli {
namespace {

const Registration encode_registration{
    {"encode", "encode action chunks (JSON Lines) to FAST token ids", run_encode}};

}  // namespace
}  // namespace lrft::cli
