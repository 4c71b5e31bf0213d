#pragma once
/// \file
/// The rl layer: policy and reward concepts, GRPO advantages, loss and gradient, the generic step.

#include "lrft/rl/advantages.hpp"
#include "lrft/rl/concepts/policy.hpp"
#include "lrft/rl/concepts/reward.hpp"
#include "lrft/rl/grpo_loss.hpp"
#include "lrft/rl/grpo_loss_types.hpp"
#include "lrft/rl/grpo_options.hpp"
#include "lrft/rl/grpo_step.hpp"
