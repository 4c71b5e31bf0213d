// Unit tests of the ByteLevel pre-tokenizer, the byte <-> character map and the UTF-8 helpers.

#include "tokenizer/support_bpe.hpp"

#include <lrft/tokenizer/byte_level.hpp>
#include <lrft/tokenizer/detail/unicode_tables.hpp>

#include <gtest/gtest.h>

#include <set>
#include <string>
#include <vector>

namespace {

using lrft::testing_support::utf8;
using lrft::tokenizer::byte_to_char;
using lrft::tokenizer::ByteLevelOptions;
using lrft::tokenizer::char_class;
using lrft::tokenizer::char_to_byte;
using lrft::tokenizer::CharClass;
using lrft::tokenizer::pre_tokenize;
using Pieces = std::vector<std::string>;

TEST(ByteLevel, ByteMapIsABijectionOntoPrintableCharacters) {
  std::set<char32_t> seen;
  for (int b = 0; b < 256; ++b) {
    const char32_t c = byte_to_char(static_cast<std::uint8_t>(b));
    EXPECT_TRUE(seen.insert(c).second) << b;
    ASSERT_TRUE(char_to_byte(c).has_value());
    EXPECT_EQ(*char_to_byte(c), b);
    EXPECT_LE(c, 0x143u);
  }
  // GPT-2's bytes_to_unicode: printable bytes map to themselves, the others from U+0100 up.
  EXPECT_EQ(byte_to_char('a'), U'a');
  EXPECT_EQ(byte_to_char(0), 0x100u);
  EXPECT_EQ(byte_to_char(' '), 0x120u);   // "Ġ"
  EXPECT_EQ(byte_to_char('\n'), 0x10Au);  // "Ċ"
  EXPECT_EQ(byte_to_char(0xAD), 0x143u);  // the soft hyphen is the last one
  EXPECT_FALSE(char_to_byte(U' ').has_value());
  EXPECT_FALSE(char_to_byte(0x144).has_value());
  EXPECT_FALSE(char_to_byte(0x10FFFF).has_value());
}

TEST(ByteLevel, CharacterClassesFollowUnicode16) {
  EXPECT_EQ(char_class(U'a'), CharClass::letter);
  EXPECT_EQ(char_class(0x4E2D), CharClass::letter);  // CJK
  EXPECT_EQ(char_class(0x1C89), CharClass::letter);  // new in Unicode 16.0
  EXPECT_EQ(char_class(U'7'), CharClass::number);
  EXPECT_EQ(char_class(0x0661), CharClass::number);  // Arabic-Indic one
  EXPECT_EQ(char_class(0x2155), CharClass::number);  // vulgar fraction, No
  EXPECT_EQ(char_class(U' '), CharClass::space);
  EXPECT_EQ(char_class(0x85), CharClass::space);
  EXPECT_EQ(char_class(0xA0), CharClass::space);
  EXPECT_EQ(char_class(0x3000), CharClass::space);
  EXPECT_EQ(char_class(0x1C), CharClass::other);  // information separator: not White_Space
  EXPECT_EQ(char_class(U'!'), CharClass::other);
  EXPECT_EQ(char_class(0xD800), CharClass::other);
  EXPECT_EQ(char_class(0x110000), CharClass::other);
  EXPECT_EQ(char_class(0x10FFFF), CharClass::other);
  EXPECT_EQ(char_class(0x20000), CharClass::letter);
  EXPECT_STREQ(lrft::tokenizer::detail::kUnicodeTablesVersion, "16.0.0");
}

TEST(ByteLevel, TablesAreSortedAndDisjoint) {
  const auto& ranges = lrft::tokenizer::detail::kClassRanges;
  for (std::size_t i = 0; i < std::size(ranges); ++i) {
    EXPECT_LE(ranges[i].first, ranges[i].last);
    EXPECT_GE(ranges[i].klass, 1);
    EXPECT_LE(ranges[i].klass, 3);
    if (i > 0) {
      EXPECT_LT(ranges[i - 1].last, ranges[i].first);
    }
  }
}

TEST(ByteLevel, SplitsLikeTheGpt2Regex) {
  EXPECT_EQ(
      pre_tokenize("Hello my friend, how is your day going?"),
      (Pieces{"Hello", "Ġmy", "Ġfriend", ",", "Ġhow", "Ġis", "Ġyour", "Ġday", "Ġgoing", "?"}));
  // A whitespace run gives up its last space to the next word; at the end it stays whole.
  EXPECT_EQ(pre_tokenize("Hello there       dear"), (Pieces{"Hello", "Ġthere", "ĠĠĠĠĠĠ", "Ġdear"}));
  EXPECT_EQ(pre_tokenize("a  "), (Pieces{"a", "ĠĠ"}));
  EXPECT_EQ(pre_tokenize("Hello there\nHello there"),
            (Pieces{"Hello", "Ġthere", "Ċ", "Hello", "Ġthere"}));
  EXPECT_EQ(pre_tokenize("x\t\ty"), (Pieces{"x", "ĉ", "ĉ", "y"}));
  EXPECT_EQ(pre_tokenize("a\n b"), (Pieces{"a", "Ċ", "Ġb"}));
  // Contractions are lower-case only; a failed one leaves the apostrophe to punctuation.
  EXPECT_EQ(pre_tokenize("ab's 'S"), (Pieces{"ab", "'s", "Ġ'", "S"}));
  EXPECT_EQ(pre_tokenize("we'll they're I've ''s"),
            (Pieces{"we", "'ll", "Ġthey", "'re", "ĠI", "'ve", "Ġ''", "s"}));
  EXPECT_EQ(pre_tokenize("x 12ab !!?"), (Pieces{"x", "Ġ12", "ab", "Ġ!!?"}));
  EXPECT_EQ(pre_tokenize("i\u2B62j"), (Pieces{"i", "âŃ¢", "j"}));
  EXPECT_EQ(pre_tokenize(""), Pieces{});
}

TEST(ByteLevel, OptionsPrefixSpaceAndNoRegex) {
  const ByteLevelOptions prefix{true, true, true};
  EXPECT_EQ(pre_tokenize("Hello", prefix), (Pieces{"ĠHello"}));
  EXPECT_EQ(pre_tokenize(" Hello", prefix), (Pieces{"ĠHello"}));
  EXPECT_EQ(pre_tokenize("", prefix), Pieces{});
  const ByteLevelOptions whole{false, true, false};
  EXPECT_EQ(pre_tokenize("Hello my friend", whole), (Pieces{"HelloĠmyĠfriend"}));
}

TEST(ByteLevel, InvalidUtf8ReadsAsReplacementCharacters) {
  // "\xE0\xA0" is a truncated 3-byte sequence: one U+FFFD; a lone continuation byte: another.
  EXPECT_EQ(pre_tokenize("a\xE0\xA0"
                         "b\x80"),
            (Pieces{"a", "ï¿½", "b", "ï¿½"}));
  std::vector<char32_t> cps;
  lrft::tokenizer::detail::decode_utf8("\xF0\x9F\x98\x80\xED\xA0\x80\xC0\xAF", cps);
  EXPECT_EQ(cps, (std::vector<char32_t>{0x1F600, 0xFFFD, 0xFFFD, 0xFFFD, 0xFFFD, 0xFFFD}));
  EXPECT_TRUE(lrft::tokenizer::detail::is_valid_utf8("caf\xC3\xA9 \xEF\xBF\xBD"));
  EXPECT_FALSE(lrft::tokenizer::detail::is_valid_utf8("\xC3"));
}

TEST(ByteLevel, DecoderMapsCharactersBackToBytes) {
  std::string bytes;
  lrft::tokenizer::append_byte_level_decoded("Ġhello", bytes);
  lrft::tokenizer::append_byte_level_decoded("Ċ", bytes);
  EXPECT_EQ(bytes, " hello\n");
  // A token with a character outside the 256 contributes its own UTF-8 bytes.
  bytes.clear();
  lrft::tokenizer::append_byte_level_decoded("a\u4E2D", bytes);
  EXPECT_EQ(bytes, "a\u4E2D");
  // Every code point round-trips through pieces and the decoder.
  for (char32_t cp = 0; cp < 0x3000; cp += 7) {
    const std::string text = "x" + utf8(cp) + " y";
    std::string back;
    for (const auto& piece : pre_tokenize(text))
      lrft::tokenizer::append_byte_level_decoded(piece, back);
    EXPECT_EQ(back, text) << static_cast<std::uint32_t>(cp);
  }
}

}  // namespace
