#pragma once
/// \file
/// The example policy in one include: config, transformer (teacher forcing, gradients),
/// sampler (KV cache), AdamW, word vocabulary, checkpoints, and the adapter to
/// lrft::rl::Policy.

#include "policy/adamw.hpp"
#include "policy/checkpoint.hpp"
#include "policy/config.hpp"
#include "policy/data_parallel.hpp"
#include "policy/grpo_adapter.hpp"
#include "policy/sampler.hpp"
#include "policy/transformer.hpp"
#include "policy/word_vocabulary.hpp"
