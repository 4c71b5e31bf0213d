// detail::scan_tokenizer_json, which reads tokenizer.json's vocabulary and merges from the text
// without a JSON document: it takes the layouts lrft and Hugging Face write (keys sorted or in
// Hugging Face's order, raw UTF-8 or \u escapes, merges as pairs or "left right" lines) to the
// full reader's tables, and it leaves to the full reader every text where the two could differ,
// so that from_json_text (what load and FastTokenizer::load use) loads what from_json loads and
// throws the same messages.

#include "support/bpe_json.hpp"
#include "tokenizer/support_bpe.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/json_io.hpp>
#include <lrft/tokenizer/bpe.hpp>
#include <lrft/tokenizer/bpe_trainer.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <optional>
#include <random>
#include <string>
#include <vector>

namespace {

using lrft::core::FileError;
using lrft::tokenizer::BpeTokenizer;
using lrft::tokenizer::detail::scan_tokenizer_json;
using nlohmann::json;

// What a reader made of a text: the tokenizer's document, or the error's message.
struct Outcome {
  std::optional<json> tokenizer;
  std::string error;
  bool operator==(const Outcome&) const = default;
};

Outcome full_reader(const std::string& text) {
  try {
    return {BpeTokenizer::from_json(lrft::core::parse_json(text, "t.json"), "t.json").to_json(),
            ""};
  } catch (const FileError& e) {
    return {std::nullopt, e.what()};
  }
}

Outcome text_reader(const std::string& text) {
  try {
    return {BpeTokenizer::from_json_text(text, "t.json").to_json(), ""};
  } catch (const FileError& e) {
    return {std::nullopt, e.what()};
  }
}

bool scans(const std::string& text) {
  return scan_tokenizer_json(text, "t.json").has_value();
}

// `tok`'s tokenizer.json laid out as Hugging Face writes it: its keys in Hugging Face's order,
// the merges as "left right" lines after a "#version" line (tokenizers before 0.20 wrote one).
std::string hugging_face_layout(const BpeTokenizer& tok, int indent) {
  const json doc = tok.to_json();
  nlohmann::ordered_json model;
  for (const char* key : {"type", "dropout", "unk_token", "continuing_subword_prefix",
                          "end_of_word_suffix", "fuse_unk", "byte_fallback", "ignore_merges"})
    model[key] = doc["model"][key];
  nlohmann::ordered_json vocab = nlohmann::ordered_json::object();
  for (std::size_t i = 0; i < tok.vocab_size(); ++i) vocab[tok.vocab()[i]] = i;
  model["vocab"] = vocab;
  nlohmann::ordered_json merges = nlohmann::ordered_json::array({"#version: 0.2"});
  for (const auto& [left, right] : tok.merges()) merges.push_back(left + " " + right);
  model["merges"] = merges;
  nlohmann::ordered_json top;
  for (const char* key : {"version", "truncation", "padding", "added_tokens", "normalizer",
                          "pre_tokenizer", "post_processor", "decoder"})
    top[key] = doc[key];
  top["model"] = model;
  return top.dump(indent);
}

BpeTokenizer trained_tokenizer() {
  std::mt19937 rng(5);
  std::string corpus;
  for (int i = 0; i < 300; ++i)
    corpus += lrft::testing_support::mixed_text(rng, 24, 0x1F64F) + " \"x\\y\" " +
              lrft::testing_support::fast_like_text(rng, 12, 300, 40) + "\n";
  lrft::tokenizer::BpeTrainerOptions options;
  options.vocab_size = 600;
  return lrft::tokenizer::train_bpe(lrft::testing_support::lines_with_ending(corpus), options);
}

TEST(TokenizerJsonScan, TakesTheLayoutsLrftAndHuggingFaceWrite) {
  const BpeTokenizer tok = trained_tokenizer();
  ASSERT_GT(tok.merges().size(), 100u);
  const json doc = tok.to_json();
  const std::vector<std::string> texts = {
      doc.dump(2),                               // save(): keys sorted, the merges first
      doc.dump(),                                // one line
      doc.dump(-1, ' ', /*ensure_ascii=*/true),  // \u escapes, surrogate pairs
      doc.dump(1, '\t', true),                   // tabs
      hugging_face_layout(tok, 2),               // the vocabulary first, "left right" merges
      hugging_face_layout(tok, -1),
  };
  for (std::size_t i = 0; i < texts.size(); ++i) {
    SCOPED_TRACE("layout " + std::to_string(i));
    ASSERT_TRUE(scans(texts[i]));
    EXPECT_EQ(text_reader(texts[i]).tokenizer, doc);  // the scan's tables, as it takes the text
    EXPECT_EQ(full_reader(texts[i]).tokenizer, doc);
  }
}

// A small tokenizer.json in Hugging Face's layout, whose parts the cases below change.
std::string small_text() {
  return R"({"version": "1.0", "truncation": null, "padding": null, "added_tokens": [],
 "normalizer": null,
 "pre_tokenizer": {"type": "ByteLevel", "add_prefix_space": false, "trim_offsets": true,
                   "use_regex": true},
 "post_processor": null,
 "decoder": {"type": "ByteLevel", "add_prefix_space": true, "trim_offsets": true,
             "use_regex": true},
 "model": {"type": "BPE", "dropout": null, "unk_token": null, "fuse_unk": false,
           "byte_fallback": false, "ignore_merges": false,
           "vocab": {"a": 0, "b": 1, "ab": 2, "\"": 3, "a\"": 4, "\u0120": 5},
           "merges": ["a b", ["a", "\""]]}})";
}

// `text` with its first `from` replaced by `to`.
std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

TEST(TokenizerJsonScan, ReadsEscapesWhitespaceAndBothMergeForms) {
  const std::string base = small_text();
  const std::vector<std::string> texts = {
      base,
      replaced(base, R"("a": 0)", "\"\\u0061\"\t:\r\n0"),
      replaced(base, R"("ab": 2)", R"("\u0061\u0062": 2)"),
      replaced(base, R"("\u0120": 5)", "\"\xC4\xA0\": 5"),
      replaced(base, R"("a b")", R"("#version: 0.2", "a b")"),
      replaced(base, R"(["a", "\""])", R"("a \"")"),
      replaced(base, R"("\u0120": 5)", R"("\u0120": 5, "\/\b\f\n\r\t\ud83d\ude00": 6)"),
      replaced(replaced(base, R"("a b", )", ""), R"("ab": 2)", R"("ab": 2, "-": 6)"),
      replaced(base, R"("a": 0)", R"("a": -0)"),
      replaced(base, R"("merges": ["a b", ["a", "\""]])", R"("merges": [])"),
      base + "\n\t ",
  };
  for (const std::string& text : texts) {
    SCOPED_TRACE(text);
    EXPECT_TRUE(scans(text));
    const Outcome full = full_reader(text);
    EXPECT_TRUE(full.tokenizer.has_value()) << full.error;
    EXPECT_EQ(text_reader(text), full);
  }
}

TEST(TokenizerJsonScan, LeavesToTheFullReaderWhatItMustDecide) {
  const std::string base = small_text();
  // Each loads or fails in the full reader; the scan declines, and from_json_text does what the
  // full reader does.
  const std::vector<std::string> texts = {
      // accepted by the full reader
      replaced(base, R"("a": 0,)", R"("a": 0, "a": 0,)"),  // a key twice: the last is kept
      replaced(base, R"("a": 0,)", R"("a": 3, "a": 0,)"),
      replaced(base, R"("a": 0)", R"("a": 0.0)"),  // an integral float
      replaced(base, R"("b": 1)", R"("b": 1e0)"),
      "\xEF\xBB\xBF" + base,                                   // a byte order mark
      replaced(base, R"("model")", R"("mod\u0065l")"),         // an escaped key
      replaced(base, R"("model")", R"("model": 7, "model")"),  // the last model is kept
      replaced(base, R"("vocab")", R"("vocab": 7, "vocab")"),
      replaced(base, R"("merges": ["a b", ["a", "\""]])",
               R"("merges": ["a b"], "merges": ["a b", ["a", "\""]])"),
      replaced(base, R"("model": {)", R"("model": {"vocab": {}, )"),
      // refused by the full reader, with its message
      replaced(base, R"("b": 1)", R"("b": 7)"),  // a gap
      replaced(base, R"("b": 1)", R"("b": -1)"),
      replaced(base, R"("b": 1)", R"("b": 2147483647)"),
      replaced(base, R"("b": 1)", R"("b": 99999999999999999999)"),
      replaced(base, R"("b": 1)", R"("b": 0)"),  // an id twice
      replaced(base, R"("b": 1)", R"("b": "1")"),
      replaced(base, R"("a b")", R"("a c")"),  // not in the vocabulary
      replaced(base, R"("a b")", R"("a b c")"),
      replaced(base, R"("a b")", R"("ab")"),
      replaced(base, R"(["a", "\""])", R"(["a", "\"", "b"])"),
      replaced(base, R"(["a", "\""])", R"(["a", 3])"),
      replaced(base, R"("a b")", R"("b a")"),  // no "ba"
      replaced(base, R"("unk_token": null)", R"("unk_token": "<unk>")"),
      replaced(base, R"("type": "BPE")", R"("type": "WordPiece")"),
      replaced(base, R"("decoder": {"type": "ByteLevel")", R"("decoder": {"type": "Strip")"),
      replaced(base, R"("normalizer": null)", R"("normalizer": {"type": "NFC"})"),
      replaced(base, R"("a": 0)", "\"a\x01\": 0"),     // a control character
      replaced(base, R"("a": 0)", "\"a\xFF\": 0"),     // not UTF-8
      replaced(base, R"("a": 0)", R"("a\ud800": 0)"),  // a lone surrogate
      replaced(base, R"("a": 0)", R"("a\q": 0)"),
      replaced(base, R"("vocab": {)", R"("vocab": [)"),
      replaced(base, R"("merges": [)", R"("merges": {)"),
      replaced(base, R"("merges")", R"("merged")"),
      replaced(base, R"("vocab")", R"("vocabulary")"),
      replaced(base, R"("padding": null)", R"("padding": nul)"),
      replaced(base, R"("padding": null)", R"("padding": [1, 2)"),
      replaced(base, R"(, "padding": null)", R"(, "padding": null,)"),
      base + " x",
      base + "}",
      base.substr(0, base.size() / 2),
      "",
      "{}",
      "[]",
      "null",
  };
  for (const std::string& text : texts) {
    SCOPED_TRACE(text);
    EXPECT_FALSE(scans(text));
    EXPECT_EQ(text_reader(text), full_reader(text));
  }
}

TEST(TokenizerJsonScan, RandomEditsReadAsTheFullReaderReadsThem) {
  const std::string base = small_text();
  const std::string alphabet = "{}[]\",:\\ u0123abf-.e\n\xC4\xA0\x01#";
  std::mt19937 rng(11);
  int loaded = 0;
  int scanned = 0;
  constexpr int kCases = 20000;
  for (int i = 0; i < kCases; ++i) {
    std::string text = base;
    for (int k = std::uniform_int_distribution<int>(1, 3)(rng); k > 0; --k) {
      const auto at = std::uniform_int_distribution<std::size_t>(0, text.size() - 1)(rng);
      const char c = alphabet[rng() % alphabet.size()];
      switch (rng() % 3) {
        case 0:
          text.insert(at, 1, c);
          break;
        case 1:
          text.erase(at, 1);
          break;
        default:
          text[at] = c;
      }
    }
    const Outcome full = full_reader(text);
    const bool took = scans(text);
    ASSERT_TRUE(!took || full.tokenizer.has_value()) << text;
    ASSERT_EQ(text_reader(text), full) << text;
    loaded += full.tokenizer.has_value();
    scanned += took;
  }
  // Edits the scan takes, ones it leaves to the full reader that loads them (few: the cases
  // above name them), and ones that do not load are all there.
  std::printf("%d edits: %d scanned, %d more loaded by the full reader, %d refused\n", kCases,
              scanned, loaded - scanned, kCases - loaded);
  EXPECT_GT(scanned, kCases / 20);
  EXPECT_GT(loaded - scanned, 0);
  EXPECT_GT(kCases - loaded, kCases / 2);
}

}  // namespace
