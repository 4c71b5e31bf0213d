// Differential tests of the ByteLevel pre-tokenizer, the BPE tokenizer and the BPE trainer
// against Hugging Face tokenizers (the npm package `tokenizers`, run through node).

#include "support/process.hpp"
#include "tokenizer/support_bpe.hpp"

#include <lrft/core/json_io.hpp>
#include <lrft/tokenizer/bpe.hpp>
#include <lrft/tokenizer/bpe_trainer.hpp>
#include <lrft/tokenizer/byte_level.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

namespace {

using lrft::testing_support::fast_like_text;
using lrft::testing_support::lines_with_ending;
using lrft::testing_support::mixed_text;
using lrft::testing_support::run_node;
using lrft::testing_support::TempDir;
using lrft::testing_support::utf8;
using lrft::tokenizer::BpeTokenizer;
using lrft::tokenizer::BpeTrainerOptions;
using lrft::tokenizer::ByteLevelOptions;
using nlohmann::json;

constexpr const char* kPreTokenizeJs = R"JS(
const t = require("tokenizers");
const input = JSON.parse(require("fs").readFileSync(0, "utf8"));
const out = input.groups.map((g) => {
  const p = t.byteLevelPreTokenizer(g.add_prefix_space, g.use_regex);
  return g.texts.map((s) => p.preTokenizeString(s).map((x) => x[0]));
});
process.stdout.write(JSON.stringify(out));
)JS";

constexpr const char* kEncodeJs = R"JS(
const { Tokenizer } = require("tokenizers");
(async () => {
  const input = JSON.parse(require("fs").readFileSync(0, "utf8"));
  const out = [];
  for (const file of input.files) {
    const tok = Tokenizer.fromFile(file);
    const ids = [];
    const decoded = [];
    for (const s of input.texts) {
      const e = await tok.encode(s);
      const i = e.getIds();
      ids.push(i);
      decoded.push(await tok.decode(i, false));
    }
    out.push({ ids, decoded });
  }
  process.stdout.write(JSON.stringify(out));
})().catch((e) => { console.error(e); process.exit(1); });
)JS";

std::vector<std::vector<std::string>> hf_pre_tokenize(const std::vector<std::string>& texts,
                                                      const ByteLevelOptions& options) {
  const json input{{"groups", json::array({json{{"add_prefix_space", options.add_prefix_space},
                                                {"use_regex", options.use_regex},
                                                {"texts", texts}}})}};
  const std::string out = run_node(kPreTokenizeJs, input.dump());
  return json::parse(out).at(0).get<std::vector<std::vector<std::string>>>();
}

void expect_same_pre_tokens(const std::vector<std::string>& texts,
                            const ByteLevelOptions& options) {
  const auto expected = hf_pre_tokenize(texts, options);
  ASSERT_EQ(expected.size(), texts.size());
  int failures = 0;
  for (std::size_t i = 0; i < texts.size() && failures < 10; ++i) {
    const auto got = lrft::tokenizer::pre_tokenize(texts[i], options);
    if (got != expected[i]) {
      ++failures;
      ADD_FAILURE() << "text " << json(texts[i]).dump() << ": lrft " << json(got).dump()
                    << ", Hugging Face " << json(expected[i]).dump();
    }
  }
}

std::vector<std::string> contexts(char32_t cp) {
  const std::string c = utf8(cp);
  return {c,
          "a" + c,
          c + "a",
          " " + c,
          c + " ",
          "1" + c,
          c + "1",
          c + c,
          "'" + c,
          c + "'s",
          " " + c + c + " ",
          "\n" + c,
          c + "\n\n",
          "x " + c + "  y",
          "!" + c + "!",
          c + "\u00e9\u00e9",
          "  " + c + "  "};
}

TEST(ByteLevelReference, EveryCodePointBelow3000InManyContextsMatches) {
  std::vector<std::string> texts;
  for (char32_t cp = 0; cp < 0x3000; ++cp) {
    for (auto& t : contexts(cp)) texts.push_back(std::move(t));
  }
  expect_same_pre_tokens(texts, {});
}

TEST(ByteLevelReference, SampledHigherCodePointsMatch) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::uint32_t> any(0x3000, 0x10FFFF);
  std::vector<std::string> texts;
  for (int i = 0; i < 4000; ++i) {
    char32_t cp = any(rng);
    if (cp >= 0xD800 && cp <= 0xDFFF) continue;
    for (auto& t : contexts(cp)) texts.push_back(std::move(t));
  }
  expect_same_pre_tokens(texts, {});
}

TEST(ByteLevelReference, RandomTextsMatchWithEveryOption) {
  std::mt19937 rng(11);
  std::vector<std::string> texts = {
      "", " ", "  ", "Hello world", " Hello", "you're I'M we'll 'll ''s"};
  for (int i = 0; i < 1500; ++i) texts.push_back(mixed_text(rng, 1 + i % 40, 0x10FFFF));
  for (const bool prefix : {false, true}) {
    for (const bool regex : {true, false}) {
      SCOPED_TRACE(std::string("add_prefix_space ") + (prefix ? "true" : "false") + ", use_regex " +
                   (regex ? "true" : "false"));
      expect_same_pre_tokens(texts, ByteLevelOptions{prefix, true, regex});
    }
  }
}

// Encodes `texts` with HF from each file and compares ids and decoded text with lrft.
void expect_same_encoding(const std::vector<std::filesystem::path>& files,
                          const std::vector<std::string>& texts) {
  std::vector<std::string> names;
  for (const auto& f : files) names.push_back(f.string());
  const json input{{"files", names}, {"texts", texts}};
  const json all = json::parse(run_node(kEncodeJs, input.dump()));
  ASSERT_EQ(all.size(), files.size());
  for (std::size_t f = 0; f < files.size(); ++f) {
    SCOPED_TRACE(files[f].filename().string());
    const BpeTokenizer tok = BpeTokenizer::load(files[f]);
    // Loaded by the scan, not by the full reader that would stand in for it.
    const std::string text = lrft::core::read_file(files[f]);
    const auto scanned = lrft::tokenizer::detail::scan_tokenizer_json(text, "t.json");
    ASSERT_TRUE(scanned.has_value());
    EXPECT_EQ(BpeTokenizer::from_json(lrft::core::parse_json(text, "t.json"), "t.json").to_json(),
              tok.to_json());
    const auto ids = all[f].at("ids").get<std::vector<std::vector<lrft::core::TokenId>>>();
    const auto decoded = all[f].at("decoded").get<std::vector<std::string>>();
    ASSERT_EQ(ids.size(), texts.size());
    BpeTokenizer::Scratch scratch;
    lrft::core::TokenIds got;
    int failures = 0;
    for (std::size_t i = 0; i < texts.size() && failures < 10; ++i) {
      tok.encode(texts[i], got, scratch);
      if (got != ids[i]) {
        ++failures;
        ADD_FAILURE() << "text " << json(texts[i]).dump() << ": lrft " << json(got).dump()
                      << ", Hugging Face " << json(ids[i]).dump();
        continue;
      }
      const auto text = tok.decode(got);
      ASSERT_TRUE(text.has_value());
      if (*text != decoded[i]) {
        ++failures;
        ADD_FAILURE() << "decode of " << json(got).dump() << ": lrft " << json(*text).dump()
                      << ", Hugging Face " << json(decoded[i]).dump();
      }
    }
  }
}

// Trains with HF's defaults on `corpus` (one sequence a line) and returns HF's tokenizer.json.
std::filesystem::path hf_train(const TempDir& dir, const std::string& corpus,
                               const ByteLevelOptions& options) {
  const auto corpus_file = dir / "corpus.txt";
  lrft::testing_support::write_file(corpus_file, corpus);
  const auto out = dir / "hf_trained.json";
  const json input{{"corpus", corpus_file.string()},
                   {"out", out.string()},
                   {"add_prefix_space", options.add_prefix_space},
                   {"use_regex", options.use_regex}};
  run_node(lrft::testing_support::kHfTrainBpeJs, input.dump());
  return out;
}

std::string fast_corpus(std::mt19937& rng, int chunks, int length, int center, int span) {
  std::string corpus;
  for (int i = 0; i < chunks; ++i) {
    std::string text = fast_like_text(rng, length, center, span);
    // One chunk a line: a line feed inside a chunk would split it in HF's train(files).
    for (char& ch : text) {
      if (ch == '\n') ch = '\x0b';
    }
    corpus += text + "\n";
  }
  return corpus;
}

void expect_same_training(const std::string& corpus, const ByteLevelOptions& options) {
  TempDir dir;
  const auto hf_file = hf_train(dir, corpus, options);
  const BpeTokenizer hf = BpeTokenizer::load(hf_file);
  BpeTrainerOptions trainer;
  trainer.byte_level = options;
  const auto lines = lines_with_ending(corpus);
  const BpeTokenizer ours = lrft::tokenizer::train_bpe(lines, trainer);
  ASSERT_EQ(ours.vocab_size(), hf.vocab_size());
  for (std::size_t i = 0; i < hf.vocab_size(); ++i) {
    ASSERT_EQ(ours.vocab()[i], hf.vocab()[i]) << "token id " << i;
  }
  const auto a = ours.merges();
  const auto b = hf.merges();
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i], b[i]) << "merge " << i;
  }
}

TEST(BpeTrainerReference, EnglishLikeCorpusGivesTheSameVocabularyAndMerges) {
  std::string corpus;
  const char* words[] = {"the",   "quick", "brown", "fox", "jumps",     "over",     "lazy",
                         "dog's", "we'll", "robot", "arm", "grasp",     "the",      "cup",
                         "123",   "4.5",   "!!",    "  ",  "caf\u00e9", "\u00fcber"};
  std::mt19937 rng(3);
  std::uniform_int_distribution<std::size_t> pick(0, std::size(words) - 1);
  for (int line = 0; line < 400; ++line) {
    for (int w = 0; w < 12; ++w)
      corpus += std::string(words[pick(rng)]) + (w % 5 == 4 ? "\t" : " ");
    corpus += "\n";
  }
  expect_same_training(corpus, {});
  expect_same_training(corpus, ByteLevelOptions{true, true, true});
}

TEST(BpeTrainerReference, FastLikeCorporaGiveTheSameVocabularyAndMerges) {
  std::mt19937 rng(5);
  expect_same_training(fast_corpus(rng, 200, 70, 354, 720), {});
  expect_same_training(fast_corpus(rng, 40, 400, 600, 1200), {});
  expect_same_training(fast_corpus(rng, 200, 40, 40, 120), ByteLevelOptions{false, true, false});
}

TEST(BpeTrainerReference, MixedRandomCorpusGivesTheSameVocabularyAndMerges) {
  std::mt19937 rng(9);
  std::string corpus;
  for (int i = 0; i < 300; ++i) corpus += mixed_text(rng, 30, 0x2FFF) + "\n";
  expect_same_training(corpus, {});
}

TEST(BpeReference, EncodeAndDecodeMatchOnAnHfTrainedTokenizer) {
  TempDir dir;
  std::mt19937 rng(13);
  const auto hf_file = hf_train(dir, fast_corpus(rng, 300, 70, 354, 720), {});
  std::vector<std::string> texts;
  for (int i = 0; i < 1500; ++i) texts.push_back(fast_like_text(rng, 70, 354, 800));
  for (int i = 0; i < 500; ++i) texts.push_back(fast_like_text(rng, 200, 354, 3000));
  for (int i = 0; i < 500; ++i) texts.push_back(mixed_text(rng, 1 + i % 50, 0x10FFFF));
  expect_same_encoding({hf_file}, texts);
}

TEST(BpeReference, EncodeAndDecodeMatchOnAnLrftTrainedTokenizerWithFastOptions) {
  TempDir dir;
  std::mt19937 rng(17);
  std::vector<std::string> corpus;
  for (int i = 0; i < 1000; ++i) corpus.push_back(fast_like_text(rng, 70, 354, 720));
  BpeTrainerOptions options;
  options.vocab_size = 1024;
  options.min_frequency = 2;
  options.max_token_length = 10000;
  for (char32_t c = 0; c < 720; ++c) options.initial_alphabet.push_back(c);
  const BpeTokenizer trained = lrft::tokenizer::train_bpe(corpus, options);
  EXPECT_EQ(trained.vocab_size(), 1024u);
  const auto file = dir / "tokenizer.json";
  trained.save(file);
  std::vector<std::string> texts(corpus.begin(), corpus.begin() + 1000);
  for (int i = 0; i < 1000; ++i) texts.push_back(fast_like_text(rng, 70, 354, 2000));
  for (int i = 0; i < 500; ++i) texts.push_back(mixed_text(rng, 1 + i % 50, 0x10FFFF));
  expect_same_encoding({file}, texts);
}

TEST(BpeReference, CharactersWhoseBytesCanMergeOutwardFirstMatch) {
  // The encoder starts a character from its token when no neighbour can take one of its bytes
  // first (context-free tokens, and two-byte characters checked against their neighbours).
  // Adversarial orders of an HF-trained FAST-like tokenizer's merges put merges of a
  // continuation byte with a following lead byte (across two characters) before the rest: all
  // of them, those of even continuation bytes into lead byte C5, and a random half. The orders
  // stay monotone (the moved merges' parts are single bytes); each must encode as HF does.
  TempDir dir;
  std::mt19937 rng(23);
  const auto hf_file = hf_train(dir, fast_corpus(rng, 300, 70, 354, 720), {});
  const json doc = lrft::core::read_json_file(hf_file);
  const BpeTokenizer original = BpeTokenizer::load(hf_file);
  const auto byte_of = [&](const std::string& token) -> int {
    const auto id = original.token_to_id(token);
    std::string bytes;
    if (!id || !original.decode_bytes(std::vector<lrft::core::TokenId>{*id}, bytes) ||
        bytes.size() != 1)
      return -1;
    return static_cast<std::uint8_t>(bytes[0]);
  };
  std::vector<std::filesystem::path> files = {hf_file};
  std::bernoulli_distribution coin(0.5);
  for (int variant = 0; variant < 3; ++variant) {
    json front = json::array();
    json rest = json::array();
    for (const auto& m : doc["model"]["merges"]) {
      const int a = byte_of(m[0]);
      const int b = byte_of(m[1]);
      bool outward = a >= 0x80 && a <= 0xBF && b >= 0xC0;
      if (variant == 1) outward = outward && a % 2 == 0 && b == 0xC5;
      if (variant == 2) outward = outward && coin(rng);
      (outward ? front : rest).push_back(m);
    }
    ASSERT_GT(front.size(), 0u);
    for (const auto& m : rest) front.push_back(m);
    json reordered = doc;
    reordered["model"]["merges"] = front;
    const auto file = dir / ("outward_first" + std::to_string(variant) + ".json");
    lrft::core::write_json_file(file, reordered);
    ASSERT_TRUE(BpeTokenizer::load(file).monotone_merges());
    files.push_back(file);
  }
  // A context-free token's bytes are its character's UTF-8.
  for (char32_t cp = 0; cp < 0x800; ++cp) {
    const auto token = original.character_token(cp);
    if (!token) continue;
    std::string bytes;
    std::string expected;
    lrft::tokenizer::detail::append_utf8(cp, expected);
    ASSERT_TRUE(original.decode_bytes(std::vector<lrft::core::TokenId>{*token}, bytes));
    EXPECT_EQ(bytes, expected) << "U+" << std::hex << static_cast<std::uint32_t>(cp);
  }
  std::vector<std::string> texts;
  for (int i = 0; i < 1000; ++i) texts.push_back(fast_like_text(rng, 70, 354, 800));
  for (int i = 0; i < 300; ++i) texts.push_back(mixed_text(rng, 1 + i % 50, 0x2FFF));
  expect_same_encoding(files, texts);
}

TEST(BpeReference, NonMonotoneMergeOrdersMatch) {
  // An HF-trained tokenizer with its merges reversed, shuffled, rotated, and with three merges of
  // multi-character tokens moved to the front: merges whose parts are made by later merges (or
  // never), so no whole-word passes and no character shortcuts; every merge goes through the
  // min-tree (a hand-made order that passes would get wrong is in fast_paths_test.cpp). Long
  // FAST-like words and mixed text; each order must encode as HF does.
  TempDir dir;
  std::mt19937 rng(29);
  const auto hf_file = hf_train(dir, fast_corpus(rng, 300, 120, 354, 200), {});
  const json doc = lrft::core::read_json_file(hf_file);
  std::vector<std::filesystem::path> files;
  for (int variant = 0; variant < 4; ++variant) {
    std::vector<json> merges(doc["model"]["merges"].begin(), doc["model"]["merges"].end());
    if (variant == 0) std::reverse(merges.begin(), merges.end());
    if (variant == 1) std::shuffle(merges.begin(), merges.end(), rng);
    if (variant == 2)
      std::rotate(merges.begin(), merges.begin() + static_cast<std::ptrdiff_t>(merges.size() / 3),
                  merges.end());
    if (variant == 3) {  // the first three merges of two multi-character tokens, to the front
      const auto characters = [](const json& part) {
        std::vector<char32_t> cps;
        lrft::tokenizer::detail::decode_utf8(part.get<std::string>(), cps);
        return cps.size();
      };
      int moved = 0;
      for (std::size_t k = 0; k < merges.size() && moved < 3; ++k) {
        if (characters(merges[k][0]) > 2 && characters(merges[k][1]) > 2) {
          std::rotate(merges.begin(), merges.begin() + static_cast<std::ptrdiff_t>(k),
                      merges.begin() + static_cast<std::ptrdiff_t>(k) + 1);
          ++moved;
        }
      }
      ASSERT_EQ(moved, 3);
    }
    json reordered = doc;
    reordered["model"]["merges"] = merges;
    const auto file = dir / ("non_monotone" + std::to_string(variant) + ".json");
    lrft::core::write_json_file(file, reordered);
    ASSERT_FALSE(BpeTokenizer::load(file).monotone_merges()) << "variant " << variant;
    files.push_back(file);
  }
  std::vector<std::string> texts;
  for (int i = 0; i < 300; ++i)
    texts.push_back(fast_like_text(rng, 1 + i * 3, 354, i % 2 == 0 ? 200 : 10));
  for (int i = 0; i < 200; ++i) texts.push_back(mixed_text(rng, 1 + i % 50, 0x2FFF));
  expect_same_encoding(files, texts);
}

TEST(BpeReference, OptionsAndMergeFormatsMatch) {
  // An HF-trained tokenizer rewritten with legacy "a b" merges, a Sequence pre-tokenizer, an unk
  // token (fused or not), byte fallback and ignore_merges; each must encode as HF does.
  TempDir dir;
  std::mt19937 rng(19);
  std::string corpus;
  for (int i = 0; i < 200; ++i) corpus += mixed_text(rng, 25, 0x7FF) + "\n";
  const auto hf_file = hf_train(dir, corpus, {});
  json base = lrft::core::read_json_file(hf_file);
  // Give it an unk token and the byte-fallback tokens of a few bytes. The corpus has no 4-byte
  // UTF-8, so the byte-level characters of lead bytes F0..F4 (U+00F0..U+00F4, UTF-8 C3 B0..C3 B4)
  // are unknown: F0 and F1 fall back to bytes, F2..F4 to the unk token.
  auto& vocab = base["model"]["vocab"];
  const auto add = [&](const std::string& token) {
    if (!vocab.contains(token)) vocab[token] = vocab.size();
  };
  add("<unk>");
  for (const char* code : {"<0xC3>", "<0xB0>", "<0xB1>", "<0xC4>", "<0xA0>"}) add(code);
  std::vector<std::string> texts;
  for (int i = 0; i < 300; ++i) texts.push_back(mixed_text(rng, 1 + i % 30, 0x10FFFF));
  int variant = 0;
  std::vector<std::filesystem::path> files;
  for (const bool legacy : {false, true}) {
    for (const bool unk : {false, true}) {
      for (const bool fuse : {false, true}) {
        for (const bool fallback : {false, true}) {
          for (const bool ignore : {false, true}) {
            if (!unk && fuse) continue;
            json doc = base;
            if (legacy) {
              json merges = json::array();
              bool any_space = false;
              for (const auto& m : doc["model"]["merges"]) {
                const std::string a = m[0];
                const std::string b = m[1];
                any_space = any_space || a.find(' ') != std::string::npos ||
                            b.find(' ') != std::string::npos;
                merges.push_back(a + " " + b);
              }
              ASSERT_FALSE(any_space);
              doc["model"]["merges"] = merges;
              doc["pre_tokenizer"] = json{{"type", "Sequence"},
                                          {"pretokenizers", json::array({doc["pre_tokenizer"]})}};
            }
            doc["model"]["unk_token"] = unk ? json("<unk>") : json(nullptr);
            doc["model"]["fuse_unk"] = fuse;
            doc["model"]["byte_fallback"] = fallback;
            doc["model"]["ignore_merges"] = ignore;
            const auto file = dir / ("variant" + std::to_string(variant++) + ".json");
            lrft::core::write_json_file(file, doc);
            files.push_back(file);
          }
        }
      }
    }
  }
  expect_same_encoding(files, texts);
}

}  // namespace
