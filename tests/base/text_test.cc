// gps/base/text.h: the UTF-8 check at the edge and the excerpts error messages quote input with.

#include "gps/base/text.h"

#include <gtest/gtest.h>

#include <string>

namespace gps {
namespace {

TEST(FindTextFault, AcceptsUtf8TextWithTabsNewlinesAndABom) {
  EXPECT_TRUE(FindTextFault("").ok());
  EXPECT_TRUE(FindTextFault("name: café\n\tlabel: \"π ≈ 3.14 🚁\"\r\n").ok());
  EXPECT_TRUE(FindTextFault("\xEF\xBB\xBFname: x\n").ok());  // UTF-8 BOM (U+FEFF)
  EXPECT_TRUE(FindTextFault("\xF4\x8F\xBF\xBD").ok());       // U+10FFFD, the last printable
}

TEST(FindTextFault, NamesTheFirstOffendingByteAndItsLine) {
  // A Latin-1 é on line 3: byte 21 (1-based).
  const TextFault latin1 = FindTextFault("name: x\nseeds: 1\ncaf\xE9\n");
  EXPECT_EQ(latin1.byte, 21u);
  EXPECT_EQ(latin1.line, 3);
  EXPECT_EQ(latin1.why, "byte 0xe9 is not part of a valid UTF-8 sequence");
  // BOM-less UTF-16LE: its second byte is NUL.
  const TextFault utf16 = FindTextFault(std::string("n\0a\0", 4));
  EXPECT_EQ(utf16.byte, 2u);
  EXPECT_EQ(utf16.line, 1);
  EXPECT_NE(utf16.why.find("NUL"), std::string::npos) << utf16.why;
  // A UTF-16 BOM is not UTF-8 at all.
  EXPECT_EQ(FindTextFault("\xFF\xFEn\0").byte, 1u);
}

TEST(FindTextFault, RefusesMalformedSequencesAndControlCharacters) {
  for (const std::string& bad : {
           std::string("\xC0\xAF"),          // overlong '/'
           std::string("\xE0\x80\xAF"),      // overlong, 3 bytes
           std::string("\xED\xA0\x80"),      // surrogate U+D800
           std::string("\xF4\x90\x80\x80"),  // U+110000
           std::string("\xE2\x82"),          // truncated €
           std::string("\x80"),              // lone continuation byte
           std::string("\x01"),              // C0 control
           std::string("\x7F"),              // DEL
           std::string("\xC2\x80"),          // C1 control U+0080
           std::string("\xEF\xBF\xBE"),      // U+FFFE
       }) {
    const TextFault fault = FindTextFault("ok " + bad);
    EXPECT_EQ(fault.byte, 4u) << Excerpt(bad);
    EXPECT_FALSE(fault.why.empty());
  }
  EXPECT_TRUE(FindTextFault("\xC2\x85").ok());  // NEL is printable in YAML
}

TEST(IsUtf8, IsWellFormednessOnly) {
  EXPECT_TRUE(IsUtf8(std::string("a\0\x01\x7F", 4)));  // controls are UTF-8
  EXPECT_FALSE(IsUtf8("caf\xE9"));
  EXPECT_FALSE(IsUtf8("\xED\xA0\x80"));
}

TEST(EscapeMarkup, EscapesTheFiveMarkupCharactersAndReplacesWhatXmlForbids) {
  EXPECT_EQ(EscapeMarkup("a<b>&\"c'd"), "a&lt;b&gt;&amp;&quot;c&#39;d");
  EXPECT_EQ(EscapeMarkup("plain text"), "plain text");
  // A byte that is not UTF-8 and a control character XML 1.0 forbids become U+FFFD.
  EXPECT_EQ(EscapeMarkup(std::string("x\xFFy\x01", 4)), "x\xEF\xBF\xBDy\xEF\xBF\xBD");
}

TEST(Excerpt, EscapesControlsAndInvalidBytesAndStopsAtTheLimit) {
  EXPECT_EQ(Excerpt("plain"), "plain");
  EXPECT_EQ(Excerpt("a\nb\tc\\d"), "a\\nb\\tc\\\\d");
  EXPECT_EQ(Excerpt(std::string("\x01\xE9\0", 3)), "\\x01\\xe9\\x00");
  EXPECT_EQ(Excerpt("\xC2\x85"), "\\u0085");
  EXPECT_EQ(Excerpt("café π"), "café π");  // printable UTF-8 is kept
  EXPECT_EQ(Excerpt("abcdefgh", 5), "abcde...");
  EXPECT_EQ(Excerpt("abcde", 5), "abcde");
  // Whatever goes in, what comes out is short printable UTF-8.
  std::string garbage;
  for (int i = 0; i < 4096; ++i) garbage += static_cast<char>((i * 37 + 11) % 256);
  const std::string out = Excerpt(garbage);
  EXPECT_TRUE(FindTextFault(out).ok()) << out;
  EXPECT_LE(out.size(), 40u * 4 + 3);
}

TEST(ToUtf8, ReplacesWhatIsNotUtf8AndOnRequestTheControls) {
  EXPECT_EQ(ToUtf8("café <π>"), "café <π>");  // UTF-8 is kept as it is
  EXPECT_EQ(ToUtf8("w\xff\xfe"), "w\uFFFD\uFFFD");
  EXPECT_EQ(ToUtf8("\xc0\xaf|\xed\xa0\x80|\xf4\x90\x80\x80"),  // overlong, surrogate, > U+10FFFF
            "\uFFFD\uFFFD|\uFFFD\uFFFD\uFFFD|\uFFFD\uFFFD\uFFFD\uFFFD");
  EXPECT_EQ(ToUtf8(std::string("a\0b\x01\tc\n", 7)), std::string("a\0b\x01\tc\n", 7));
  EXPECT_EQ(ToUtf8(std::string("a\0b\x01\tc\n\xc2\x85", 9), /*printable=*/true),
            "a\uFFFDb\uFFFD\tc\n\uFFFD");
  std::string garbage;
  for (int i = 0; i < 4096; ++i) garbage += static_cast<char>((i * 37 + 11) % 256);
  EXPECT_TRUE(IsUtf8(ToUtf8(garbage)));
  EXPECT_TRUE(FindTextFault(ToUtf8(garbage, true)).ok());
}

}  // namespace
}  // namespace gps
