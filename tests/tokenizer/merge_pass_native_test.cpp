// The whole-word merge pass compiled with -march=native (the native test kind,
// tests/CMakeLists.txt), so that its AVX-512 path runs wherever the build machine has it; see
// merge_pass_cases.hpp.
#include "merge_pass_cases.hpp"

namespace lrft::tokenizer::merge_pass_test {
namespace {

TEST(MergePassNative, CompiledForAvx512WhereTheMachineHasIt) {
#if defined(__x86_64__) && defined(__GNUC__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f")) {
#if !defined(__AVX512F__)
    ADD_FAILURE() << "the machine has AVX-512 but this binary was not compiled for it";
#endif
  }
  if (__builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vbmi2")) {
#if !defined(LRFT_DETAIL_MERGE_PASS16)
    ADD_FAILURE() << "the machine has AVX512BW and VBMI2 but this binary has no 16-bit merge pass";
#endif
  }
#endif
}

}  // namespace
}  // namespace lrft::tokenizer::merge_pass_test
