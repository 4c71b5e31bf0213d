// Fuzz target: the policy checkpoint (examples/policy/checkpoint.hpp), which the trainer reads
// for its mid-stage and per-unit checkpoints (with the tokenizer fingerprint), read in memory by
// parse_checkpoint (load_checkpoint runs it on the file's bytes; save_checkpoint writes what
// format_checkpoint makes).
//
// Input: a mode byte, then
//  - mode 0: the rest is the whole file; mode 1: the rest is the body, given the magic line and
//    its correct checksum line;
//  - mode 2, 3: a valid checkpoint of a tiny policy (shape and optimizer from the next bytes) is
//    saved, then edited: mode 2 replaces its JSON header line by the rest (keeping the payload),
//    mode 3 overwrites bytes of it at the offsets the rest names; the checksum line is refreshed
//    unless the mode byte's bit 7 is set.
// Invariants: parsing (float32 and float64, with and without the expected fingerprint) either
// succeeds or throws core::FileError, nothing else; an unedited checkpoint loads; a loaded one
// has finite parameters of its layout's size, as many words as its config's word_vocab, moments
// of the same size when it has an optimizer, and round-trips through format_checkpoint.

#include "fuzz_target.hpp"

#include "policy/checkpoint.hpp"

#include <lrft/core/errors.hpp>

#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace policy_checkpoint_fuzzer_detail {

namespace policy = lrft::examples::policy;

std::string with_checksum(std::string_view body) {
  return "lrft-policy-checkpoint 1\nfnv1a64 " + policy::fingerprint(body) + "\n" +
         std::string(body);
}

template <typename Scalar>
void load_and_check(std::string_view file, bool must_load) {
  namespace core = lrft::core;
  for (const std::string_view expected : {std::string_view(), std::string_view("0123abcd")}) {
    policy::Checkpoint<Scalar> c;
    try {
      c = policy::parse_checkpoint<Scalar>(file, "policy.ckpt", expected);
    } catch (const core::FileError&) {
      LRFT_FUZZ_CHECK(!must_load || !expected.empty());
      continue;
    }
    const policy::ParameterLayout layout(c.config);
    LRFT_FUZZ_CHECK(c.parameters.size() == layout.size);
    LRFT_FUZZ_CHECK(c.parameters.allFinite());
    LRFT_FUZZ_CHECK(static_cast<core::Index>(c.words.size()) == c.config.word_vocab);
    LRFT_FUZZ_CHECK(expected.empty() || c.tokenizer_fingerprint == expected);
    if (c.optimizer_options) {
      LRFT_FUZZ_CHECK(c.first_moment.size() == layout.size);
      LRFT_FUZZ_CHECK(c.second_moment.size() == layout.size);
    }
    if (!expected.empty()) continue;
    const auto p = c.policy();
    std::optional<policy::AdamW<Scalar>> opt;
    if (c.optimizer_options) opt.emplace(c.optimizer());
    const auto again = policy::parse_checkpoint<Scalar>(
        policy::format_checkpoint(p, opt ? &*opt : nullptr, c.tokenizer_fingerprint, c.words,
                                  c.metadata),
        "policy-again.ckpt");
    LRFT_FUZZ_CHECK(again.config == c.config);
    LRFT_FUZZ_CHECK(again.parameters == c.parameters);
    LRFT_FUZZ_CHECK(again.metadata == c.metadata);
    LRFT_FUZZ_CHECK(again.optimizer_step == c.optimizer_step);
  }
}

}  // namespace policy_checkpoint_fuzzer_detail

LRFT_FUZZ_TARGET(policy_checkpoint_fuzzer) {
  using namespace policy_checkpoint_fuzzer_detail;
  if (size == 0) return 0;
  const std::uint8_t mode = data[0];
  std::size_t at = 1;
  auto next = [&]() -> std::uint8_t { return at < size ? data[at++] : 0; };
  std::string file;
  bool must_load = false;
  switch (mode % 4) {
    case 0:
      file = std::string(lrft::fuzz::as_text(data + 1, size - 1));
      break;
    case 1:
      file = with_checksum(lrft::fuzz::as_text(data + 1, size - 1));
      break;
    default: {
      policy::PolicyConfig config;
      config.action_vocab = 1 + next() % 6;
      config.word_vocab = 2 + next() % 3;
      config.state_dim = 1 + next() % 3;
      config.state_tokens = 1;
      config.max_words = next() % 3;
      config.context = config.state_tokens + config.max_words + 2 + next() % 3;
      config.heads = 1 + next() % 2;
      config.d_model = config.heads * (1 + next() % 3);
      config.layers = 1;
      config.d_ff = 1 + next() % 4;
      const policy::TransformerPolicy<float> p(config, next());
      std::vector<std::string> words = {"<pad>", "<unk>"};
      for (lrft::core::Index w = 2; w < config.word_vocab; ++w)
        words.push_back("w" + std::to_string(w));
      const auto vocabulary = policy::WordVocabulary::from_words(words);
      std::optional<policy::AdamW<float>> opt;
      if (next() & 1) opt.emplace(p.parameter_count(), policy::AdamWOptions{});
      file = policy::format_checkpoint(p, opt ? &*opt : nullptr, "0123abcd", vocabulary,
                                       {{"step", 3}});
      const std::size_t line2 = file.find('\n', file.find('\n') + 1);
      std::string body = file.substr(line2 + 1);
      if (mode % 4 == 2) {
        const std::size_t header_end = body.find('\n');
        std::string header(lrft::fuzz::as_text(data + at, size - at));
        if (header.empty()) {
          must_load = true;
        } else {
          body = header + body.substr(header_end);
        }
      } else {
        must_load = at >= size;
        while (at + 2 < size && !body.empty()) {
          const std::size_t offset = (static_cast<std::size_t>(next()) << 8 | next()) % body.size();
          body[offset] = static_cast<char>(next());
        }
      }
      if (mode & 0x80) {
        file = file.substr(0, line2 + 1) + body;
        must_load = false;
      } else {
        file = with_checksum(body);
      }
      break;
    }
  }
  load_and_check<float>(file, must_load);
  load_and_check<double>(file, false);
  return 0;
}
