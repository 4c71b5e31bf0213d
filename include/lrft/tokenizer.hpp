#pragma once
/// \file
/// The tokenizer layer: the FAST action tokenizer (DCT, quantization, byte-level BPE and its
/// trainer, Hugging Face directories), the format constraint of constrained decoding and the LM
/// maps. The Ceres-tuned scales (scale_fit.hpp) are in lrft/ceres.hpp.

#include "lrft/tokenizer/bpe.hpp"
#include "lrft/tokenizer/bpe_options.hpp"
#include "lrft/tokenizer/bpe_trainer.hpp"
#include "lrft/tokenizer/byte_level.hpp"
#include "lrft/tokenizer/dct.hpp"
#include "lrft/tokenizer/fast.hpp"
#include "lrft/tokenizer/format_constraint.hpp"
#include "lrft/tokenizer/hf_io.hpp"
#include "lrft/tokenizer/hf_tokenizer_json.hpp"
#include "lrft/tokenizer/lm_map.hpp"
#include "lrft/tokenizer/quantize.hpp"
