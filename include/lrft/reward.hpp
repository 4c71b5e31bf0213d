#pragma once
/// \file
/// The reward layer: the format check (FCR), QACR, CTAR and the weighted process reward.

#include "lrft/reward/concepts/chunk_decoder.hpp"
#include "lrft/reward/ctar.hpp"
#include "lrft/reward/format_check.hpp"
#include "lrft/reward/process_reward.hpp"
#include "lrft/reward/qacr.hpp"
