#include "yaml_config.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <tuple>

#include "gps/base/text.h"
#include "proto/experiment.pb.h"

namespace gps::config::internal {

namespace pb = google::protobuf;

// ---------------------------------------------------------------------------------------------
// Diagnostics

namespace {

// Input text kept as is when it is short printable UTF-8, else as an escaped excerpt.
std::string Presentable(const std::string& text, std::size_t max_chars) {
  return text.size() <= max_chars && FindTextFault(text).ok() ? text : Excerpt(text, max_chars);
}

}  // namespace

void DiagnosticSink::Add(const std::string& source, int line, int column,
                         const std::string& key_path, const std::string& message) {
  if (full()) {
    ++dropped_;
    return;
  }
  Diagnostic d{Presentable(source, 200), line, column, Presentable(key_path, 120), message};
  if (seen_.insert(d.ToString()).second) diagnostics_.push_back(std::move(d));
}

void DiagnosticSink::ThrowIfAny() const {
  if (diagnostics_.empty()) return;
  std::vector<Diagnostic> sorted = diagnostics_;
  // Sources keep their first-seen order; within one source, by position.
  std::vector<std::string> source_order;
  for (const Diagnostic& d : sorted) {
    if (std::find(source_order.begin(), source_order.end(), d.source) == source_order.end()) {
      source_order.push_back(d.source);
    }
  }
  auto rank = [&](const Diagnostic& d) {
    return std::find(source_order.begin(), source_order.end(), d.source) - source_order.begin();
  };
  std::stable_sort(sorted.begin(), sorted.end(), [&](const Diagnostic& a, const Diagnostic& b) {
    return std::make_tuple(rank(a), a.line, a.column) < std::make_tuple(rank(b), b.line, b.column);
  });
  throw SweepError(std::move(sorted), full());
}

void SourceMap::Position(const YAML::Mark& mark, int* line_out, int* column_out) const {
  if (mark.is_null() || mark.line < 0) {
    *line_out = line;
    *column_out = column_offset + 1;
    return;
  }
  *line_out = line + mark.line;
  *column_out = mark.column + 1;
  if (mark.line == 0) {
    *column_out += column_offset;
    if (shift_from_column >= 0 && mark.column >= shift_from_column) *column_out += shift_by;
  }
}

// ---------------------------------------------------------------------------------------------
// Suggestions

int EditDistance(std::string_view a, std::string_view b) {
  std::vector<int> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = static_cast<int>(j);
  for (std::size_t i = 1; i <= a.size(); ++i) {
    int diagonal = row[0];
    row[0] = static_cast<int>(i);
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const int substitution = diagonal + (a[i - 1] == b[j - 1] ? 0 : 1);
      diagonal = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, substitution});
    }
  }
  return row[b.size()];
}

std::string NearestWord(std::string_view word, const std::vector<std::string>& candidates) {
  if (word.size() > kMaxSuggestedWord || candidates.size() > kMaxSuggestionCandidates) return "";
  std::string best;
  int best_distance = std::numeric_limits<int>::max();
  for (const std::string& c : candidates) {
    const int d = EditDistance(word, c);
    // A candidate that shares no character position with the word ('x' and 'bc') is no typo.
    if (d >= static_cast<int>(std::max(word.size(), c.size()))) continue;
    if (d < best_distance) {
      best_distance = d;
      best = c;
    }
  }
  // A typo changes a few characters; beyond about half the word it is a different word.
  const int limit = std::max<int>(2, static_cast<int>(word.size()) / 2);
  return best_distance <= limit ? best : std::string();
}

std::string UnknownKeyMessage(std::string_view what, std::string_view word,
                              const std::vector<std::string>& candidates) {
  std::string message = "unknown " + std::string(what) + " '" + Excerpt(word) + "'";
  const std::string nearest = NearestWord(word, candidates);
  if (!nearest.empty()) return message + "; did you mean '" + nearest + "'?";
  if (candidates.empty()) return message;
  constexpr std::size_t kListed = 20;
  message += "; valid: ";
  for (std::size_t i = 0; i < candidates.size() && i < kListed; ++i) {
    message += (i ? ", " : "") + candidates[i];
  }
  if (candidates.size() > kListed) {
    message += ", ... (" + std::to_string(candidates.size()) + " in all)";
  }
  return message;
}

// ---------------------------------------------------------------------------------------------
// Value text

namespace {

std::string ShortestDouble(double v) {
  char buffer[40];
  if (v == std::floor(v) && std::fabs(v) < 1e15) {  // integral: "10", not "1e+01"
    std::snprintf(buffer, sizeof buffer, "%.0f", v);
    return buffer;
  }
  for (int precision = 1; precision <= 17; ++precision) {
    std::snprintf(buffer, sizeof buffer, "%.*g", precision, v);
    if (std::strtod(buffer, nullptr) == v) return buffer;
  }
  return buffer;
}

std::string ExactDouble(double v) {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.17g", v);
  return buffer;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string Quoted(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buffer[8];
      std::snprintf(buffer, sizeof buffer, "\\x%02x", static_cast<unsigned char>(c));
      out += buffer;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

}  // namespace

std::string ScalarText(const pb::Message& message, const pb::FieldDescriptor* field, int index,
                       bool exact) {
  const pb::Reflection* r = message.GetReflection();
  const bool rep = index >= 0;
  switch (field->cpp_type()) {
    case pb::FieldDescriptor::CPPTYPE_INT32:
      return std::to_string(rep ? r->GetRepeatedInt32(message, field, index)
                                : r->GetInt32(message, field));
    case pb::FieldDescriptor::CPPTYPE_INT64:
      return std::to_string(rep ? r->GetRepeatedInt64(message, field, index)
                                : r->GetInt64(message, field));
    case pb::FieldDescriptor::CPPTYPE_UINT32:
      return std::to_string(rep ? r->GetRepeatedUInt32(message, field, index)
                                : r->GetUInt32(message, field));
    case pb::FieldDescriptor::CPPTYPE_UINT64:
      return std::to_string(rep ? r->GetRepeatedUInt64(message, field, index)
                                : r->GetUInt64(message, field));
    case pb::FieldDescriptor::CPPTYPE_DOUBLE: {
      const double v =
          rep ? r->GetRepeatedDouble(message, field, index) : r->GetDouble(message, field);
      return exact ? ExactDouble(v) : ShortestDouble(v);
    }
    case pb::FieldDescriptor::CPPTYPE_FLOAT: {
      const double v =
          rep ? r->GetRepeatedFloat(message, field, index) : r->GetFloat(message, field);
      return exact ? ExactDouble(v) : ShortestDouble(v);
    }
    case pb::FieldDescriptor::CPPTYPE_BOOL:
      return (rep ? r->GetRepeatedBool(message, field, index) : r->GetBool(message, field))
                 ? "true"
                 : "false";
    case pb::FieldDescriptor::CPPTYPE_ENUM:
      return Lower(
          (rep ? r->GetRepeatedEnum(message, field, index) : r->GetEnum(message, field))->name());
    case pb::FieldDescriptor::CPPTYPE_STRING:
      return Quoted(rep ? r->GetRepeatedString(message, field, index)
                        : r->GetString(message, field));
    case pb::FieldDescriptor::CPPTYPE_MESSAGE: break;
  }
  return "?";
}

std::string FieldText(const pb::Message& message, const pb::FieldDescriptor* field, bool exact) {
  if (!field->is_repeated()) return ScalarText(message, field, -1, exact);
  std::string out = "[";
  const int n = message.GetReflection()->FieldSize(message, field);
  for (int i = 0; i < n; ++i) {
    if (i) out += exact ? "," : ", ";
    out += ScalarText(message, field, i, exact);
  }
  return out + "]";
}

// ---------------------------------------------------------------------------------------------
// Writing YAML into messages

namespace {

std::string Join(const std::string& prefix, const std::string& name) {
  return prefix.empty() ? name : prefix + "." + name;
}

std::vector<std::string> FieldNames(const pb::Descriptor* d) {
  std::vector<std::string> names;
  for (int i = 0; i < d->field_count(); ++i) names.push_back(d->field(i)->name());
  return names;
}

std::string Describe(const YAML::Node& node) {
  if (!node.IsDefined() || node.IsNull()) return "nothing";
  if (node.IsMap()) return "a map";
  if (node.IsSequence()) return "a list";
  return (node.Tag() == "!" ? "the quoted string '" : "'") + Excerpt(node.Scalar()) + "'";
}

bool IsPlain(const YAML::Node& node) { return node.IsScalar() && node.Tag() != "!"; }

bool ParseInteger(const std::string& text, long long* out) {
  const char* first = text.data();
  const char* last = text.data() + text.size();
  if (first != last && *first == '+') ++first;
  const auto [ptr, ec] = std::from_chars(first, last, *out);
  return ec == std::errc() && ptr == last && first != last;
}

bool ParseReal(const std::string& text, double* out) {
  if (text.empty()) return false;
  // Only decimal notation: strtod would also take hex, "inf" and "nan".
  for (char c : text) {
    if (!(std::isdigit(static_cast<unsigned char>(c)) || c == '+' || c == '-' || c == '.' ||
          c == 'e' || c == 'E')) {
      return false;
    }
  }
  char* end = nullptr;
  *out = std::strtod(text.c_str(), &end);
  return end == text.c_str() + text.size() && std::isfinite(*out);
}

}  // namespace

ConfigWriter::ConfigWriter(const SourceMap* source_map, DiagnosticSink* sink, Origins* origins)
    : source_map_(source_map), sink_(sink), origins_(origins) {
  for (const auto& [path, origin] : *origins_)
    next_order_ = std::max(next_order_, origin.order + 1);
}

void ConfigWriter::Error(const YAML::Mark& mark, const std::string& key_path,
                         const std::string& message) {
  int line = 0;
  int column = 0;
  source_map_->Position(mark, &line, &column);
  sink_->Add(source_map_->source, line, column, key_path, message);
}

void ConfigWriter::Record(const std::string& config_path, const YAML::Mark& mark,
                          const std::string& yaml_path) {
  Origin origin;
  origin.source = source_map_->source;
  source_map_->Position(mark, &origin.line, &origin.column);
  origin.key_path = yaml_path;
  origin.order = next_order_++;
  (*origins_)[config_path] = origin;
}

void ConfigWriter::ApplyMap(const YAML::Node& node, pb::Message* message,
                            const std::string& yaml_prefix, const std::string& config_prefix) {
  if (!node.IsDefined() || node.IsNull()) return;  // `set:` with nothing under it
  if (!node.IsMap()) {
    Error(
        node.Mark(), yaml_prefix, "expected a map of settings (keys: " + [&] {
          std::string keys;
          for (const std::string& k : FieldNames(message->GetDescriptor())) {
            keys += (keys.empty() ? "" : ", ") + k;
          }
          return keys;
        }() + "), got " + Describe(node));
    return;
  }
  std::map<std::string, YAML::Mark> seen;
  for (auto it = node.begin(); it != node.end() && !sink_->full(); ++it) {
    const YAML::Node key = it->first;
    if (!key.IsScalar()) {
      Error(key.Mark(), yaml_prefix, "a key must be a plain name, got " + Describe(key));
      continue;
    }
    const std::string name = key.Scalar();
    const auto [where, inserted] = seen.emplace(name, key.Mark());
    if (!inserted) {
      Error(key.Mark(), Join(yaml_prefix, name),
            "duplicate key (first at line " +
                std::to_string(where->second.line + source_map_->line) + ")");
      continue;
    }
    ApplyKey(name, key.Mark(), it->second, message, yaml_prefix, config_prefix);
  }
}

bool ConfigWriter::ApplyKey(const std::string& key, const YAML::Mark& key_mark,
                            const YAML::Node& value, pb::Message* message,
                            const std::string& yaml_prefix, const std::string& config_prefix) {
  std::vector<std::string> segments;
  std::size_t start = 0;
  while (true) {
    const std::size_t dot = key.find('.', start);
    segments.push_back(
        key.substr(start, dot == std::string::npos ? std::string::npos : dot - start));
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  pb::Message* target = message;
  std::string yaml_path = yaml_prefix;
  std::string config_path = config_prefix;
  YAML::Mark mark = key_mark;
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const std::string& segment = segments[i];
    const std::string here = Join(yaml_path, segment);
    if (segment.empty()) {
      Error(mark, here, "malformed key '" + Excerpt(key) + "' (empty part between dots)");
      return false;
    }
    const pb::FieldDescriptor* field = target->GetDescriptor()->FindFieldByName(segment);
    if (field == nullptr && target->GetDescriptor()->IsReservedName(segment)) {
      if (skip_removed_keys_) return true;
      Error(mark, here,
            "'" + segment +
                "' was removed: no run ever read it, so setting it changed nothing; delete it "
                "(sweeps/README.md \"Removed keys\")");
      return false;
    }
    if (field == nullptr) {
      Error(mark, here, UnknownKeyMessage("key", segment, FieldNames(target->GetDescriptor())));
      return false;
    }
    const bool is_group =
        field->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE && !field->is_repeated();
    if (i + 1 < segments.size()) {
      if (!is_group) {
        Error(mark, here,
              "'" + Excerpt(segment) + "' is a single setting, not a group of settings");
        return false;
      }
      target = target->GetReflection()->MutableMessage(target, field);
      yaml_path = here;
      config_path = Join(config_path, segment);
      mark.column += static_cast<int>(segment.size()) + 1;
      mark.pos += static_cast<int>(segment.size()) + 1;
      continue;
    }
    return ApplyField(value, field, target, here, Join(config_path, segment), mark);
  }
  return false;
}

bool ConfigWriter::ApplyField(const YAML::Node& value, const pb::FieldDescriptor* field,
                              pb::Message* message, const std::string& yaml_path,
                              const std::string& config_path, const YAML::Mark& fallback_mark) {
  const YAML::Mark value_mark =
      (value.IsDefined() && !value.Mark().is_null()) ? value.Mark() : fallback_mark;
  if (field->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE && !field->is_repeated()) {
    if (!value.IsDefined() || value.IsNull() || !value.IsMap()) {
      Error(
          value_mark, yaml_path, "expected a map of settings (keys: " + [&] {
            std::string keys;
            for (const std::string& k : FieldNames(field->message_type())) {
              keys += (keys.empty() ? "" : ", ") + k;
            }
            return keys;
          }() + "), got " + Describe(value));
      return false;
    }
    const std::size_t before = sink_->size();
    ApplyMap(value, message->GetReflection()->MutableMessage(message, field), yaml_path,
             config_path);
    return sink_->size() == before;
  }

  const auto [previous, inserted] = assigned_.emplace(config_path, std::make_pair(0, 0));
  if (!inserted) {
    Error(fallback_mark, yaml_path,
          "set more than once (first at line " + std::to_string(previous->second.first) +
              ", column " + std::to_string(previous->second.second) + ")");
    return false;
  }
  source_map_->Position(fallback_mark, &previous->second.first, &previous->second.second);

  if (!value.IsDefined() || value.IsNull()) {
    Error(value_mark, yaml_path, "missing value");
    return false;
  }
  const pb::FieldOptions& options = field->options();
  if (field->is_repeated()) {
    if (!value.IsSequence()) {
      Error(value_mark, yaml_path, "expected a list, got " + Describe(value));
      return false;
    }
    message->GetReflection()->ClearField(message, field);
    bool ok = true;
    for (std::size_t i = 0; i < value.size() && !sink_->full(); ++i) {
      ok = SetScalar(value[i], field, message, true, yaml_path + "[" + std::to_string(i) + "]",
                     value_mark) &&
           ok;
    }
    const int min_count = options.HasExtension(gps::config::min_count)
                              ? options.GetExtension(gps::config::min_count)
                              : 0;
    if (ok && static_cast<int>(value.size()) < min_count) {
      Error(
          value_mark, yaml_path,
          "needs at least " + std::to_string(min_count) + " element" + (min_count == 1 ? "" : "s"));
      ok = false;
    }
    if (ok) Record(config_path, fallback_mark, yaml_path);
    return ok;
  }
  const bool ok = SetScalar(value, field, message, false, yaml_path, value_mark);
  if (ok) Record(config_path, fallback_mark, yaml_path);
  return ok;
}

bool ConfigWriter::SetScalar(const YAML::Node& value, const pb::FieldDescriptor* field,
                             pb::Message* message, bool repeated, const std::string& yaml_path,
                             const YAML::Mark& fallback_mark) {
  const YAML::Mark mark = value.Mark().is_null() ? fallback_mark : value.Mark();
  const pb::Reflection* r = message->GetReflection();
  const pb::FieldOptions& options = field->options();

  auto check_range = [&](double v, const std::string& text) {
    if (options.HasExtension(gps::config::min) && v < options.GetExtension(gps::config::min)) {
      Error(mark, yaml_path,
            "must be at least " + ShortestDouble(options.GetExtension(gps::config::min)) +
                ", got " + text);
      return false;
    }
    if (options.HasExtension(gps::config::greater_than) &&
        !(v > options.GetExtension(gps::config::greater_than))) {
      Error(mark, yaml_path,
            "must be greater than " +
                ShortestDouble(options.GetExtension(gps::config::greater_than)) + ", got " + text);
      return false;
    }
    if (options.HasExtension(gps::config::max) && v > options.GetExtension(gps::config::max)) {
      Error(mark, yaml_path,
            "must be at most " + ShortestDouble(options.GetExtension(gps::config::max)) + ", got " +
                text);
      return false;
    }
    return true;
  };

  switch (field->cpp_type()) {
    case pb::FieldDescriptor::CPPTYPE_INT32:
    case pb::FieldDescriptor::CPPTYPE_INT64:
    case pb::FieldDescriptor::CPPTYPE_UINT32:
    case pb::FieldDescriptor::CPPTYPE_UINT64: {
      long long v = 0;
      if (!IsPlain(value) || !ParseInteger(value.Scalar(), &v)) {
        Error(mark, yaml_path, "expected an integer, got " + Describe(value));
        return false;
      }
      const bool is32 = field->cpp_type() == pb::FieldDescriptor::CPPTYPE_INT32 ||
                        field->cpp_type() == pb::FieldDescriptor::CPPTYPE_UINT32;
      const bool is_unsigned = field->cpp_type() == pb::FieldDescriptor::CPPTYPE_UINT32 ||
                               field->cpp_type() == pb::FieldDescriptor::CPPTYPE_UINT64;
      if ((is32 && (v > std::numeric_limits<std::int32_t>::max() ||
                    v < std::numeric_limits<std::int32_t>::min())) ||
          (is_unsigned && v < 0)) {
        Error(mark, yaml_path, "integer " + Excerpt(value.Scalar()) + " is out of range");
        return false;
      }
      if (!check_range(static_cast<double>(v), Excerpt(value.Scalar()))) return false;
      switch (field->cpp_type()) {
        case pb::FieldDescriptor::CPPTYPE_INT32:
          repeated ? r->AddInt32(message, field, static_cast<std::int32_t>(v))
                   : r->SetInt32(message, field, static_cast<std::int32_t>(v));
          break;
        case pb::FieldDescriptor::CPPTYPE_INT64:
          repeated ? r->AddInt64(message, field, v) : r->SetInt64(message, field, v);
          break;
        case pb::FieldDescriptor::CPPTYPE_UINT32:
          repeated ? r->AddUInt32(message, field, static_cast<std::uint32_t>(v))
                   : r->SetUInt32(message, field, static_cast<std::uint32_t>(v));
          break;
        default:
          repeated ? r->AddUInt64(message, field, static_cast<std::uint64_t>(v))
                   : r->SetUInt64(message, field, static_cast<std::uint64_t>(v));
          break;
      }
      return true;
    }
    case pb::FieldDescriptor::CPPTYPE_DOUBLE:
    case pb::FieldDescriptor::CPPTYPE_FLOAT: {
      double v = 0;
      if (!IsPlain(value) || !ParseReal(value.Scalar(), &v)) {
        Error(mark, yaml_path, "expected a number, got " + Describe(value));
        return false;
      }
      if (!check_range(v, Excerpt(value.Scalar()))) return false;
      if (field->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE) {
        repeated ? r->AddDouble(message, field, v) : r->SetDouble(message, field, v);
      } else {
        repeated ? r->AddFloat(message, field, static_cast<float>(v))
                 : r->SetFloat(message, field, static_cast<float>(v));
      }
      return true;
    }
    case pb::FieldDescriptor::CPPTYPE_BOOL: {
      const std::string text = value.IsScalar() ? value.Scalar() : std::string();
      const std::string lower = Lower(text);
      if (!IsPlain(value) || (lower != "true" && lower != "false")) {
        Error(mark, yaml_path, "expected true or false, got " + Describe(value));
        return false;
      }
      repeated ? r->AddBool(message, field, lower == "true")
               : r->SetBool(message, field, lower == "true");
      return true;
    }
    case pb::FieldDescriptor::CPPTYPE_ENUM: {
      const pb::EnumDescriptor* e = field->enum_type();
      std::vector<std::string> names;
      for (int i = 0; i < e->value_count(); ++i) names.push_back(Lower(e->value(i)->name()));
      if (!IsPlain(value)) {
        std::string valid;
        for (const std::string& n : names) valid += (valid.empty() ? "" : " | ") + n;
        Error(mark, yaml_path, "expected one of " + valid + ", got " + Describe(value));
        return false;
      }
      const std::string text = Lower(value.Scalar());
      const auto found = std::find(names.begin(), names.end(), text);
      if (found == names.end()) {
        Error(mark, yaml_path, UnknownKeyMessage("value", value.Scalar(), names));
        return false;
      }
      const pb::EnumValueDescriptor* ev = e->value(static_cast<int>(found - names.begin()));
      repeated ? r->AddEnum(message, field, ev) : r->SetEnum(message, field, ev);
      return true;
    }
    case pb::FieldDescriptor::CPPTYPE_STRING: {
      if (!value.IsScalar()) {
        Error(mark, yaml_path, "expected a string, got " + Describe(value));
        return false;
      }
      repeated ? r->AddString(message, field, value.Scalar())
               : r->SetString(message, field, value.Scalar());
      return true;
    }
    case pb::FieldDescriptor::CPPTYPE_MESSAGE: break;
  }
  Error(mark, yaml_path, "lists of settings groups are not supported");
  return false;
}

// ---------------------------------------------------------------------------------------------
// Cross-field rules

namespace {

using Problem = std::pair<std::vector<std::string>, std::string>;

void CheckWindow(const IterationWindow& w, const std::string& path, std::vector<Problem>* out) {
  if (w.first() == 0 && w.last() != 0) {
    out->push_back({{path + ".first", path + ".last"},
                    "an empty window (first: 0) cannot have last: " + std::to_string(w.last())});
  } else if (w.first() > 0 && w.last() > 0 && w.last() < w.first()) {
    out->push_back({{path + ".last", path + ".first"},
                    "window ends at iteration " + std::to_string(w.last()) +
                        " before it starts at iteration " + std::to_string(w.first())});
  }
}

void CheckOrdered(double low, double high, const std::string& low_path,
                  const std::string& high_path, bool strict, std::vector<Problem>* out) {
  if (strict ? !(low < high) : !(low <= high)) {
    out->push_back({{low_path, high_path},
                    low_path + " (" + ShortestDouble(low) + ") must be " +
                        (strict ? "below " : "at most ") + high_path + " (" + ShortestDouble(high) +
                        ")"});
  }
}

void CheckSource(const DemonstrationSource& s, const std::string& path, std::vector<Problem>* out) {
  if (s.kind() == DemonstrationSource::TARGET_OFFSET && s.target_offset_m() == 0) {
    out->push_back({{path + ".target_offset_m", path + ".kind"},
                    "kind target_offset needs a non-zero " + path + ".target_offset_m"});
  }
  if (s.kind() == DemonstrationSource::SQUIGGLY && !(s.squiggly_variance() > 0)) {
    out->push_back({{path + ".squiggly_variance", path + ".kind"},
                    "kind squiggly needs a positive " + path + ".squiggly_variance"});
  }
}

void CheckPrior(const GmmPriorConfig& p, const std::string& path, std::vector<Problem>* out) {
  if (p.min_clusters() > p.max_clusters()) {
    out->push_back({{path + ".min_clusters", path + ".max_clusters"},
                    path + ".min_clusters (" + std::to_string(p.min_clusters()) +
                        ") must be at most " + path + ".max_clusters (" +
                        std::to_string(p.max_clusters()) + ")"});
  }
}

}  // namespace

std::vector<std::pair<std::vector<std::string>, std::string>> ConsistencyProblems(
    const ExperimentConfig& c) {
  std::vector<Problem> out;
  CheckWindow(c.structure().supervised(), "structure.supervised", &out);
  CheckWindow(c.structure().anchor_sub_policy(), "structure.anchor_sub_policy", &out);
  CheckWindow(c.structure().sample_sub_policy(), "structure.sample_sub_policy", &out);
  CheckOrdered(c.step().min_step_mult(), c.step().max_step_mult(), "step.min_step_mult",
               "step.max_step_mult", false, &out);
  CheckOrdered(c.step().min_step_mult(), c.step().initial_step_mult(), "step.min_step_mult",
               "step.initial_step_mult", false, &out);
  CheckOrdered(c.step().initial_step_mult(), c.step().max_step_mult(), "step.initial_step_mult",
               "step.max_step_mult", false, &out);
  CheckOrdered(c.c_step().eta_min(), c.c_step().eta_max(), "c_step.eta_min", "c_step.eta_max", true,
               &out);
  CheckOrdered(c.c_step().eta_min(), c.c_step().eta_initial(), "c_step.eta_min",
               "c_step.eta_initial", false, &out);
  CheckOrdered(c.c_step().eta_initial(), c.c_step().eta_max(), "c_step.eta_initial",
               "c_step.eta_max", false, &out);
  CheckPrior(c.dynamics().prior(), "dynamics.prior", &out);
  CheckPrior(c.policy_linearization().prior(), "policy_linearization.prior", &out);
  CheckSource(c.demonstrations().sub_policy(), "demonstrations.sub_policy", &out);
  CheckSource(c.pretraining().generating(), "pretraining.generating", &out);
  CheckSource(c.pretraining().imitation(), "pretraining.imitation", &out);
  if (c.cost().demonstration_cost_iterations() > 0 &&
      c.demonstrations().sub_policy().kind() == DemonstrationSource::RANDOM) {
    out.push_back({{"cost.demonstration_cost_iterations", "demonstrations.sub_policy.kind"},
                   "the demonstration-based cost needs a demonstration, but "
                   "demonstrations.sub_policy.kind is random"});
  }
  const double e_x = c.demonstrator().reference_x_axis().x();
  const double e_y = c.demonstrator().reference_x_axis().y();
  if (e_x == 0 && e_y == 0) {
    out.push_back({{"demonstrator.reference_x_axis.x", "demonstrator.reference_x_axis.y"},
                   "demonstrator.reference_x_axis needs a horizontal component"});
  }
  return out;
}

void CheckConsistency(const ExperimentConfig& config, const Origins& origins,
                      const Origin& fallback, DiagnosticSink* sink) {
  for (const auto& [paths, message] : ConsistencyProblems(config)) {
    const Origin* where = nullptr;
    for (const std::string& p : paths) {
      // A group assignment (`anchor_sub_policy: {...}`) records its leaves; a leaf's origin wins.
      const auto it = origins.find(p);
      if (it != origins.end() && (where == nullptr || it->second.order > where->order)) {
        where = &it->second;
      }
    }
    if (where == nullptr) where = &fallback;
    sink->Add(where->source, where->line, where->column, where->key_path, message);
  }
}

}  // namespace gps::config::internal
