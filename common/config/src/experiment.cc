#include "gps/config/experiment.h"

#include <google/protobuf/text_format.h>
#include <yaml-cpp/yaml.h>

#include <cctype>
#include <memory>

#include "gps/base/check.h"
#include "gps/base/hash.h"
#include "gps/base/iteration_window.h"
#include "gps/base/text.h"
#include "gps/config/diagnostics.h"
#include "yaml_config.h"

namespace gps::config {

namespace pb = google::protobuf;

std::string Diagnostic::ToString() const {
  // Appended piecewise: GCC 12 flags `":" + std::to_string(...)` with a false -Wrestrict.
  std::string out = source;
  if (line > 0) {
    out.append(":").append(std::to_string(line));
    out.append(":").append(std::to_string(column));
  }
  out.append(": ");
  if (!key_path.empty()) out.append(key_path).append(": ");
  out.append(message);
  return out;
}

namespace {

std::string JoinDiagnostics(const std::vector<Diagnostic>& diagnostics, bool truncated) {
  std::string out;
  for (const Diagnostic& d : diagnostics) {
    if (!out.empty()) out += '\n';
    out += d.ToString();
  }
  if (truncated) {
    out += "\n(stopped after " + std::to_string(diagnostics.size()) +
           " problems; fix these and load again for the rest)";
  }
  return out;
}

// The `(default_text)` of `field` parsed as a value of its parent type (field set, rest unset), or
// nullptr when the field has none. The option holds text that must parse; a typo there is a bug.
std::unique_ptr<pb::Message> ParseFieldDefault(const pb::Message& parent,
                                               const pb::FieldDescriptor* field) {
  if (!field->options().HasExtension(default_text)) return nullptr;
  const std::string& text = field->options().GetExtension(default_text);
  const std::string wrapped = field->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE
                                  ? field->name() + " { " + text + " }"
                                  : field->name() + ": [" + text + "]";
  std::unique_ptr<pb::Message> holder(parent.New());
  const bool parsed = pb::TextFormat::ParseFromString(wrapped, holder.get());
  GPS_DEMAND(parsed);
  return holder;
}

// Sets every unset field of `message`: from `hint` (a value of the same type whose set fields take
// precedence over the .proto defaults) where it has the field, else from the .proto.
void FillDefaults(pb::Message* message, const pb::Message* hint) {
  const pb::Descriptor* d = message->GetDescriptor();
  const pb::Reflection* r = message->GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    std::unique_ptr<pb::Message> parsed;
    const pb::Message* field_hint = nullptr;
    if (hint != nullptr &&
        (f->is_repeated() ? r->FieldSize(*hint, f) > 0 : r->HasField(*hint, f))) {
      field_hint = hint;
    } else if ((parsed = ParseFieldDefault(*message, f))) {
      field_hint = parsed.get();
    }
    if (f->is_repeated()) {
      if (r->FieldSize(*message, f) == 0 && field_hint != nullptr) {
        for (int k = 0; k < r->FieldSize(*field_hint, f); ++k) {
          switch (f->cpp_type()) {
            case pb::FieldDescriptor::CPPTYPE_INT32:
              r->AddInt32(message, f, r->GetRepeatedInt32(*field_hint, f, k));
              break;
            case pb::FieldDescriptor::CPPTYPE_DOUBLE:
              r->AddDouble(message, f, r->GetRepeatedDouble(*field_hint, f, k));
              break;
            default: GPS_DEMAND(false && "repeated field type without default support");
          }
        }
      }
      continue;
    }
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
      FillDefaults(r->MutableMessage(message, f),
                   field_hint != nullptr ? &r->GetMessage(*field_hint, f) : nullptr);
      continue;
    }
    if (r->HasField(*message, f)) continue;
    const pb::Message& source = field_hint != nullptr ? *field_hint : *message;
    switch (f->cpp_type()) {
      case pb::FieldDescriptor::CPPTYPE_INT32:
        r->SetInt32(message, f, r->GetInt32(source, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_INT64:
        r->SetInt64(message, f, r->GetInt64(source, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_UINT32:
        r->SetUInt32(message, f, r->GetUInt32(source, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_UINT64:
        r->SetUInt64(message, f, r->GetUInt64(source, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_DOUBLE:
        r->SetDouble(message, f, r->GetDouble(source, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_FLOAT:
        r->SetFloat(message, f, r->GetFloat(source, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_BOOL: r->SetBool(message, f, r->GetBool(source, f)); break;
      case pb::FieldDescriptor::CPPTYPE_ENUM: r->SetEnum(message, f, r->GetEnum(source, f)); break;
      case pb::FieldDescriptor::CPPTYPE_STRING:
        r->SetString(message, f, r->GetString(source, f));
        break;
      case pb::FieldDescriptor::CPPTYPE_MESSAGE: break;
    }
  }
}

void AppendCanonical(const pb::Message& message, const std::string& prefix, std::string* out) {
  const pb::Descriptor* d = message.GetDescriptor();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const std::string path = prefix.empty() ? f->name() : prefix + "." + f->name();
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE && !f->is_repeated()) {
      AppendCanonical(message.GetReflection()->GetMessage(message, f), path, out);
      continue;
    }
    *out += path + "=" + internal::FieldText(message, f, /*exact=*/true) + "\n";
  }
}

void AppendResolved(const pb::Message& message, int indent, std::string* out) {
  const pb::Descriptor* d = message.GetDescriptor();
  const std::string pad(static_cast<std::size_t>(indent), ' ');
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const std::string help = f->options().HasExtension(gps::config::help)
                                 ? f->options().GetExtension(gps::config::help)
                                 : "";
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE && !f->is_repeated()) {
      *out += pad + f->name() + ":" + (help.empty() ? "" : "  # " + help) + "\n";
      AppendResolved(message.GetReflection()->GetMessage(message, f), indent + 2, out);
      continue;
    }
    *out += pad + f->name() + ": " + internal::FieldText(message, f, /*exact=*/false) +
            (help.empty() ? "" : "  # " + help) + "\n";
  }
}

}  // namespace

SweepError::SweepError(std::vector<Diagnostic> diagnostics, bool truncated)
    : std::runtime_error(JoinDiagnostics(diagnostics, truncated)),
      diagnostics_(std::move(diagnostics)) {}

const ExperimentConfig& DefaultExperimentConfig() {
  static const ExperimentConfig* const kDefaults = [] {
    auto* config = new ExperimentConfig;
    FillDefaults(config, nullptr);
    return config;
  }();
  return *kDefaults;
}

ExperimentConfig Resolved(const ExperimentConfig& config) {
  ExperimentConfig resolved = config;
  FillDefaults(&resolved, &DefaultExperimentConfig());
  return resolved;
}

bool InWindow(const IterationWindow& window, int iteration) {
  return InIterationWindow(window.first(), window.last(), iteration);
}

std::string CanonicalText(const ExperimentConfig& config) {
  std::string out;
  const ExperimentConfig resolved = Resolved(config);
  if (resolved.algorithm() != ExperimentConfig::MDGPS) {
    AppendCanonical(resolved, "", &out);
    return out;
  }
  // An MD-GPS experiment's text leaves out the algorithm choice and the baselines' blocks, which
  // it does not read: the ids of the sweeps from before the baselines stay what they were.
  const pb::Descriptor* d = resolved.GetDescriptor();
  const pb::Reflection* r = resolved.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const int number = f->number();
    if (number == ExperimentConfig::kAlgorithmFieldNumber ||
        number == ExperimentConfig::kBcFieldNumber ||
        number == ExperimentConfig::kDaggerFieldNumber) {
      continue;
    }
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE && !f->is_repeated()) {
      AppendCanonical(r->GetMessage(resolved, f), f->name(), &out);
    } else {
      out += f->name() + "=" + internal::FieldText(resolved, f, /*exact=*/true) + "\n";
    }
  }
  return out;
}

std::string JobId(const ExperimentConfig& config, std::uint64_t seed) {
  return JobIdOfCanonicalText(CanonicalText(config), seed);
}

std::string JobIdOfCanonicalText(const std::string& text, std::uint64_t seed) {
  // Length-prefixed parts, so no (text, seed) pair can be confused with another.
  const std::string message = std::string(kJobIdFormatVersion) + "\n" +
                              std::to_string(text.size()) + "\n" + text +
                              "seed=" + std::to_string(seed) + "\n";
  return Blake2b128Hex(message);
}

std::string ResolvedConfigText(const ExperimentConfig& config) {
  std::string out;
  AppendResolved(Resolved(config), 0, &out);
  return out;
}

RolloutsBeforeIteration1 CountRolloutsBeforeIteration1(const ExperimentConfig& config) {
  const ExperimentConfig c = Resolved(config);
  const std::int64_t M = c.conditions().training();
  RolloutsBeforeIteration1 n;
  // The imitation baselines fly nothing before iteration 1 (docs/algorithm.md "Imitation
  // baselines"): their demonstrations are the rollouts of each iteration.
  if (c.algorithm() != ExperimentConfig::MDGPS) return n;
  // A random initialisation flies nothing; a demonstration flies its nominal trajectory and the
  // noisy rollouts its feedback gains are regressed on.
  if (c.demonstrations().sub_policy().kind() != DemonstrationSource::RANDOM) {
    n.demonstration = M * (1 + c.demonstrations().regression_rollouts());
  }
  if (c.pretraining().dynamics().enabled()) n.dynamics = M * c.pretraining().dynamics().rollouts();
  if (c.pretraining().global_policy().enabled()) {
    n.policy = M * c.pretraining().global_policy().rollouts();
  }
  return n;
}

std::vector<std::string> CheckConfig(const ExperimentConfig& config) {
  std::vector<std::string> problems;
  for (const auto& [paths, message] : internal::ConsistencyProblems(Resolved(config))) {
    problems.push_back(paths.front() + ": " + message);
  }
  return problems;
}

namespace {

// One `key=value` assignment onto `config`; `line` is the assignment's position in the list.
// The assignment is read as the YAML map entry `key: value`, so a value may be anything YAML allows
// in flow style; positions are mapped back to the assignment (the ": " is one column wider).
void ApplyAssignment(ExperimentConfig* config, const std::string& assignment, int line,
                     const std::string& source, internal::DiagnosticSink* sink,
                     internal::Origins* origins) {
  const std::size_t equals = assignment.find('=');
  const std::size_t key_begin = assignment.find_first_not_of(' ');
  if (equals == std::string::npos || key_begin >= equals) {
    sink->Add(source, line, 1, "", "expected key.path=value, got '" + Excerpt(assignment) + "'");
    return;
  }
  const std::string text = assignment.substr(0, equals) + ": " + assignment.substr(equals + 1);
  internal::SourceMap map{source, line, 0};
  map.shift_from_column = static_cast<int>(equals) + 1;
  map.shift_by = -1;
  YAML::Node node;
  try {
    node = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    int l = 0;
    int c = 0;
    map.Position(e.mark, &l, &c);
    sink->Add(source, l, c, "", "invalid value: " + Excerpt(e.msg, 120));
    return;
  }
  if (!node.IsMap() || node.size() != 1) {
    sink->Add(source, line, 1, "", "expected key.path=value, got '" + Excerpt(assignment) + "'");
    return;
  }
  ExperimentConfig scratch = *config;
  const std::size_t errors_before = sink->size();
  internal::ConfigWriter writer(&map, sink, origins);
  writer.ApplyMap(node, &scratch, "", "");
  if (sink->size() == errors_before) *config = std::move(scratch);
}

}  // namespace

void ApplyOverrides(ExperimentConfig* config, const std::vector<std::string>& assignments,
                    const std::string& source) {
  ExperimentConfig result = Resolved(*config);
  internal::DiagnosticSink sink;
  internal::Origins origins;
  for (std::size_t i = 0; i < assignments.size(); ++i) {
    ApplyAssignment(&result, assignments[i], static_cast<int>(i) + 1, source, &sink, &origins);
  }
  if (sink.empty()) {
    internal::Origin fallback{source, 1, 1, "", 0};
    internal::CheckConsistency(result, origins, fallback, &sink);
  }
  sink.ThrowIfAny();
  *config = std::move(result);
}

void ApplyOverride(ExperimentConfig* config, const std::string& assignment,
                   const std::string& source) {
  ApplyOverrides(config, {assignment}, source);
}

Status ParseResolvedConfigText(const std::string& text, const std::string& source_name,
                               ExperimentConfig* out) {
  internal::DiagnosticSink sink;
  internal::SourceMap map{source_name, 1, 0};
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    int line = 0;
    int column = 0;
    map.Position(e.mark, &line, &column);
    return Status::InvalidArgument(source_name + ":" + std::to_string(line) + ":" +
                                   std::to_string(column) + ": invalid YAML: " + e.msg);
  }
  if (!root.IsMap()) {
    return Status::InvalidArgument(source_name + ": not a configuration (expected a map of keys)");
  }
  // The same writer and cross-field checks as a sweep file's `defaults:` block.
  ExperimentConfig config = DefaultExperimentConfig();
  internal::Origins origins;
  internal::ConfigWriter writer(&map, &sink, &origins);
  // Stored configurations name every key of the version that wrote them, removed ones included.
  writer.SkipRemovedKeys();
  writer.ApplyMap(root, &config, "", "");
  if (sink.empty()) {
    internal::Origin fallback{source_name, 1, 1, "", 0};
    internal::CheckConsistency(config, origins, fallback, &sink);
  }
  try {
    sink.ThrowIfAny();
  } catch (const SweepError& e) {
    return Status::InvalidArgument(e.what());
  }
  *out = std::move(config);
  return Status::Ok();
}

std::string ComputeLevelText(ComputeConfig::Level level) {
  std::string name = ComputeConfig::Level_Name(level);
  for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return name;
}

std::vector<ComputeConfig::Level> AllComputeLevels() {
  std::vector<ComputeConfig::Level> levels;
  for (int i = 0; i < ComputeConfig::Level_descriptor()->value_count(); ++i) {
    levels.push_back(
        static_cast<ComputeConfig::Level>(ComputeConfig::Level_descriptor()->value(i)->number()));
  }
  return levels;
}

}  // namespace gps::config
