#pragma once
/// \file
/// Everything in lrft, including the parts that need Ceres (target lrft::ceres): quantization
/// scale tuning and inverse kinematics.

#include "lrft/lrft.hpp"
#include "lrft/sim/ik.hpp"
#include "lrft/tokenizer/scale_fit.hpp"

#include <ceres/ceres.h>
