// libFuzzer target: tokenizer.json loading. Any input must either load (and then encode and
// decode without crashing) or throw lrft::core::FileError; nothing else may escape.

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/tokenizer/bpe.hpp>

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const auto doc = lrft::core::parse_json(text, "fuzz.json");
    const auto tok = lrft::tokenizer::BpeTokenizer::from_json(doc, "fuzz.json");
    lrft::tokenizer::BpeTokenizer::Scratch scratch;
    lrft::core::TokenIds ids;
    tok.encode(text.substr(0, 256), ids, scratch);
    std::string bytes;
    if (!tok.decode_bytes(ids, bytes)) __builtin_trap();
    const lrft::core::TokenId probe[] = {0, -1, static_cast<lrft::core::TokenId>(tok.vocab_size())};
    if (tok.decode_bytes(probe, bytes)) __builtin_trap();
    (void)tok.to_json().dump();
  } catch (const lrft::core::FileError&) {
  }
  return 0;
}
