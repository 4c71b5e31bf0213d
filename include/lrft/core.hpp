#pragma once
/// \file
/// The core layer: types, results and errors, RNG, normalization, file formats, parallelism.

#include "lrft/core/assert.hpp"
#include "lrft/core/cpu.hpp"
#include "lrft/core/errors.hpp"
#include "lrft/core/json_io.hpp"
#include "lrft/core/normalizer.hpp"
#include "lrft/core/npy.hpp"
#include "lrft/core/parallel.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/rng.hpp"
#include "lrft/core/types.hpp"
#include "lrft/core/version.hpp"
