// Fuzz target: a whole FAST tokenizer directory, in memory: parse_hf_directory and
// FastTokenizer::from_hf_directory (read_hf_directory and FastTokenizer::load run them on the
// files' texts).
//
// Input: a flags byte, then the files' texts separated by NUL bytes: processor_config.json,
// tokenizer.json, tokenizer_config.json, special_tokens_map.json (a flag bit drops each of the
// last two, another drops a required one). Invariants: loading either succeeds or throws
// core::FileError, nothing else; a loaded tokenizer encodes a chunk of its declared shape (or
// 4 x the scale's width), and the ids it gives decode to a finite chunk of that shape (zeros
// on a failure), strictly wherever the chunk's code points lie in the alphabet (up to
// max_token) and the vocabulary has a token for every byte of them.

#include "fuzz_target.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/tokenizer/byte_level.hpp>
#include <lrft/tokenizer/detail/utf8.hpp>
#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/hf_io.hpp>

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

LRFT_FUZZ_TARGET(hf_directory_fuzzer) {
  namespace core = lrft::core;
  namespace tk = lrft::tokenizer;
  namespace fs = std::filesystem;
  if (size == 0) return 0;
  const std::uint8_t flags = data[0];
  const std::string_view rest = lrft::fuzz::as_text(data + 1, size - 1);
  std::array<std::string_view, 4> parts{};
  std::size_t at = 0;
  for (std::size_t i = 0; i < parts.size() && at <= rest.size(); ++i) {
    const std::size_t end = std::min(rest.find('\0', at), rest.size());
    parts[i] = rest.substr(at, end - at);
    at = end + 1;
  }
  // In memory: read_hf_directory and FastTokenizer::load are parse_hf_directory and
  // from_hf_directory around reading the files.
  auto text = [&](std::size_t i) -> std::optional<std::string_view> {
    if (i >= 2 && (flags & (1U << i)) == 0) return std::nullopt;
    if (i < 2 && (flags & 0xC0) == (i == 0 ? 0x40 : 0x80)) return std::nullopt;
    return parts[i];
  };
  const fs::path dir = "hf";
  std::optional<tk::FastTokenizer> tok;
  try {
    tok.emplace(tk::FastTokenizer::from_hf_directory(
        tk::parse_hf_directory({text(0), text(1), text(2), text(3)}, dir), dir));
  } catch (const core::FileError&) {
    return 0;
  }
  const auto declared = tok->shape();
  const core::ChunkShape shape{
      declared.horizon > 0 && declared.horizon <= 16 ? declared.horizon : 4,
      tok->scale().size() > 1                 ? static_cast<core::Index>(tok->scale().size())
      : declared.dim > 0 && declared.dim <= 8 ? declared.dim
                                              : 2};
  core::ActionChunk chunk(shape.horizon, shape.dim);
  for (core::Index i = 0; i < chunk.size(); ++i)
    chunk.data()[i] = static_cast<double>(i % 5) * 0.1 - 0.2;
  tk::FastTokenizer::Scratch scratch;
  core::TokenIds ids;
  if (auto r = tok->encode_into(chunk, ids, scratch); r) {
    // encode drops, as Hugging Face does, a character whose byte the vocabulary has no token
    // for (a directory found by this target: chr(0)'s token replaced by another), and encodes
    // a coefficient above max_token, which a strict decode refuses (out_of_alphabet; found with
    // a vocabulary whose run of single-character tokens is chr(0) alone, so that max_token =
    // min_token). Where the chunk's code points (scratch.codes) lie in the alphabet and every
    // byte of them has its token, the ids must decode strictly to the chunk's shape.
    bool representable = true;
    std::string utf8;
    std::string token;
    const auto top = tok->max_token();
    for (const char32_t code : scratch.codes) {
      if (top && static_cast<std::int64_t>(code) > *top - tok->min_token()) representable = false;
      utf8.clear();
      tk::detail::append_utf8(code, utf8);
      for (const char byte : utf8) {
        token.clear();
        tk::detail::append_utf8(tk::byte_to_char(static_cast<std::uint8_t>(byte)), token);
        if (!tok->bpe().token_to_id(token)) representable = false;
      }
    }
    core::ActionChunk back;
    const auto d = tok->decode_into(ids, shape, back, scratch);
    LRFT_FUZZ_CHECK(d.has_value() || !representable);
    LRFT_FUZZ_CHECK(back.rows() == shape.horizon && back.cols() == shape.dim && back.allFinite());
  }
  return 0;
}
