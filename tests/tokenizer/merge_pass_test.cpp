// The whole-word merge pass with the build's own flags (the SSE2 loops on x86-64 by default);
// see merge_pass_cases.hpp.
#include "merge_pass_cases.hpp"
