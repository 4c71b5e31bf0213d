#pragma once
// `lrft sim` under its former header name; the subcommand is defined in cli/sim_command.hpp
// (see command.hpp).

#include "cli/sim_command.hpp"
