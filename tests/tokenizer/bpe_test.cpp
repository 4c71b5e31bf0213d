// Unit tests of BpeTokenizer: loading tokenizer.json (and every way it can be wrong), encoding
// by merge rank with Hugging Face's quirks, decoding, saving.

#include "support/bpe_json.hpp"
#include "support/process.hpp"

#include <lrft/core/json_io.hpp>
#include <lrft/tokenizer/bpe.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <functional>
#include <string>
#include <vector>

namespace {

using lrft::core::FileError;
using lrft::core::TokenIds;
using lrft::testing_support::byte_level_bpe_json;
using lrft::tokenizer::BpeTokenizer;
using nlohmann::json;

json vocab_of(const std::vector<std::string>& tokens) {
  json v = json::object();
  for (std::size_t i = 0; i < tokens.size(); ++i) v[tokens[i]] = i;
  return v;
}

// Vocabulary a b c ab bc abc; merges "a b" (rank 0), "b c", "ab c".
json abc_document() {
  return byte_level_bpe_json(
      vocab_of({"a", "b", "c", "ab", "bc", "abc", "Ġ", "Ġa"}),
      json::array({json::array({"a", "b"}), "b c", json::array({"ab", "c"}), "Ġ a"}));
}

TEST(Bpe, EncodesByMergeRank) {
  const auto tok = BpeTokenizer::from_json(abc_document(), "abc.json");
  EXPECT_EQ(tok.vocab_size(), 8u);
  EXPECT_EQ(tok.encode("abc"), (TokenIds{5}));  // a b -> ab first (rank 0), then ab c
  EXPECT_EQ(tok.encode("bc"), (TokenIds{4}));
  EXPECT_EQ(tok.encode("cab"), (TokenIds{2, 3}));
  // "Ġabc": a b (rank 0) beats Ġ a (rank 3), then ab c; Ġ abc is no merge.
  EXPECT_EQ(tok.encode("abc abc"), (TokenIds{5, 6, 5}));
  EXPECT_EQ(tok.token_to_id("ab"), 3);
  EXPECT_FALSE(tok.token_to_id("zz").has_value());
  EXPECT_EQ(tok.id_to_token(5), "abc");
}

TEST(Bpe, RepeatedPairsMergeLeftToRight) {
  // "aaa" with the single merge a a: the left pair merges first, leaving "aa a".
  const auto tok = BpeTokenizer::from_json(
      byte_level_bpe_json(vocab_of({"a", "aa"}), json::array({"a a"})), "aa.json");
  EXPECT_EQ(tok.encode("aaa"), (TokenIds{1, 0}));
  EXPECT_EQ(tok.encode("aaaa"), (TokenIds{1, 1}));
  EXPECT_EQ(tok.encode("aaaaa"), (TokenIds{1, 1, 0}));
}

TEST(Bpe, CharactersMissingFromTheVocabularyAreDroppedWithoutUnk) {
  const auto tok = BpeTokenizer::from_json(abc_document(), "abc.json");
  EXPECT_EQ(tok.encode("axc"), (TokenIds{0, 2}));
  EXPECT_EQ(tok.encode("xyz"), TokenIds{});
  EXPECT_EQ(tok.encode(""), TokenIds{});
}

TEST(Bpe, UnkTokenFusedOrNot) {
  json doc = byte_level_bpe_json(vocab_of({"<unk>", "a", "b"}), json::array());
  doc["model"]["unk_token"] = "<unk>";
  const auto plain = BpeTokenizer::from_json(doc, "unk.json");
  EXPECT_EQ(plain.encode("accb"), (TokenIds{1, 0, 0, 2}));
  doc["model"]["fuse_unk"] = true;
  const auto fused = BpeTokenizer::from_json(doc, "unk.json");
  EXPECT_EQ(fused.encode("accb"), (TokenIds{1, 0, 2}));
}

TEST(Bpe, ByteFallbackUsesTheByteTokensOfTheCharacter) {
  // "Ġ" is U+0120, UTF-8 C4 A0: a space falls back to <0xC4> <0xA0>.
  json doc = byte_level_bpe_json(vocab_of({"<unk>", "<0xC4>", "<0xA0>", "a"}), json::array());
  doc["model"]["unk_token"] = "<unk>";
  doc["model"]["byte_fallback"] = true;
  const auto tok = BpeTokenizer::from_json(doc, "fallback.json");
  EXPECT_EQ(tok.encode("a a"), (TokenIds{3, 1, 2, 3}));
  EXPECT_EQ(tok.encode("b"), (TokenIds{0}));
}

TEST(Bpe, IgnoreMergesTakesAWholeWordFromTheVocabulary) {
  json doc = byte_level_bpe_json(vocab_of({"a", "b", "c", "ab", "abc", "bc"}),
                                 json::array({"a b", "b c"}));
  EXPECT_EQ(BpeTokenizer::from_json(doc, "x.json").encode("abc"), (TokenIds{3, 2}));
  doc["model"]["ignore_merges"] = true;
  EXPECT_EQ(BpeTokenizer::from_json(doc, "x.json").encode("abc"), (TokenIds{4}));
}

TEST(Bpe, LaterDuplicateMergeWins) {
  // "b c" listed before and after "a b": its later rank (2) makes "a b" win on "abc".
  json doc = byte_level_bpe_json(vocab_of({"a", "b", "c", "ab", "bc"}),
                                 json::array({"b c", "a b", "b c"}));
  const auto tok = BpeTokenizer::from_json(doc, "dup.json");
  EXPECT_EQ(tok.encode("abc"), (TokenIds{3, 2}));
  EXPECT_EQ(tok.merges().size(), 2u);
  EXPECT_EQ(tok.merges()[0], (std::pair<std::string, std::string>{"a", "b"}));
}

TEST(Bpe, DecodeBytesAndDecode) {
  const auto tok = BpeTokenizer::from_json(abc_document(), "abc.json");
  std::string bytes;
  ASSERT_TRUE(tok.decode_bytes(TokenIds{5, 6, 5}, bytes));
  EXPECT_EQ(bytes, "abc abc");
  const auto bad = tok.decode_bytes(TokenIds{1, 8}, bytes);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, lrft::core::Errc::id_out_of_range);
  EXPECT_NE(bad.error().message.find("position 1"), std::string::npos);
  EXPECT_NE(bad.error().message.find("8"), std::string::npos);
  EXPECT_FALSE(tok.decode_bytes(TokenIds{-1}, bytes));
  // Bytes that are not UTF-8 come back as they are from decode_bytes, lossy from decode.
  json doc = byte_level_bpe_json(vocab_of({"Ã", "a"}), json::array());  // "Ã" is byte 0xC3
  const auto lone = BpeTokenizer::from_json(doc, "lone.json");
  ASSERT_TRUE(lone.decode_bytes(TokenIds{0, 1}, bytes));
  EXPECT_EQ(bytes,
            "\xC3"
            "a");
  EXPECT_EQ(lone.decode(TokenIds{0, 1}).value(),
            "\xEF\xBF\xBD"
            "a");
}

TEST(Bpe, EncodeReusesScratchWithoutGrowing) {
  const auto tok = BpeTokenizer::from_json(abc_document(), "abc.json");
  BpeTokenizer::Scratch scratch;
  TokenIds out;
  tok.encode("abc abc cab bca", out, scratch);
  const auto capacity = scratch.symbols.capacity();
  const auto* data = out.data();
  for (int i = 0; i < 100; ++i) tok.encode("abc abc cab bca", out, scratch);
  EXPECT_EQ(scratch.symbols.capacity(), capacity);
  EXPECT_EQ(out.data(), data);
  EXPECT_EQ(out, tok.encode("abc abc cab bca"));
}

TEST(Bpe, SaveAndLoadRoundTrip) {
  lrft::testing_support::TempDir dir;
  auto doc = abc_document();
  doc["model"]["unk_token"] = "a";
  doc["post_processor"] = doc["pre_tokenizer"];
  const auto tok = BpeTokenizer::from_json(doc, "abc.json");
  tok.save(dir / "tokenizer.json");
  const auto back = BpeTokenizer::load(dir / "tokenizer.json");
  EXPECT_EQ(back.vocab(), tok.vocab());
  EXPECT_EQ(back.merges(), tok.merges());
  EXPECT_EQ(back.options().unk_token, std::optional<std::string>("a"));
  EXPECT_TRUE(back.options().byte_level_post_processor);
  EXPECT_EQ(back.encode("abc xab"), tok.encode("abc xab"));
}

TEST(Bpe, FromVocabAndMergesChecksAgreement) {
  const std::vector<std::pair<std::string, std::string>> merges = {{"a", "b"}};
  const auto tok = BpeTokenizer::from_vocab_and_merges({"a", "b", "ab"}, merges);
  EXPECT_EQ(tok.encode("ab"), (TokenIds{2}));
  EXPECT_THROW((void)BpeTokenizer::from_vocab_and_merges({"a", "b"}, merges),
               lrft::core::InvalidArgument);
  EXPECT_THROW((void)BpeTokenizer::from_vocab_and_merges({"a", "a"}, {}),
               lrft::core::InvalidArgument);
}

TEST(Bpe, CharacterStartsAsItsTokenOnlyWhenNoNeighbourCanTakeItsBytesFirst) {
  // U+00E9 is UTF-8 C3 A9, byte-level characters U+00C3 "\u00c3" and U+00A9 "\u00a9".
  const std::string lead = "\u00c3";
  const std::string cont = "\u00a9";
  const std::vector<std::string> vocab = {lead, cont, lead + cont, cont + lead};
  const TokenIds expect_chars = {2, 2};
  const TokenIds expect_outward = {0, 3, 1};
  {
    // Inside the character first: "\u00e9\u00e9" is two character tokens.
    const std::vector<std::pair<std::string, std::string>> merges = {{lead, cont}, {cont, lead}};
    const auto tok = BpeTokenizer::from_vocab_and_merges(vocab, merges);
    EXPECT_EQ(tok.character_token(U'\u00e9'), lrft::core::TokenId{2});
    EXPECT_EQ(tok.encode("\u00e9\u00e9"), expect_chars);
  }
  {
    // Across the two characters first (C3 [A9 C3] A9), so the character's bytes must not be
    // merged up front: the result keeps the middle merge.
    const std::vector<std::pair<std::string, std::string>> merges = {{cont, lead}, {lead, cont}};
    const auto tok = BpeTokenizer::from_vocab_and_merges(vocab, merges);
    EXPECT_EQ(tok.character_token(U'\u00e9'), std::nullopt);
    EXPECT_EQ(tok.encode("\u00e9\u00e9"), expect_outward);
    EXPECT_EQ(tok.encode("\u00e9"), (TokenIds{2}));
  }
  {
    // In a word long enough for the whole-word passes, which skip the ranks that take a lone
    // lead byte only when no character left one behind: here U+00E9's bytes have no merge, so
    // each stays two symbols, and rank 0 (a, C3) must go before rank 1 (b, a).
    const std::vector<std::string> letters = {"a", "b", lead, cont, "a" + lead, "ba"};
    const std::vector<std::pair<std::string, std::string>> merges = {{"a", lead}, {"b", "a"}};
    const auto tok = BpeTokenizer::from_vocab_and_merges(letters, merges);
    ASSERT_TRUE(tok.monotone_merges());
    std::string text;
    TokenIds expected;
    for (int i = 0; i < 6; ++i) {
      text += "ba\u00e9";  // b a C3 A9: one pre-token of 24 symbols
      expected.insert(expected.end(), {1, 4, 3});
    }
    EXPECT_EQ(tok.encode(text), expected);
  }
  // ASCII characters are their byte's token; a character with an unknown byte has none.
  const auto tok = BpeTokenizer::from_vocab_and_merges(
      {"a", "b", "ab"}, std::vector<std::pair<std::string, std::string>>{{"a", "b"}});
  EXPECT_EQ(tok.character_token(U'a'), lrft::core::TokenId{0});
  EXPECT_EQ(tok.character_token(U'c'), std::nullopt);
  EXPECT_EQ(tok.character_token(U'\u00e9'), std::nullopt);
  EXPECT_EQ(tok.character_token(U'\U0001F600'), std::nullopt);
}

// Expects from_json to throw a FileError naming `field`, and from_json_text of the document's
// text, on one line or indented, the same error.
void expect_file_error(const json& doc, const std::string& field) {
  std::string message;
  try {
    (void)BpeTokenizer::from_json(doc, "bad.json");
    ADD_FAILURE() << "no error for field " << field;
  } catch (const FileError& e) {
    EXPECT_EQ(e.file(), "bad.json");
    EXPECT_EQ(e.field(), field) << e.what();
    message = e.what();
  }
  for (const int indent : {-1, 2}) {
    try {
      (void)BpeTokenizer::from_json_text(doc.dump(indent), "bad.json");
      ADD_FAILURE() << "no error from the text for field " << field;
    } catch (const FileError& e) {
      EXPECT_EQ(e.what(), message);
    }
  }
}

TEST(Bpe, BadDocumentsGiveFileErrorsNamingTheField) {
  const json good = abc_document();
  const auto with = [&](const std::function<void(json&)>& change) {
    json doc = good;
    change(doc);
    return doc;
  };
  expect_file_error(json::array(), "");
  expect_file_error(with([](json& d) { d.erase("model"); }), "model");
  expect_file_error(with([](json& d) { d["model"] = 3; }), "model");
  expect_file_error(with([](json& d) { d["model"]["type"] = "WordPiece"; }), "model.type");
  expect_file_error(with([](json& d) { d["model"].erase("type"); }), "model.type");
  expect_file_error(with([](json& d) { d["model"].erase("vocab"); }), "model.vocab");
  expect_file_error(with([](json& d) { d["model"].erase("merges"); }), "model.merges");
  expect_file_error(with([](json& d) { d["model"]["vocab"] = json::array(); }), "model.vocab");
  expect_file_error(with([](json& d) { d["model"]["merges"] = "a b"; }), "model.merges");
  expect_file_error(with([](json& d) { d["model"]["vocab"]["a"] = "zero"; }), "model.vocab[\"a\"]");
  expect_file_error(with([](json& d) { d["model"]["vocab"]["a"] = 1.5; }), "model.vocab[\"a\"]");
  expect_file_error(with([](json& d) { d["model"]["vocab"]["a"] = 1; }),
                    "model.vocab[\"b\"]");  // duplicate id
  expect_file_error(with([](json& d) { d["model"]["vocab"]["a"] = 99; }),
                    "model.vocab[\"a\"]");  // not dense
  expect_file_error(with([](json& d) { d["model"]["vocab"]["a"] = -1; }), "model.vocab[\"a\"]");
  expect_file_error(with([](json& d) { d["model"]["merges"].push_back("a z"); }),
                    "model.merges[4]");
  expect_file_error(with([](json& d) { d["model"]["merges"].push_back("c a"); }),
                    "model.merges[4]");  // no "ca"
  expect_file_error(with([](json& d) { d["model"]["merges"].push_back("a b c"); }),
                    "model.merges[4]");
  expect_file_error(with([](json& d) { d["model"]["merges"].push_back("ab"); }), "model.merges[4]");
  expect_file_error(with([](json& d) { d["model"]["merges"].push_back(json::array({"a"})); }),
                    "model.merges[4]");
  expect_file_error(with([](json& d) { d["model"]["merges"].push_back(7); }), "model.merges[4]");
  expect_file_error(with([](json& d) { d["model"]["dropout"] = 0.1; }), "model.dropout");
  expect_file_error(with([](json& d) { d["model"]["dropout"] = "x"; }), "model.dropout");
  expect_file_error(with([](json& d) { d["model"]["unk_token"] = "<unk>"; }), "model.unk_token");
  expect_file_error(with([](json& d) { d["model"]["unk_token"] = 5; }), "model.unk_token");
  expect_file_error(with([](json& d) { d["model"]["continuing_subword_prefix"] = "##"; }),
                    "model.continuing_subword_prefix");
  expect_file_error(with([](json& d) { d["model"]["end_of_word_suffix"] = "</w>"; }),
                    "model.end_of_word_suffix");
  expect_file_error(with([](json& d) { d["model"]["fuse_unk"] = "yes"; }), "model.fuse_unk");
  expect_file_error(with([](json& d) { d["normalizer"] = json{{"type", "NFC"}}; }), "normalizer");
  expect_file_error(with([](json& d) { d["truncation"] = json{{"max_length", 3}}; }), "truncation");
  expect_file_error(with([](json& d) { d["padding"] = json::object(); }), "padding");
  expect_file_error(with([](json& d) {
                      d["added_tokens"] = json::array({json{{"id", 0}}});
                    }),
                    "added_tokens");
  expect_file_error(with([](json& d) { d["added_tokens"] = 1; }), "added_tokens");
  expect_file_error(with([](json& d) { d["pre_tokenizer"] = nullptr; }), "pre_tokenizer");
  expect_file_error(with([](json& d) { d.erase("pre_tokenizer"); }), "pre_tokenizer");
  expect_file_error(with([](json& d) { d["pre_tokenizer"]["type"] = "Whitespace"; }),
                    "pre_tokenizer.type");
  expect_file_error(with([](json& d) { d["pre_tokenizer"].erase("add_prefix_space"); }),
                    "pre_tokenizer.add_prefix_space");
  expect_file_error(with([](json& d) { d["pre_tokenizer"]["use_regex"] = 1; }),
                    "pre_tokenizer.use_regex");
  expect_file_error(with([](json& d) {
                      d["pre_tokenizer"] =
                          json{{"type", "Sequence"},
                               {"pretokenizers", json::array({json{{"type", "Digits"}}})}};
                    }),
                    "pre_tokenizer.pretokenizers[0].type");
  expect_file_error(
      with([](json& d) {
        d["pre_tokenizer"] = json{{"type", "Sequence"}, {"pretokenizers", json::array()}};
      }),
      "pre_tokenizer.pretokenizers");
  expect_file_error(with([](json& d) { d["decoder"] = nullptr; }), "decoder");
  expect_file_error(with([](json& d) { d["decoder"]["type"] = "WordPiece"; }), "decoder.type");
  expect_file_error(with([](json& d) {
                      d["post_processor"] = json{{"type", "BertProcessing"}};
                    }),
                    "post_processor.type");
  expect_file_error(with([](json& d) { d["version"] = 1; }), "version");
}

TEST(Bpe, TruncatedAndMissingFilesGiveFileErrors) {
  lrft::testing_support::TempDir dir;
  const std::string text = abc_document().dump();
  lrft::testing_support::write_file(dir / "cut.json", text.substr(0, text.size() / 2));
  EXPECT_THROW((void)BpeTokenizer::load(dir / "cut.json"), FileError);
  lrft::testing_support::write_file(dir / "empty.json", "");
  EXPECT_THROW((void)BpeTokenizer::load(dir / "empty.json"), FileError);
  EXPECT_THROW((void)BpeTokenizer::load(dir / "missing.json"), FileError);
  try {
    (void)BpeTokenizer::load(dir / "cut.json");
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.json"), std::string::npos);
  }
}

TEST(Bpe, AcceptsEmptyPrefixAndSuffixAndZeroDropout) {
  json doc = abc_document();
  doc["model"]["continuing_subword_prefix"] = "";
  doc["model"]["end_of_word_suffix"] = "";
  doc["model"]["dropout"] = 0.0;
  EXPECT_EQ(BpeTokenizer::from_json(doc, "x.json").encode("abc"), (TokenIds{5}));
}

}  // namespace
