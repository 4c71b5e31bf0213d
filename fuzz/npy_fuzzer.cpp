// Fuzz target: .npy reading (core::parse_npy). Any input either parses or throws core::FileError,
// nothing else. The header read from a stream (read_npy_header, what `lrft encode --actions`
// streams from) is the header parse_npy_header reads from the bytes, the stream left at the
// first element, and one throws where the other does. A parsed array holds as many values as its
// shape's product, names a supported dtype, and round-trips through the writer: format_npy of its
// shape and values parses back to the same shape and bit-identical values (float64), and to the
// float32 rounding of them.

#include "fuzz_target.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/npy.hpp>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <functional>
#include <numeric>
#include <optional>
#include <sstream>
#include <string>

LRFT_FUZZ_TARGET(npy_fuzzer) {
  namespace core = lrft::core;
  const auto bytes = lrft::fuzz::as_text(data, size);
  std::optional<core::NpyHeader> parsed;
  try {
    parsed = core::parse_npy_header(bytes, "fuzz.npy");
  } catch (const core::FileError&) {
  }
  try {
    std::istringstream in{std::string(bytes)};
    const core::NpyHeader streamed = core::read_npy_header(in, "fuzz.npy");
    LRFT_FUZZ_CHECK(parsed.has_value());
    LRFT_FUZZ_CHECK(streamed.shape == parsed->shape && streamed.dtype == parsed->dtype &&
                    streamed.offset == parsed->offset && streamed.count == parsed->count &&
                    streamed.item == parsed->item);
    LRFT_FUZZ_CHECK(static_cast<std::size_t>(in.tellg()) == parsed->offset);
  } catch (const core::FileError&) {
    LRFT_FUZZ_CHECK(!parsed.has_value());
  }
  core::NpyArray array;
  try {
    array = core::parse_npy(bytes, "fuzz.npy");
  } catch (const core::FileError&) {
    return 0;
  }
  const std::size_t count =
      std::accumulate(array.shape.begin(), array.shape.end(), std::size_t{1}, std::multiplies<>());
  LRFT_FUZZ_CHECK(array.data.size() == count);
  static const std::string kTypes[] = {"<f8", "<i8", "<u8", "<f4", "<i4",
                                       "<u4", "|b1", "|u1", "|i1"};
  LRFT_FUZZ_CHECK(std::find(std::begin(kTypes), std::end(kTypes), array.dtype) != std::end(kTypes));
  for (const bool as_float32 : {false, true}) {
    const std::string written = core::format_npy(array.shape, array.data, as_float32);
    core::NpyArray again;
    try {
      again = core::parse_npy(written, "written.npy");
    } catch (const core::FileError&) {
      LRFT_FUZZ_CHECK(!"format_npy wrote a file parse_npy refuses");
    }
    LRFT_FUZZ_CHECK(again.shape == array.shape);
    LRFT_FUZZ_CHECK(again.dtype == (as_float32 ? "<f4" : "<f8"));
    LRFT_FUZZ_CHECK(again.data.size() == array.data.size());
    for (std::size_t i = 0; i < count; ++i) {
      const double expected =
          as_float32 ? static_cast<double>(static_cast<float>(array.data[i])) : array.data[i];
      LRFT_FUZZ_CHECK(std::memcmp(&again.data[i], &expected, sizeof(double)) == 0 ||
                      (expected != expected && again.data[i] != again.data[i]));
    }
  }
  return 0;
}
