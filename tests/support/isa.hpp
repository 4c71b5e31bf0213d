#pragma once
// Test support: run a check once per instruction set the machine has (lrft/core/cpu.hpp), so
// that every kernel path of the run-time dispatch is tested wherever the tests run, whatever
// the flags they were compiled with.
//
//   for_each_isa([&](lrft::core::Isa isa) { ... });   // under IsaLimit(isa), traced by name

#include <lrft/core/cpu.hpp>

#include <gtest/gtest.h>

#include <string>

namespace lrft::testing_support {

/// Calls `check(isa)` for each of core::supported_isas(), with that set active and its name in
/// the failure trace; the previously active set comes back afterwards.
template <typename Check>
void for_each_isa(Check&& check) {
  for (const core::Isa isa : core::supported_isas()) {
    const core::IsaLimit limit(isa);
    SCOPED_TRACE(std::string("kernels: ") + std::string(core::isa_name(isa)));
    check(isa);
  }
}

}  // namespace lrft::testing_support
