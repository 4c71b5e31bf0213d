// libFuzzer target: FAST decoding of arbitrary token ids in every mode. Any input must give a
// Result (never a crash, an exception or undefined behaviour); decode_into and check must agree,
// a success must be a finite H x D chunk, and a failure must leave an all-zero chunk.

#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

namespace {

const lrft::tokenizer::FastTokenizer& tokenizer() {
  static const lrft::tokenizer::FastTokenizer tok = [] {
    lrft::core::Rng rng(1);
    std::vector<lrft::core::ActionChunk> chunks;
    for (int i = 0; i < 200; ++i) {
      lrft::core::ActionChunk c(6, 3);
      for (long k = 0; k < c.size(); ++k) c.data()[k] = rng.uniform(-1.0, 1.0);
      chunks.push_back(c);
    }
    return lrft::tokenizer::FastTokenizer::fit(chunks,
                                               lrft::tokenizer::FastFitOptions{.vocab_size = 400});
  }();
  return tok;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 3) return 0;
  const auto& tok = tokenizer();
  const auto mode = static_cast<lrft::tokenizer::DecodeMode>(data[0] % 4);
  const lrft::core::ChunkShape shape{1 + data[1] % 12, 1 + data[2] % 8};
  lrft::core::TokenIds ids;
  const auto vocab = static_cast<std::int32_t>(tok.vocab_size());
  for (std::size_t i = 3; i + 1 < size; i += 2) {
    std::uint16_t v;
    std::memcpy(&v, data + i, 2);
    // Mostly valid ids, some just outside the vocabulary on either side, a few extreme.
    const std::int32_t id = v == 0xFFFF   ? INT32_MAX
                            : v == 0xFFFE ? INT32_MIN
                                          : static_cast<std::int32_t>(v % (vocab + 8)) - 4;
    ids.push_back(id);
  }
  static lrft::tokenizer::FastTokenizer::Scratch scratch;
  static lrft::core::ActionChunk out;
  const lrft::tokenizer::DecodeOptions options{mode};
  const auto decoded = tok.decode_into(ids, shape, out, scratch, options);
  const auto checked = tok.check(ids, shape, scratch, options);
  if (decoded.has_value() != checked.has_value()) __builtin_trap();
  if (out.rows() != shape.horizon || out.cols() != shape.dim) __builtin_trap();
  if (decoded.has_value()) {
    if (!out.allFinite()) __builtin_trap();
  } else {
    if (checked.error().code != decoded.error().code) __builtin_trap();
    if (!out.isZero(0.0)) __builtin_trap();
  }
  std::vector<char32_t> codes;
  const std::string_view raw(reinterpret_cast<const char*>(data), size);
  (void)lrft::tokenizer::decode_utf8(raw, lrft::tokenizer::Utf8Errors::replace, codes);
  return 0;
}
