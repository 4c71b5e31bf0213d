// The GRPO loss's token kernel compiled with -march=native (the native test
// kind, tests/CMakeLists.txt), so that the widest Eigen packets of rl/detail/grpo_loss_kernel.hpp
// run wherever the build machine has them; see grpo_loss_kernel_cases.hpp.
#include "rl/grpo_loss_kernel_cases.hpp"

namespace lrft::rl::grpo_loss_kernel_test {
namespace {

TEST(GrpoLossNative, CompiledForTheWidestPacketsOfThisMachine) {
#if defined(__x86_64__) && defined(__GNUC__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f")) {
#if !defined(EIGEN_VECTORIZE_AVX512)
    ADD_FAILURE() << "the machine has AVX-512 but this binary was not compiled for it";
#endif
  }
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
#if !defined(EIGEN_VECTORIZE_AVX2)
    ADD_FAILURE() << "the machine has AVX2 but this binary was not compiled for it";
#endif
  }
#endif
}

}  // namespace
}  // namespace lrft::rl::grpo_loss_kernel_test
