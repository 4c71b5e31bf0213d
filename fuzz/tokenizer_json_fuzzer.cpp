// Fuzz target: tokenizer.json (BpeTokenizer::from_json of the parsed text, and from_json_text,
// which scans the text without a document where it can). Any input either loads or throws
// core::FileError, nothing else, and the two readers agree: both load the same tokenizer, or
// both throw the same message; where the scan (detail::scan_tokenizer_json) takes the text, the
// full reader loads it too. A loaded tokenizer encodes text to ids that decode, refuses ids
// outside its vocabulary, and survives its own writer: to_json read back encodes the same text
// to the same ids.

#include "fuzz_target.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/tokenizer/bpe.hpp>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

LRFT_FUZZ_TARGET(tokenizer_json_fuzzer) {
  namespace core = lrft::core;
  using lrft::tokenizer::BpeTokenizer;
  const std::string_view text = lrft::fuzz::as_text(data, size);
  std::optional<BpeTokenizer> tok;
  std::string full_error;
  try {
    tok.emplace(BpeTokenizer::from_json(core::parse_json(text, "fuzz.json"), "fuzz.json"));
  } catch (const core::FileError& e) {
    full_error = e.what();
  }
  const bool scanned = lrft::tokenizer::detail::scan_tokenizer_json(text, "fuzz.json").has_value();
  LRFT_FUZZ_CHECK(!scanned || tok.has_value());
  try {
    const auto fast = BpeTokenizer::from_json_text(text, "fuzz.json");
    LRFT_FUZZ_CHECK(tok.has_value() && fast.to_json() == tok->to_json());
  } catch (const core::FileError& e) {
    LRFT_FUZZ_CHECK(!tok.has_value() && full_error == e.what());
  }
  if (!tok) return 0;
  BpeTokenizer::Scratch scratch;
  core::TokenIds ids;
  const std::string_view sample = text.substr(0, 256);
  tok->encode(sample, ids, scratch);
  std::string bytes;
  LRFT_FUZZ_CHECK(tok->decode_bytes(ids, bytes));
  for (const auto id : ids)
    LRFT_FUZZ_CHECK(id >= 0 && static_cast<std::size_t>(id) < tok->vocab_size());
  const core::TokenId probe[] = {0, -1, static_cast<core::TokenId>(tok->vocab_size())};
  LRFT_FUZZ_CHECK(!tok->decode_bytes(probe, bytes));

  const auto written = tok->to_json();
  try {
    const auto again = BpeTokenizer::from_json(written, "written.json");
    LRFT_FUZZ_CHECK(again.vocab_size() == tok->vocab_size());
    core::TokenIds ids_again;
    again.encode(sample, ids_again, scratch);
    LRFT_FUZZ_CHECK(ids_again == ids);
  } catch (const core::FileError&) {
    LRFT_FUZZ_CHECK(!"a tokenizer's own tokenizer.json does not load");
  }
  return 0;
}
