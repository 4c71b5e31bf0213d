// Fuzz target: the trainer's demonstration file (demos.bin, examples/trainer/dataset.hpp),
// read in memory by parse_demos, which load_demos runs on the file's bytes. The first byte's
// low bit wraps the rest in the magic line and its correct checksum line (so that the fuzzer
// reaches the header and the payload); otherwise the rest is the whole file. Invariants:
// parsing either succeeds or throws core::FileError, nothing else; parsed demos have as many
// observations as actions, and round-trip: format_demos (what save_demos writes) then
// parse_demos gives the same episodes, bit for bit.

#include "fuzz_target.hpp"

#include "trainer/dataset.hpp"

#include <lrft/core/errors.hpp>

#include <cstdint>
#include <cstring>
#include <string>

namespace demos_fuzzer_detail {

namespace trainer = lrft::examples::trainer;

bool same(const trainer::Demo& a, const trainer::Demo& b) {
  auto bytes_equal = [](const auto& x, const auto& y) {
    return x.size() == y.size() &&
           (x.empty() || std::memcmp(x.data(), y.data(), x.size() * sizeof(x[0])) == 0);
  };
  return a.task == b.task && a.robot == b.robot && a.instruction == b.instruction &&
         a.seed == b.seed && a.success == b.success &&
         bytes_equal(a.observations, b.observations) && bytes_equal(a.actions, b.actions);
}

}  // namespace demos_fuzzer_detail

LRFT_FUZZ_TARGET(demos_fuzzer) {
  using namespace demos_fuzzer_detail;
  namespace core = lrft::core;
  if (size == 0) return 0;
  const std::string rest(lrft::fuzz::as_text(data + 1, size - 1));
  const std::string file = data[0] & 1 ? std::string("lrft-demos 1\nfnv1a64 ") +
                                             lrft::examples::policy::fingerprint(rest) + "\n" + rest
                                       : rest;
  // In memory: load_demos and save_demos are parse_demos and format_demos around one read or
  // one atomic write of the file.
  std::vector<trainer::Demo> demos;
  try {
    demos = trainer::parse_demos(file, "demos.bin");
  } catch (const core::FileError&) {
    return 0;
  }
  for (const auto& d : demos) LRFT_FUZZ_CHECK(d.observations.size() == d.actions.size());
  std::vector<trainer::Demo> again;
  try {
    again = trainer::parse_demos(trainer::format_demos(demos), "demos-again.bin");
  } catch (const core::FileError&) {
    LRFT_FUZZ_CHECK(!"format_demos wrote bytes parse_demos refuses");
  }
  LRFT_FUZZ_CHECK(again.size() == demos.size());
  for (std::size_t i = 0; i < demos.size(); ++i) LRFT_FUZZ_CHECK(same(again[i], demos[i]));
  return 0;
}
