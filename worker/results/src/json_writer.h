#pragma once

// A minimal streaming JSON writer for the per-iteration lines of `gpsfarm train --jsonl`: objects,
// arrays, strings, integers, booleans and doubles (%.17g, so values round-trip; non-finite → null,
// which JSON has no number for). Commas are placed automatically.
//
// Why not nlohmann-json, which the dashboard uses: it prints a double in its shortest round-trip
// form (0.1, where %.17g prints 0.10000000000000001). Both parse back to the same double, but the
// bytes of every line would change, and a change of the code is checked by comparing its
// `train --jsonl` output byte for byte with the build before (README "Reproducibility and known
// limitations"). Streaming also writes an iteration's line without building a document first.

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace gps::results {

class JsonWriter {
 public:
  JsonWriter& BeginObject() { return Open('{'); }
  JsonWriter& EndObject() { return Close('}'); }
  JsonWriter& BeginArray() { return Open('['); }
  JsonWriter& EndArray() { return Close(']'); }

  JsonWriter& Key(const std::string& key) {
    Separate();
    Quote(key);
    text_ += ':';
    after_key_ = true;
    return *this;
  }
  JsonWriter& String(const std::string& value) {
    Separate();
    Quote(value);
    return *this;
  }
  JsonWriter& Int(long long value) {
    Separate();
    text_ += std::to_string(value);
    return *this;
  }
  JsonWriter& Bool(bool value) {
    Separate();
    text_ += value ? "true" : "false";
    return *this;
  }
  JsonWriter& Null() {
    Separate();
    text_ += "null";
    return *this;
  }
  JsonWriter& Number(double value) {
    Separate();
    if (!std::isfinite(value)) {
      text_ += "null";
    } else {
      char buffer[32];
      std::snprintf(buffer, sizeof buffer, "%.17g", value);
      text_ += buffer;
    }
    return *this;
  }
  JsonWriter& Numbers(const std::vector<double>& values) {
    BeginArray();
    for (double v : values) Number(v);
    return EndArray();
  }
  JsonWriter& Numbers(const Eigen::VectorXd& values) {
    BeginArray();
    for (Eigen::Index i = 0; i < values.size(); ++i) Number(values(i));
    return EndArray();
  }

  const std::string& str() const { return text_; }

 private:
  JsonWriter& Open(char bracket) {
    Separate();
    text_ += bracket;
    first_in_scope_.push_back(true);
    return *this;
  }
  JsonWriter& Close(char bracket) {
    text_ += bracket;
    first_in_scope_.pop_back();
    return *this;
  }
  // A comma before every element but the first of its scope; none right after a key.
  void Separate() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (!first_in_scope_.empty()) {
      if (!first_in_scope_.back()) text_ += ',';
      first_in_scope_.back() = false;
    }
  }
  void Quote(const std::string& s) {
    text_ += '"';
    for (char c : s) {
      switch (c) {
        case '"': text_ += "\\\""; break;
        case '\\': text_ += "\\\\"; break;
        case '\n': text_ += "\\n"; break;
        case '\t': text_ += "\\t"; break;
        default:
          if (static_cast<unsigned char>(c) < 0x20) {
            char buffer[8];
            std::snprintf(buffer, sizeof buffer, "\\u%04x", c);
            text_ += buffer;
          } else {
            text_ += c;
          }
      }
    }
    text_ += '"';
  }

  std::string text_;
  std::vector<bool> first_in_scope_;
  bool after_key_ = false;
};

}  // namespace gps::results
