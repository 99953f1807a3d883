#include "gps/base/text.h"

#include <cstdio>

namespace gps {

namespace {

// One UTF-8 sequence at the start of `text`: its code point and length, or length 0 if the bytes
// are not a well-formed sequence (RFC 3629: shortest form, no surrogates, at most U+10FFFF).
struct Decoded {
  std::uint32_t code_point = 0;
  std::size_t length = 0;
};

Decoded DecodeOne(std::string_view text) {
  const auto byte = [&](std::size_t i) { return static_cast<unsigned char>(text[i]); };
  const unsigned char lead = byte(0);
  if (lead < 0x80) return {lead, 1};
  std::size_t length = 0;
  std::uint32_t code_point = 0;
  std::uint32_t min = 0;
  if ((lead & 0xE0) == 0xC0) {
    length = 2, code_point = lead & 0x1Fu, min = 0x80;
  } else if ((lead & 0xF0) == 0xE0) {
    length = 3, code_point = lead & 0x0Fu, min = 0x800;
  } else if ((lead & 0xF8) == 0xF0) {
    length = 4, code_point = lead & 0x07u, min = 0x10000;
  } else {
    return {};
  }
  if (text.size() < length) return {};
  for (std::size_t i = 1; i < length; ++i) {
    if ((byte(i) & 0xC0) != 0x80) return {};
    code_point = (code_point << 6) | (byte(i) & 0x3Fu);
  }
  if (code_point < min || code_point > 0x10FFFF || (code_point >= 0xD800 && code_point <= 0xDFFF)) {
    return {};
  }
  return {code_point, length};
}

// YAML 1.2 "c-printable": x9, xA, xD, x20-x7E, x85, xA0-xD7FF, xE000-xFFFD, x10000-x10FFFF.
bool IsYamlPrintable(std::uint32_t c) {
  return c == 0x9 || c == 0xA || c == 0xD || (c >= 0x20 && c <= 0x7E) || c == 0x85 ||
         (c >= 0xA0 && c <= 0xD7FF) || (c >= 0xE000 && c <= 0xFFFD) || c >= 0x10000;
}

std::string Hex(unsigned value, int digits) {
  char buffer[16];
  std::snprintf(buffer, sizeof buffer, "%0*x", digits, value);
  return buffer;
}

}  // namespace

TextFault FindTextFault(std::string_view text) {
  int line = 1;
  for (std::size_t i = 0; i < text.size();) {
    const Decoded d = DecodeOne(text.substr(i));
    TextFault fault;
    if (d.length == 0) {
      fault.why = "byte 0x" + Hex(static_cast<unsigned char>(text[i]), 2) +
                  " is not part of a valid UTF-8 sequence";
    } else if (d.code_point == 0) {
      fault.why = "a NUL byte (UTF-16 text? save the file as UTF-8)";
    } else if (!IsYamlPrintable(d.code_point)) {
      fault.why = "control character U+" + Hex(d.code_point, 4) + " is not allowed in YAML";
    }
    if (!fault.why.empty()) {
      fault.byte = i + 1;
      fault.line = line;
      return fault;
    }
    if (d.code_point == '\n') ++line;
    i += d.length;
  }
  return {};
}

bool IsUtf8(std::string_view text) {
  for (std::size_t i = 0; i < text.size();) {
    const Decoded d = DecodeOne(text.substr(i));
    if (d.length == 0) return false;
    i += d.length;
  }
  return true;
}

std::string ToUtf8(std::string_view text, bool printable) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size();) {
    const Decoded d = DecodeOne(text.substr(i));
    const std::uint32_t c = d.code_point;
    const bool control = c < 0x20
                             ? c != '\t' && c != '\n' && c != '\r'
                             : c == 0x7F || (c >= 0x80 && c < 0xA0) || c == 0xFFFE || c == 0xFFFF;
    if (d.length == 0 || (printable && control)) {
      out += "\xef\xbf\xbd";  // U+FFFD REPLACEMENT CHARACTER
      i += d.length == 0 ? 1 : d.length;
      continue;
    }
    out.append(text.substr(i, d.length));
    i += d.length;
  }
  return out;
}

std::string EscapeMarkup(std::string_view text) {
  const std::string valid = ToUtf8(text, /*printable=*/true);
  std::string out;
  out.reserve(valid.size());
  for (char c : valid) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string Excerpt(std::string_view text, std::size_t max_chars) {
  std::string out;
  std::size_t chars = 0;
  std::size_t i = 0;
  for (; i < text.size() && chars < max_chars; ++chars) {
    const Decoded d = DecodeOne(text.substr(i));
    const unsigned char b = static_cast<unsigned char>(text[i]);
    if (d.length == 0) {  // not UTF-8: the byte in hex
      out += "\\x" + Hex(b, 2);
      ++i;
      continue;
    }
    const std::uint32_t c = d.code_point;
    if (c < 0x20 || c == 0x7F || (c >= 0x80 && c < 0xA0)) {  // a control character
      if (c == '\n')
        out += "\\n";
      else if (c == '\t')
        out += "\\t";
      else if (c == '\r')
        out += "\\r";
      else if (c < 0x80)
        out += "\\x" + Hex(c, 2);
      else
        out += "\\u" + Hex(c, 4);
      i += d.length;
      continue;
    }
    if (c == '\\') out += '\\';
    out.append(text.substr(i, d.length));
    i += d.length;
  }
  if (i < text.size()) out += "...";
  return out;
}

}  // namespace gps
