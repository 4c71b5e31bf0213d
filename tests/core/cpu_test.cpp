// The run-time choice of kernels (lrft/core/cpu.hpp): names, the detected set, and the limit
// that tests and LRFT_ISA set.
#include <lrft/core/cpu.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <string>
#include <thread>

namespace {

using lrft::core::Isa;

TEST(Cpu, NamesRoundTrip) {
  for (const Isa isa : {Isa::sse2, Isa::avx2, Isa::avx512}) {
    EXPECT_EQ(lrft::core::parse_isa(lrft::core::isa_name(isa)), isa);
  }
  EXPECT_EQ(lrft::core::isa_name(Isa::avx2), "avx2");
  EXPECT_FALSE(lrft::core::parse_isa("avx-512").has_value());
  EXPECT_FALSE(lrft::core::parse_isa("").has_value());
  EXPECT_FALSE(lrft::core::parse_isa("AVX2").has_value());
}

TEST(Cpu, SupportedSetsRunFromTheBaselineToTheDetectedOne) {
  const auto isas = lrft::core::supported_isas();
  ASSERT_FALSE(isas.empty());
  EXPECT_EQ(isas.front(), Isa::sse2);
  EXPECT_EQ(isas.back(), lrft::core::detected_isa());
  EXPECT_TRUE(std::is_sorted(isas.begin(), isas.end()));
#if defined(LRFT_X86_KERNELS)
  // What the CPU reports, read again here.
  __builtin_cpu_init();
  const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
                    __builtin_cpu_supports("bmi2");
  EXPECT_EQ(lrft::core::detected_isa() >= Isa::avx2, avx2);
  if (lrft::core::detected_isa() == Isa::avx512) {
    EXPECT_TRUE(__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vbmi2"));
  }
#else
  EXPECT_EQ(lrft::core::detected_isa(), Isa::sse2);
#endif
}

TEST(Cpu, LimitLowersTheActiveSetAndComesBack) {
  const Isa before = lrft::core::active_isa();
  {
    const lrft::core::IsaLimit limit(Isa::sse2);
    EXPECT_EQ(lrft::core::active_isa(), Isa::sse2);
    // The limit holds in every thread.
    Isa seen = Isa::avx512;
    std::thread([&] { seen = lrft::core::active_isa(); }).join();
    EXPECT_EQ(seen, Isa::sse2);
    {
      // A limit above what the CPU has gives what it has.
      const lrft::core::IsaLimit above(Isa::avx512);
      EXPECT_EQ(lrft::core::active_isa(), lrft::core::detected_isa());
    }
    EXPECT_EQ(lrft::core::active_isa(), Isa::sse2);
  }
  EXPECT_EQ(lrft::core::active_isa(), before);
}

TEST(Cpu, EnvironmentNamesALimitOrIsIgnored) {
  const char* saved = std::getenv("LRFT_ISA");
  const std::string restore = saved == nullptr ? "" : saved;
  ::setenv("LRFT_ISA", "sse2", 1);
  EXPECT_EQ(lrft::core::detail::environment_isa_limit(), Isa::sse2);
  ::setenv("LRFT_ISA", "avx2", 1);
  EXPECT_EQ(lrft::core::detail::environment_isa_limit(), Isa::avx2);
  ::setenv("LRFT_ISA", "avx-512", 1);  // not a name: reported and ignored
  testing::internal::CaptureStderr();
  EXPECT_EQ(lrft::core::detail::environment_isa_limit(), Isa::avx512);
  EXPECT_NE(testing::internal::GetCapturedStderr().find("ignoring LRFT_ISA=avx-512"),
            std::string::npos);
  ::unsetenv("LRFT_ISA");
  EXPECT_EQ(lrft::core::detail::environment_isa_limit(), Isa::avx512);
  if (saved != nullptr) ::setenv("LRFT_ISA", restore.c_str(), 1);
}

}  // namespace
