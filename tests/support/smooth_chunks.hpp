#pragma once
// Test support: smooth_sine_chunks and the other random chunk generators, all in chunks.hpp.

#include "support/chunks.hpp"
