#pragma once
/// \file
/// The reward layer: the format check (FCR), QACR, CTAR and the weighted process reward
/// (over any ChunkDecoder; FastTokenizer's decode mode follows strict_utf8), and the parser of
/// completions written as NORA's `<robot_action_k>` text.

#include "lrft/reward/action_text.hpp"
#include "lrft/reward/concepts/chunk_decoder.hpp"
#include "lrft/reward/ctar.hpp"
#include "lrft/reward/fast_decoder.hpp"
#include "lrft/reward/format_check.hpp"
#include "lrft/reward/format_statistics.hpp"
#include "lrft/reward/process_reward.hpp"
#include "lrft/reward/qacr.hpp"
