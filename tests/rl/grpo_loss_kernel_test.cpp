// The GRPO loss's token kernel and packet exp with the build's own flags (SSE2 on x86-64 by
// default); see grpo_loss_kernel_cases.hpp.
#include "rl/grpo_loss_kernel_cases.hpp"
