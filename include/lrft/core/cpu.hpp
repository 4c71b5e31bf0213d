#pragma once
/// \file
/// The instruction sets among which lrft's kernels choose at run time. lrft is header-only, so
/// it compiles with the flags of the program that includes it, and most programs are built for
/// baseline x86-64; its hot kernels (the BPE merge passes, the DCT-II/III, the one-pass
/// quantization) are therefore compiled for each instruction set below with function
/// attributes (LRFT_TARGET_AVX2, LRFT_TARGET_AVX512), whatever the program's flags, and each
/// call takes the kernel of active_isa(): the best the CPU has, lowered by set_isa_limit (or the
/// environment variable LRFT_ISA) when asked. Every kernel of one computation gives the same
/// results bit for bit (the floating-point ones use fused multiply-adds on every path, in the
/// same order), so the choice changes the speed and nothing else; the tests run every path the
/// machine has (docs/tokenizer.md).
///
///     lrft::core::active_isa();                       // e.g. Isa::avx2 on a Zen 3
///     lrft::core::IsaLimit scalar(lrft::core::Isa::sse2);  // this scope: the baseline kernels
///     LRFT_ISA=sse2 ./program                          // the whole process
///
/// On other architectures (and compilers without GCC's target attributes) only Isa::sse2, the
/// portable kernels, exists.

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string_view>
#include <vector>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
/// Defined where the x86-64 kernels are compiled (GCC and Clang on x86-64).
#define LRFT_X86_KERNELS 1
/// The attribute of a function compiled for Isa::avx2 (x86-64-v3: AVX2, FMA, BMI2).
#define LRFT_TARGET_AVX2 __attribute__((target("avx2,fma,bmi,bmi2,popcnt,lzcnt")))
/// The attribute of a function compiled for Isa::avx512 (AVX-512 F, BW, DQ, VL and VBMI2).
#define LRFT_TARGET_AVX512 \
  __attribute__((          \
      target("avx512f,avx512bw,avx512dq,avx512vl,avx512vbmi2,avx2,fma,bmi,bmi2,popcnt,lzcnt")))
#endif

#if defined(__GNUC__) || defined(__clang__)
/// Unrolls the loop that follows it completely (up to 16 steps), for the kernels' loops of
/// constant count that GCC's -O2 otherwise keeps as loops: over an array of vector registers
/// (accumulators, broadcast values), which would live on the stack with a store and a load
/// around every multiply-add, and over a polynomial's Horner steps, whose coefficients become
/// operands of their instructions instead of a load and a broadcast each.
#define LRFT_UNROLL _Pragma("GCC unroll 16")
#else
#define LRFT_UNROLL
#endif

namespace lrft::core {

/// The instruction sets of lrft's kernels, each a superset of the one before.
enum class Isa : std::uint8_t {
  sse2,    ///< Baseline x86-64 (SSE2), and the portable kernels on other architectures.
  avx2,    ///< AVX2 with FMA and BMI2 (x86-64-v3: Haswell and later, every Zen).
  avx512,  ///< AVX-512 F, BW, DQ, VL and VBMI2 (Ice Lake and later, Zen 4 and later).
};

/// The name of an instruction set: "sse2", "avx2" or "avx512" (the values LRFT_ISA takes).
[[nodiscard]] constexpr std::string_view isa_name(Isa isa) noexcept {
  switch (isa) {
    case Isa::sse2:
      return "sse2";
    case Isa::avx2:
      return "avx2";
    case Isa::avx512:
      return "avx512";
  }
  return "unknown";
}

/// The instruction set named `name` (as isa_name writes it), or nothing.
[[nodiscard]] constexpr std::optional<Isa> parse_isa(std::string_view name) noexcept {
  for (const Isa isa : {Isa::sse2, Isa::avx2, Isa::avx512}) {
    if (isa_name(isa) == name) return isa;
  }
  return std::nullopt;
}

/// The best instruction set that this CPU and its operating system support (cpuid and the
/// saved register state, as GCC's __builtin_cpu_supports reads them), found once.
[[nodiscard]] inline Isa detected_isa() noexcept {
  static const Isa detected = [] {
#if defined(LRFT_X86_KERNELS)
    __builtin_cpu_init();
    if (!(__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
          __builtin_cpu_supports("bmi2"))) {
      return Isa::sse2;
    }
    if (!(__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
          __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") &&
          __builtin_cpu_supports("avx512vbmi2"))) {
      return Isa::avx2;
    }
    return Isa::avx512;
#else
    return Isa::sse2;
#endif
  }();
  return detected;
}

/// The instruction sets this machine can run: Isa::sse2 up to detected_isa().
[[nodiscard]] inline std::vector<Isa> supported_isas() {
  std::vector<Isa> out;
  for (const Isa isa : {Isa::sse2, Isa::avx2, Isa::avx512}) {
    if (isa <= detected_isa()) out.push_back(isa);
  }
  return out;
}

namespace detail {

inline constexpr std::uint8_t kIsaUnset = 0xFF;

/// The active instruction set (kIsaUnset until first asked), one for the whole process.
inline std::atomic<std::uint8_t> active_isa_state{kIsaUnset};

/// The limit the environment sets: LRFT_ISA's instruction set, Isa::avx512 (none) when it is
/// unset or empty; a value that names none is reported on stderr, once, and ignored.
inline Isa environment_isa_limit() noexcept {
  const char* value = std::getenv("LRFT_ISA");
  if (value == nullptr || *value == '\0') return Isa::avx512;
  if (const auto isa = parse_isa(value)) return *isa;
  std::fprintf(stderr, "lrft: ignoring LRFT_ISA=%s (expected sse2, avx2 or avx512)\n", value);
  return Isa::avx512;
}

}  // namespace detail

/// The instruction set whose kernels run now: detected_isa(), lowered to the limit of
/// set_isa_limit or, until that is called, of LRFT_ISA.
[[nodiscard]] inline Isa active_isa() noexcept {
  std::uint8_t state = detail::active_isa_state.load(std::memory_order_relaxed);
  if (state == detail::kIsaUnset) [[unlikely]] {
    const Isa isa = std::min(detected_isa(), detail::environment_isa_limit());
    std::uint8_t expected = detail::kIsaUnset;
    // A concurrent set_isa_limit wins over the environment.
    detail::active_isa_state.compare_exchange_strong(expected, static_cast<std::uint8_t>(isa),
                                                     std::memory_order_relaxed);
    state = detail::active_isa_state.load(std::memory_order_relaxed);
  }
  return static_cast<Isa>(state);
}

/// Makes the kernels of at most `limit` run from now on, in every thread (the best of them the
/// CPU has: a limit above detected_isa() gives detected_isa()); returns the previously active
/// set. Meant for tests and measurements; the kernels agree bit for bit, so results do not
/// change.
inline Isa set_isa_limit(Isa limit) noexcept {
  const Isa previous = active_isa();
  detail::active_isa_state.store(static_cast<std::uint8_t>(std::min(detected_isa(), limit)),
                                 std::memory_order_relaxed);
  return previous;
}

/// set_isa_limit for a scope: the previously active set comes back at its end.
class IsaLimit {
 public:
  explicit IsaLimit(Isa limit) noexcept : previous_(set_isa_limit(limit)) {}
  IsaLimit(const IsaLimit&) = delete;
  IsaLimit& operator=(const IsaLimit&) = delete;
  ~IsaLimit() { set_isa_limit(previous_); }

 private:
  Isa previous_;
};

}  // namespace lrft::core
