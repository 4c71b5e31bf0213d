// parse_action_text: NORA's `<robot_action_k>` completion text -> action-token ids, in strict
// and lenient mode, on typical text and on each edge case its file comment names.
#include "lrft/reward/action_text.hpp"

#include <gtest/gtest.h>

#include <string>
#include <string_view>

namespace lrft::reward {
namespace {

using core::TokenIds;

TokenIds strict_ids(std::string_view text) {
  return parse_action_text(text, true);
}
TokenIds lenient_ids(std::string_view text) {
  return parse_action_text(text, false);
}

TEST(ActionText, TokensGiveTheirIdsInOrder) {
  EXPECT_EQ(strict_ids("<robot_action_12><robot_action_7>"), (TokenIds{12, 7}));
  EXPECT_EQ(lenient_ids("<robot_action_12><robot_action_7>"), (TokenIds{12, 7}));
  EXPECT_EQ(strict_ids("<robot_action_0>"), (TokenIds{0}));
  EXPECT_EQ(strict_ids("<robot_action_5><robot_action_5><robot_action_1023>"),
            (TokenIds{5, 5, 1023}));
  std::string text;
  for (const int k : {3, 0, 2047, 151665})
    text += std::string(action_token_prefix) + std::to_string(k) + ">";
  EXPECT_EQ(strict_ids(text), (TokenIds{3, 0, 2047, 151665}));
}

TEST(ActionText, WhitespaceOutsideTokensIsIgnored) {
  EXPECT_EQ(strict_ids(" \t<robot_action_1>\n<robot_action_2> \r\f\v"), (TokenIds{1, 2}));
  EXPECT_EQ(lenient_ids("  <robot_action_1>   <robot_action_2>\n"), (TokenIds{1, 2}));
}

TEST(ActionText, EmptyAndWhitespaceOnlyTextGiveNoId) {
  EXPECT_TRUE(strict_ids("").empty());
  EXPECT_TRUE(lenient_ids("").empty());
  EXPECT_TRUE(strict_ids(" \n\t\r\f\v ").empty());
  EXPECT_TRUE(lenient_ids(" \n\t\r\f\v ").empty());
}

TEST(ActionText, StrictGivesOneMinusOnePerRunOfOtherTextLenientSkipsIt) {
  EXPECT_EQ(strict_ids("<robot_action_1> and then <robot_action_2>x"), (TokenIds{1, -1, 2, -1}));
  EXPECT_EQ(lenient_ids("<robot_action_1> and then <robot_action_2>x"), (TokenIds{1, 2}));
  // Whitespace does not split a run; only a token does.
  EXPECT_EQ(strict_ids("hello world\nagain"), (TokenIds{-1}));
  EXPECT_TRUE(lenient_ids("hello world\nagain").empty());
  EXPECT_EQ(strict_ids("Action: <robot_action_4>|<robot_action_5> |"),
            (TokenIds{-1, 4, -1, 5, -1}));
  EXPECT_EQ(lenient_ids("Action: <robot_action_4>|<robot_action_5> |"), (TokenIds{4, 5}));
}

TEST(ActionText, CutOffAndMalformedTokensAreOtherText) {
  // A completion cut at the length limit in the middle of a token.
  EXPECT_EQ(strict_ids("<robot_action_1><robot_action_12"), (TokenIds{1, -1}));
  EXPECT_EQ(lenient_ids("<robot_action_1><robot_action_12"), (TokenIds{1}));
  EXPECT_EQ(strict_ids("<robot_action_3><robot_act"), (TokenIds{3, -1}));
  for (const std::string_view text :
       {"<robot_action_", "<robot_action_>", "<robot_action_ 3>", "<robot_action_3 >",
        "<robot_action_-3>", "<robot_action_+3>", "<robot_action_3x>", "<ROBOT_ACTION_3>",
        "<robot_action3>", "robot_action_3>", "<robot_action_3", "<robot_action_0x1f>"}) {
    EXPECT_EQ(strict_ids(text), (TokenIds{-1})) << text;
    EXPECT_TRUE(lenient_ids(text).empty()) << text;
  }
  // A token may start right after a broken one.
  EXPECT_EQ(strict_ids("<robot_action_<robot_action_3>"), (TokenIds{-1, 3}));
  EXPECT_EQ(strict_ids("<robot_action_12<robot_action_3>"), (TokenIds{-1, 3}));
  EXPECT_EQ(strict_ids("<<robot_action_3>>"), (TokenIds{-1, 3, -1}));
  EXPECT_EQ(lenient_ids("<<robot_action_3>>"), (TokenIds{3}));
}

TEST(ActionText, LeadingZerosAreDecimal) {
  EXPECT_EQ(strict_ids("<robot_action_007>"), (TokenIds{7}));
  EXPECT_EQ(strict_ids("<robot_action_00>"), (TokenIds{0}));
  // More than ten digits, the value still small.
  EXPECT_EQ(strict_ids("<robot_action_000000000000000000012>"), (TokenIds{12}));
  EXPECT_EQ(strict_ids("<robot_action_00000000002147483647>"), (TokenIds{2147483647}));
}

TEST(ActionText, KAboveTheIdRangeGivesMinusOneInBothModes) {
  EXPECT_EQ(strict_ids("<robot_action_2147483647>"), (TokenIds{2147483647}));
  for (const std::string_view text :
       {"<robot_action_2147483648>", "<robot_action_4294967296>", "<robot_action_9999999999>",
        // Eleven digits and more: the same -1, not other text (once read as other text, which
        // lenient mode skipped while it kept the -1 of a ten-digit k).
        "<robot_action_99999999999>", "<robot_action_21474836470>",
        "<robot_action_1234567890123456789012345678901234567890>",
        "<robot_action_0000000002147483648>"}) {
    EXPECT_EQ(strict_ids(text), (TokenIds{-1})) << text;
    EXPECT_EQ(lenient_ids(text), (TokenIds{-1})) << text;
  }
  // An overflow's -1 ends a run of other text, and lenient mode keeps it.
  EXPECT_EQ(strict_ids("x<robot_action_2147483648>y"), (TokenIds{-1, -1, -1}));
  EXPECT_EQ(lenient_ids("x<robot_action_2147483648>y"), (TokenIds{-1}));
  EXPECT_EQ(lenient_ids("<robot_action_1><robot_action_99999999999><robot_action_2>"),
            (TokenIds{1, -1, 2}));
}

TEST(ActionText, NonAsciiBytesAreOtherText) {
  // A no-break space (U+00A0) is not whitespace here.
  EXPECT_EQ(strict_ids("<robot_action_1>\xC2\xA0<robot_action_2>"), (TokenIds{1, -1, 2}));
  EXPECT_EQ(lenient_ids("<robot_action_1>\xC2\xA0<robot_action_2>"), (TokenIds{1, 2}));
  // Invalid UTF-8, and ARABIC-INDIC DIGIT THREE (U+0663) in place of an ASCII digit.
  EXPECT_EQ(strict_ids("\xFF\xFE<robot_action_9>\x80"), (TokenIds{-1, 9, -1}));
  EXPECT_EQ(strict_ids("<robot_action_\xD9\xA3>"), (TokenIds{-1}));
  EXPECT_TRUE(lenient_ids("<robot_action_\xD9\xA3>").empty());
  // A NUL byte is other text, not the end.
  using namespace std::string_view_literals;
  EXPECT_EQ(strict_ids("<robot_action_1>\0<robot_action_2>"sv), (TokenIds{1, -1, 2}));
}

TEST(ActionText, ReadsOnlyTheViewItIsGiven) {
  const std::string text = "<robot_action_12>";
  const std::string_view cut = std::string_view(text).substr(0, text.size() - 1);
  EXPECT_EQ(strict_ids(cut), (TokenIds{-1}));
  EXPECT_EQ(strict_ids(std::string_view(text).substr(1)), (TokenIds{-1}));
  EXPECT_EQ(strict_ids(text), (TokenIds{12}));
}

}  // namespace
}  // namespace lrft::reward
