#pragma once
// The FAST tokenizer's subcommands together, `lrft fit`, `lrft encode` and `lrft decode` (each
// defined in its own cli/<name>_command.hpp, see command.hpp), for code that drives all three.

#include "cli/decode_command.hpp"
#include "cli/encode_command.hpp"
#include "cli/fit_command.hpp"
