#pragma once
/// \file
/// Everything in lrft that needs no Ceres (lrft::lrft). The Ceres parts are in lrft/ceres.hpp.

#include "lrft/core.hpp"
#include "lrft/metrics.hpp"
#include "lrft/reward.hpp"
#include "lrft/rl.hpp"
#include "lrft/sim.hpp"
#include "lrft/tokenizer.hpp"
