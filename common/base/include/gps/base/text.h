#pragma once

// Text that comes from outside the process (sweep files, peers' messages): the one check that it
// is UTF-8 (validated once, where it enters), and the one way error messages quote it (a short,
// escaped excerpt, so a line of garbage never reaches a terminal or a log whole).

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace gps {

/// Where and why a text is not printable UTF-8.
struct TextFault {
  std::size_t byte = 0;  ///< 1-based offset of the first offending byte (0: no fault)
  int line = 0;          ///< 1-based line of that byte
  std::string why;       ///< e.g. "byte 0xe9 does not start a UTF-8 sequence"
  bool ok() const { return byte == 0; }
};

/// Checks that `text` is well-formed UTF-8 (no overlong forms, surrogates or code points above
/// U+10FFFF) holding only the characters YAML 1.2 allows in a document: tab, line feed, carriage
/// return and the printable characters (no other C0 or C1 control, no DEL, no U+FFFE / U+FFFF).
/// A BOM-less UTF-16 or Latin-1 file fails at its first NUL or non-ASCII byte.
TextFault FindTextFault(std::string_view text);

/// True if `text` is well-formed UTF-8 (any code point, controls included): what protobuf's
/// `string` fields require.
bool IsUtf8(std::string_view text);

/// `text` with every byte that is not part of a well-formed UTF-8 sequence replaced by U+FFFD, and,
/// if `printable`, every control character but tab, line feed and carriage return too (what XML
/// 1.0 allows): for writers of text from outside (JSON, SVG, CSV) that must emit valid UTF-8.
std::string ToUtf8(std::string_view text, bool printable = false);

/// `text` for HTML or XML (element text and quoted attributes alike): ToUtf8(text, printable) with
/// `&`, `<`, `>`, `"` and `'` escaped, the one escaper of the report's pages and figures.
std::string EscapeMarkup(std::string_view text);

/// `text` for an error message: at most `max_chars` characters (then "..."), with backslash,
/// control characters and bytes that are not UTF-8 escaped (`\n`, `\x01`, `\u0085`, `\xe9`), so the
/// result is printable UTF-8 whatever `text` holds.
std::string Excerpt(std::string_view text, std::size_t max_chars = 40);

}  // namespace gps
