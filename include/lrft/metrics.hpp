#pragma once
/// \file
/// The metrics layer: continual-learning metrics (FWT, NBT, AUC).

#include "lrft/metrics/continual.hpp"
