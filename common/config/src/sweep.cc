#include "gps/config/sweep.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "yaml_config.h"

namespace gps::config {

namespace {

using internal::DiagnosticSink;
using internal::Origin;
using internal::Origins;
using internal::SourceMap;

bool IsValidName(const std::string& name) {
  if (name.empty()) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
  });
}

bool IsPaperCode(const std::string& code) {
  return code.size() >= 2 && code[0] == 'E' &&
         std::all_of(code.begin() + 1, code.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)); });
}

std::string Describe(const YAML::Node& node) {
  if (!node.IsDefined() || node.IsNull()) return "nothing";
  if (node.IsMap()) return "a map";
  if (node.IsSequence()) return "a list";
  return "'" + node.Scalar() + "'";
}

// Reads one sweep file, collecting diagnostics.
class SweepReader {
 public:
  SweepReader(const std::string& source, DiagnosticSink* sink)
      : map_{source, 1, 0}, sink_(sink) {}

  Sweep Read(const YAML::Node& root);

 private:
  void Error(const YAML::Mark& mark, const std::string& path, const std::string& message) {
    int line = 0;
    int column = 0;
    map_.Position(mark, &line, &column);
    sink_->Add(map_.source, line, column, path, message);
  }
  Origin OriginAt(const YAML::Mark& mark, const std::string& path) const {
    Origin o;
    o.source = map_.source;
    map_.Position(mark, &o.line, &o.column);
    o.key_path = path;
    return o;
  }
  // Entries of a map node with duplicate and unknown keys reported; returns (key node, value).
  std::vector<std::pair<YAML::Node, YAML::Node>> Entries(const YAML::Node& map,
                                                         const std::string& path,
                                                         const std::vector<std::string>* allowed);
  bool ReadString(const YAML::Node& node, const std::string& path, std::string* out);
  void ReadSeeds(const YAML::Node& node, Sweep* sweep);
  void ReadExperiment(const YAML::Node& key, const YAML::Node& value, const ExperimentConfig& base,
                      const Origins& base_origins, std::vector<SweepExperiment>* out,
                      std::vector<YAML::Mark>* marks);
  void ReadFigure(const YAML::Node& key, const YAML::Node& value, const Sweep& sweep,
                  SweepFigure* figure);

  // Applies the top-level `overrides` (if valid) on top of an experiment's own settings.
  void ApplyOverridesBlock(ExperimentConfig* config, Origins* origins) {
    if (!overrides_valid_) return;
    internal::ConfigWriter writer(&map_, sink_, origins);
    writer.ApplyMap(overrides_, config, "overrides", "");
  }

  SourceMap map_;
  DiagnosticSink* sink_;
  std::map<std::string, std::string> paper_owner_;  // paper code → experiment
  YAML::Node overrides_;           // the top-level `overrides` map, if any
  bool overrides_valid_ = false;   // it applied without errors to the defaults (checked once)
};

std::vector<std::pair<YAML::Node, YAML::Node>> SweepReader::Entries(
    const YAML::Node& map, const std::string& path, const std::vector<std::string>* allowed) {
  std::vector<std::pair<YAML::Node, YAML::Node>> entries;
  std::map<std::string, YAML::Mark> seen;
  for (auto it = map.begin(); it != map.end(); ++it) {
    const YAML::Node key = it->first;
    const std::string key_path = path.empty() ? key.Scalar() : path + "." + key.Scalar();
    if (!key.IsScalar()) {
      Error(key.Mark(), path, "a key must be a plain name, got " + Describe(key));
      continue;
    }
    const auto [where, inserted] = seen.emplace(key.Scalar(), key.Mark());
    if (!inserted) {
      Error(key.Mark(), key_path,
            "duplicate key (first at line " + std::to_string(where->second.line + 1) + ")");
      continue;
    }
    if (allowed != nullptr &&
        std::find(allowed->begin(), allowed->end(), key.Scalar()) == allowed->end()) {
      Error(key.Mark(), key_path, internal::UnknownKeyMessage("key", key.Scalar(), *allowed));
      continue;
    }
    entries.emplace_back(key, it->second);
  }
  return entries;
}

bool SweepReader::ReadString(const YAML::Node& node, const std::string& path, std::string* out) {
  if (!node.IsScalar()) {
    Error(node.Mark(), path, "expected a string, got " + Describe(node));
    return false;
  }
  *out = node.Scalar();
  return true;
}

void SweepReader::ReadSeeds(const YAML::Node& node, Sweep* sweep) {
  auto parse = [&](const YAML::Node& n, long long* v) {
    if (!n.IsScalar() || n.Tag() == "!") return false;
    std::istringstream in(n.Scalar());
    in >> *v;
    return !in.fail() && in.eof();
  };
  long long v = 0;
  if (node.IsScalar()) {
    if (!parse(node, &v)) {
      Error(node.Mark(), "seeds", "expected a seed count or a list of seeds, got " + Describe(node));
    } else if (v < 1 || v > 1000000) {
      Error(node.Mark(), "seeds", "seed count must be between 1 and 1000000, got " + node.Scalar());
    } else {
      for (long long s = 0; s < v; ++s) sweep->seeds.push_back(static_cast<std::uint64_t>(s));
    }
    return;
  }
  if (!node.IsSequence()) {
    Error(node.Mark(), "seeds", "expected a seed count or a list of seeds, got " + Describe(node));
    return;
  }
  if (node.size() == 0) {
    Error(node.Mark(), "seeds", "the list of seeds is empty");
    return;
  }
  std::map<long long, int> seen;
  for (std::size_t i = 0; i < node.size(); ++i) {
    const std::string path = "seeds[" + std::to_string(i) + "]";
    if (!parse(node[i], &v)) {
      Error(node[i].Mark(), path, "expected a non-negative integer seed, got " + Describe(node[i]));
    } else if (v < 0) {
      Error(node[i].Mark(), path, "seed must be non-negative, got " + node[i].Scalar());
    } else if (!seen.emplace(v, node[i].Mark().line + 1).second) {
      Error(node[i].Mark(), path, "seed " + node[i].Scalar() + " is listed twice");
    } else {
      sweep->seeds.push_back(static_cast<std::uint64_t>(v));
    }
  }
}

void SweepReader::ReadExperiment(const YAML::Node& key, const YAML::Node& value,
                                 const ExperimentConfig& base, const Origins& base_origins,
                                 std::vector<SweepExperiment>* out,
                                 std::vector<YAML::Mark>* marks) {
  static const std::vector<std::string> kAllowed = {"paper", "label", "description", "set", "grid"};
  const std::string name = key.Scalar();
  const std::string path = "experiments." + name;
  if (!IsValidName(name)) {
    Error(key.Mark(), path, "experiment names use only letters, digits, '_', '-' and '.'");
    return;
  }
  if (!value.IsMap() && !value.IsNull()) {
    Error(value.Mark(), path, "expected a map (paper, label, description, set, grid), got " +
                                  Describe(value));
    return;
  }
  SweepExperiment experiment;
  experiment.name = name;
  experiment.base_name = name;
  ExperimentConfig config = base;
  Origins origins = base_origins;
  YAML::Node grid;
  bool has_grid = false;
  std::string grid_path;
  if (value.IsMap()) {
    for (const auto& [k, v] : Entries(value, path, &kAllowed)) {
      const std::string field = k.Scalar();
      const std::string field_path = path + "." + field;
      if (field == "paper") {
        std::vector<YAML::Node> codes;
        if (v.IsSequence()) {
          for (std::size_t i = 0; i < v.size(); ++i) codes.push_back(v[i]);
        } else {
          codes.push_back(v);
        }
        for (const YAML::Node& c : codes) {
          if (!c.IsScalar() || !IsPaperCode(c.Scalar())) {
            Error(c.Mark(), field_path, "expected a paper code like E2, got " + Describe(c));
            continue;
          }
          const auto [owner, inserted] = paper_owner_.emplace(c.Scalar(), name);
          if (!inserted) {
            Error(c.Mark(), field_path,
                  "paper code " + c.Scalar() + " already belongs to experiment '" + owner->second +
                      "'");
            continue;
          }
          experiment.paper_codes.push_back(c.Scalar());
        }
      } else if (field == "label") {
        ReadString(v, field_path, &experiment.label);
      } else if (field == "description") {
        ReadString(v, field_path, &experiment.description);
      } else if (field == "set") {
        internal::ConfigWriter writer(&map_, sink_, &origins);
        writer.ApplyMap(v, &config, field_path, "");
      } else if (field == "grid") {
        grid = v;
        has_grid = true;
        grid_path = field_path;
      }
    }
  }

  const Origin fallback = OriginAt(key.Mark(), path);
  if (!has_grid) {
    ApplyOverridesBlock(&config, &origins);
    internal::CheckConsistency(config, origins, fallback, sink_);
    experiment.config = std::move(config);
    out->push_back(std::move(experiment));
    marks->push_back(key.Mark());
    return;
  }

  // Grid: the product of the value lists, in key order, last key fastest.
  if (!grid.IsMap() || grid.size() == 0) {
    Error(grid.Mark(), grid_path,
          "expected a map from setting to a list of values, got " + Describe(grid));
    return;
  }
  std::vector<std::pair<YAML::Node, YAML::Node>> axes = Entries(grid, grid_path, nullptr);
  for (const auto& [k, v] : axes) {
    if (!v.IsSequence() || v.size() == 0) {
      Error(v.Mark().is_null() ? k.Mark() : v.Mark(), grid_path + "." + k.Scalar(),
            "expected a non-empty list of values, got " + Describe(v));
      return;
    }
  }
  std::vector<std::size_t> index(axes.size(), 0);
  while (true) {
    SweepExperiment point = experiment;
    ExperimentConfig point_config = config;
    Origins point_origins = origins;
    internal::ConfigWriter writer(&map_, sink_, &point_origins);
    bool ok = true;
    std::string suffix;
    for (std::size_t a = 0; a < axes.size(); ++a) {
      const YAML::Node& axis_key = axes[a].first;
      const YAML::Node element = axes[a].second[index[a]];
      // Errors point at the element; the key path names the setting and the element's index.
      // ApplyKey's answer, not the sink's size: the sink keeps one copy of an error, and a bad
      // key's error is the same at every point.
      if (!writer.ApplyKey(axis_key.Scalar(), axis_key.Mark(), element, &point_config, grid_path,
                           "")) {
        ok = false;
        continue;
      }
      // Read back what was set, as ResolvedConfigText would print it.
      const google::protobuf::Message* holder = &point_config;
      const google::protobuf::FieldDescriptor* field = nullptr;
      std::string rest = axis_key.Scalar();
      while (true) {
        const std::size_t dot = rest.find('.');
        field = holder->GetDescriptor()->FindFieldByName(rest.substr(0, dot));
        if (dot == std::string::npos) break;
        holder = &holder->GetReflection()->GetMessage(*holder, field);
        rest = rest.substr(dot + 1);
      }
      std::string text = field->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE &&
                                 !field->is_repeated()
                             ? std::to_string(index[a])
                             : internal::FieldText(*holder, field, /*exact=*/false);
      text.erase(std::remove(text.begin(), text.end(), ' '), text.end());
      point.grid_point.emplace_back(axis_key.Scalar(), text);
      suffix += (suffix.empty() ? "" : ",") + axis_key.Scalar() + "=" + text;
    }
    if (ok) {
      point.name = name + "@" + suffix;
      ApplyOverridesBlock(&point_config, &point_origins);
      internal::CheckConsistency(point_config, point_origins, fallback, sink_);
      point.config = std::move(point_config);
      out->push_back(std::move(point));
      marks->push_back(key.Mark());
    }
    std::size_t a = axes.size();
    while (a > 0) {
      --a;
      if (++index[a] < axes[a].second.size()) break;
      index[a] = 0;
      if (a == 0) return;
    }
  }
}

void SweepReader::ReadFigure(const YAML::Node& key, const YAML::Node& value, const Sweep& sweep,
                             SweepFigure* figure) {
  static const std::vector<std::string> kAllowed = {"title", "kind", "experiments", "iterations"};
  static const std::vector<std::string> kKinds = {"cost", "distance", "unstable"};
  figure->name = key.Scalar();
  const std::string path = "figures." + figure->name;
  if (!IsValidName(figure->name)) {
    Error(key.Mark(), path, "figure names use only letters, digits, '_', '-' and '.'");
  }
  if (!value.IsMap()) {
    Error(value.Mark().is_null() ? key.Mark() : value.Mark(), path,
          "expected a map (title, kind, experiments, iterations), got " + Describe(value));
    return;
  }
  YAML::Node iterations;
  bool has_iterations = false;
  bool has_kind = false;
  bool has_experiments = false;
  for (const auto& [k, v] : Entries(value, path, &kAllowed)) {
    const std::string field = k.Scalar();
    const std::string field_path = path + "." + field;
    if (field == "title") {
      ReadString(v, field_path, &figure->title);
    } else if (field == "kind") {
      has_kind = true;
      std::vector<YAML::Node> kinds;
      if (v.IsSequence()) {
        for (std::size_t i = 0; i < v.size(); ++i) kinds.push_back(v[i]);
      } else {
        kinds.push_back(v);
      }
      for (const YAML::Node& kind : kinds) {
        const std::string text = kind.IsScalar() ? kind.Scalar() : "";
        const auto found = std::find(kKinds.begin(), kKinds.end(), text);
        if (found == kKinds.end()) {
          Error(kind.Mark(), field_path,
                kind.IsScalar() ? internal::UnknownKeyMessage("figure kind", text, kKinds)
                                : "expected cost, distance or unstable, got " + Describe(kind));
          continue;
        }
        figure->kinds.push_back(static_cast<FigureKind>(found - kKinds.begin()));
      }
    } else if (field == "experiments") {
      has_experiments = true;
      if (!v.IsSequence() || v.size() == 0) {
        Error(v.Mark().is_null() ? k.Mark() : v.Mark(), field_path,
              "expected a non-empty list of experiment names, got " + Describe(v));
        continue;
      }
      std::vector<std::string> names;
      for (const SweepExperiment& e : sweep.experiments) names.push_back(e.name);
      std::vector<std::string> bases;
      for (const SweepExperiment& e : sweep.experiments) {
        if (bases.empty() || bases.back() != e.base_name) bases.push_back(e.base_name);
      }
      for (std::size_t i = 0; i < v.size(); ++i) {
        const YAML::Node n = v[i];
        const std::string element_path = field_path + "[" + std::to_string(i) + "]";
        if (!n.IsScalar()) {
          Error(n.Mark(), element_path, "expected an experiment name, got " + Describe(n));
          continue;
        }
        const std::string wanted = n.Scalar();
        bool found = false;
        for (const SweepExperiment& e : sweep.experiments) {
          if (e.name == wanted || (e.base_name == wanted && e.name != e.base_name)) {
            figure->experiments.push_back(e.name);
            found = true;
          }
        }
        if (!found) {
          Error(n.Mark(), element_path, internal::UnknownKeyMessage("experiment", wanted, bases));
        }
      }
    } else if (field == "iterations") {
      iterations = v;
      has_iterations = v.IsSequence() && v.size() > 0;
      if (!has_iterations) {
        Error(v.Mark().is_null() ? k.Mark() : v.Mark(), field_path,
              "expected a non-empty list of iterations, got " + Describe(v));
      }
    }
  }
  if (!has_experiments) Error(key.Mark(), path, "missing key 'experiments'");
  if (!has_kind) {
    figure->kinds = {FigureKind::kCost, FigureKind::kDistance, FigureKind::kUnstable};
  }
  int fewest = 0;
  for (const std::string& name : figure->experiments) {
    const int k = sweep.FindExperiment(name)->config.iterations();
    fewest = fewest == 0 ? k : std::min(fewest, k);
  }
  if (has_iterations) {
    if (std::find(figure->kinds.begin(), figure->kinds.end(), FigureKind::kDistance) ==
        figure->kinds.end()) {
      Error(iterations.Mark(), path + ".iterations", "iterations apply to distance figures only");
    }
    for (std::size_t i = 0; i < iterations.size(); ++i) {
      const YAML::Node n = iterations[i];
      const std::string element_path = path + ".iterations[" + std::to_string(i) + "]";
      int it = 0;
      std::istringstream in(n.IsScalar() ? n.Scalar() : "x");
      in >> it;
      if (!n.IsScalar() || n.Tag() == "!" || in.fail() || !in.eof()) {
        Error(n.Mark(), element_path, "expected an iteration number, got " + Describe(n));
      } else if (it < 1) {
        Error(n.Mark(), element_path, "iterations count from 1, got " + n.Scalar());
      } else if (fewest > 0 && it > fewest) {
        Error(n.Mark(), element_path,
              "iteration " + n.Scalar() + " is beyond the " + std::to_string(fewest) +
                  " iterations of the figure's shortest experiment");
      } else {
        figure->iterations.push_back(it);
      }
    }
  } else if (fewest > 0) {
    figure->iterations = {1, (fewest + 1) / 2, fewest};
    figure->iterations.erase(std::unique(figure->iterations.begin(), figure->iterations.end()),
                             figure->iterations.end());
  }
}

Sweep SweepReader::Read(const YAML::Node& root) {
  static const std::vector<std::string> kAllowed = {"name",    "seeds",       "defaults",
                                                    "overrides", "experiments", "figures",
                                                    "description"};
  Sweep sweep;
  if (!root.IsMap()) {
    Error(root.Mark(), "", "a sweep file is a map (name, seeds, defaults, experiments, figures), got " +
                               Describe(root));
    return sweep;
  }
  std::map<std::string, std::pair<YAML::Node, YAML::Node>> top;
  for (const auto& [k, v] : Entries(root, "", &kAllowed)) top[k.Scalar()] = {k, v};
  const YAML::Mark start = root.Mark();
  for (const char* required : {"name", "seeds", "experiments"}) {
    if (!top.count(required)) Error(start, "", std::string("missing key '") + required + "'");
  }
  if (top.count("name")) {
    const YAML::Node& v = top["name"].second;
    if (ReadString(v, "name", &sweep.name) && !IsValidName(sweep.name)) {
      Error(v.Mark(), "name", "sweep names use only letters, digits, '_', '-' and '.'");
    }
  }
  if (top.count("seeds")) ReadSeeds(top["seeds"].second, &sweep);

  ExperimentConfig base = DefaultExperimentConfig();
  Origins base_origins;
  if (top.count("defaults")) {
    internal::ConfigWriter writer(&map_, sink_, &base_origins);
    writer.ApplyMap(top["defaults"].second, &base, "defaults", "");
  }
  if (top.count("overrides")) {
    // Checked once against the defaults, so a bad key is reported once, not per experiment.
    overrides_ = top["overrides"].second;
    ExperimentConfig scratch = base;
    Origins scratch_origins = base_origins;
    const std::size_t before = sink_->size();
    internal::ConfigWriter writer(&map_, sink_, &scratch_origins);
    writer.ApplyMap(overrides_, &scratch, "overrides", "");
    overrides_valid_ = sink_->size() == before;
  }

  std::vector<YAML::Mark> marks;
  if (top.count("experiments")) {
    const YAML::Node& experiments = top["experiments"].second;
    if (!experiments.IsMap() || experiments.size() == 0) {
      Error(experiments.Mark().is_null() ? top["experiments"].first.Mark() : experiments.Mark(),
            "experiments", "expected a non-empty map of experiments, got " + Describe(experiments));
    } else {
      for (const auto& [k, v] : Entries(experiments, "experiments", nullptr)) {
        ReadExperiment(k, v, base, base_origins, &sweep.experiments, &marks);
      }
    }
  }
  // Names unique after grid expansion; identical configurations would share job ids.
  std::map<std::string, std::string> by_name;
  std::map<std::string, std::string> by_text;
  for (std::size_t i = 0; i < sweep.experiments.size(); ++i) {
    const SweepExperiment& e = sweep.experiments[i];
    const std::string path = "experiments." + e.base_name;
    if (!by_name.emplace(e.name, e.name).second) {
      Error(marks[i], path, "experiment name '" + e.name + "' is used twice");
      continue;
    }
    const auto [other, inserted] = by_text.emplace(CanonicalText(e.config), e.name);
    if (!inserted) {
      Error(marks[i], path,
            "'" + e.name + "' has the same resolved configuration as '" + other->second +
                "' (their jobs would share ids)");
    }
  }

  if (top.count("figures")) {
    const YAML::Node& figures = top["figures"].second;
    if (!figures.IsMap()) {
      Error(figures.Mark().is_null() ? top["figures"].first.Mark() : figures.Mark(), "figures",
            "expected a map of figure groups, got " + Describe(figures));
    } else {
      for (const auto& [k, v] : Entries(figures, "figures", nullptr)) {
        SweepFigure figure;
        ReadFigure(k, v, sweep, &figure);
        sweep.figures.push_back(std::move(figure));
      }
    }
  }
  return sweep;
}

}  // namespace

const char* FigureKindName(FigureKind kind) {
  switch (kind) {
    case FigureKind::kCost:
      return "cost";
    case FigureKind::kDistance:
      return "distance";
    case FigureKind::kUnstable:
      return "unstable";
  }
  return "?";
}

std::vector<Job> Sweep::Jobs() const {
  std::vector<Job> jobs;
  jobs.reserve(experiments.size() * seeds.size());
  for (std::size_t e = 0; e < experiments.size(); ++e) {
    for (std::uint64_t seed : seeds) {
      jobs.push_back(Job{static_cast<int>(e), experiments[e].name, seed,
                         JobId(experiments[e].config, seed)});
    }
  }
  return jobs;
}

const SweepExperiment* Sweep::FindExperiment(const std::string& wanted) const {
  for (const SweepExperiment& e : experiments) {
    if (e.name == wanted) return &e;
  }
  return nullptr;
}

Sweep LoadSweepText(const std::string& text, const std::string& source_name) {
  DiagnosticSink sink;
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    SourceMap map{source_name, 1, 0};
    int line = 0;
    int column = 0;
    map.Position(e.mark, &line, &column);
    sink.Add(source_name, line, column, "", "invalid YAML: " + e.msg);
    sink.ThrowIfAny();
  }
  SweepReader reader(source_name, &sink);
  Sweep sweep = reader.Read(root);
  sink.ThrowIfAny();
  sweep.source_path = source_name;
  sweep.source_text = text;
  return sweep;
}

namespace {

std::string ReadSweepFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw SweepError({Diagnostic{path, 0, 0, "", "cannot open the sweep file"}});
  }
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

}  // namespace

Sweep LoadSweepFile(const std::string& path) { return LoadSweepText(ReadSweepFile(path), path); }

Sweep LoadSweepFile(const std::string& path, const SweepDerivation& derivation) {
  const std::string text = ReadSweepFile(path);
  if (derivation.empty()) return LoadSweepText(text, path);
  return LoadSweepText(DeriveSweepText(text, path, derivation), path + " (with --name/--set)");
}

Status LoadSweep(const std::string& path, const SweepDerivation& derivation, Sweep* out) {
  try {
    *out = LoadSweepFile(path, derivation);
  } catch (const SweepError& e) {
    return Status::InvalidArgument(e.what());
  }
  return Status::Ok();
}

Status SelectExperiments(const Sweep& sweep, const std::string& name,
                         std::vector<const SweepExperiment*>* out) {
  out->clear();
  for (const SweepExperiment& e : sweep.experiments) {
    if (name.empty() || e.name == name || e.base_name == name) out->push_back(&e);
  }
  if (!out->empty()) return Status::Ok();
  std::vector<std::string> names;
  for (const SweepExperiment& e : sweep.experiments) {
    if (names.empty() || names.back() != e.base_name) names.push_back(e.base_name);
    if (e.name != e.base_name) names.push_back(e.name);
  }
  return Status::NotFound(internal::UnknownKeyMessage("experiment", name, names));
}

std::string DeriveSweepText(const std::string& text, const std::string& source_name,
                            const SweepDerivation& derivation) {
  if (derivation.empty()) return text;
  auto refuse = [&source_name](const std::string& key, const std::string& message) {
    throw SweepError({Diagnostic{source_name, 0, 0, key, message}});
  };
  const Sweep original = LoadSweepText(text, source_name);  // the file itself must be valid
  // Each override as `train --set` checks it (same keys, same messages).
  ExperimentConfig probe = DefaultExperimentConfig();
  ApplyOverrides(&probe, derivation.overrides);

  const YAML::Node root = YAML::Load(text);
  if (!derivation.overrides.empty() && root["overrides"]) {
    refuse("overrides", "the file already has an 'overrides' block; add the settings there "
                        "instead of using --set");
  }
  std::vector<std::string> lines;
  for (std::size_t start = 0; start <= text.size();) {
    const std::size_t end = text.find('\n', start);
    lines.push_back(text.substr(start, end == std::string::npos ? std::string::npos : end - start));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  if (!lines.empty() && lines.back().empty()) lines.pop_back();  // the final newline

  if (!derivation.name.empty()) {
    if (!IsValidName(derivation.name)) {
      refuse("name", "--name '" + derivation.name +
                         "': sweep names use only letters, digits, '_', '-' and '.'");
    }
    for (auto it = root.begin(); it != root.end(); ++it) {
      if (it->first.Scalar() != "name") continue;
      const YAML::Mark key = it->first.Mark();
      if (it->second.Mark().line != key.line || key.column != 0 ||
          key.line >= static_cast<int>(lines.size())) {
        refuse("name", "--name needs the sweep's 'name: ...' on one line of its own");
      }
      lines[static_cast<std::size_t>(key.line)] =
          "name: " + derivation.name + "  # derived from sweep '" + original.name + "' (--name)";
    }
  }
  std::string derived;
  for (const std::string& line : lines) derived += line + "\n";
  if (!derivation.overrides.empty()) {
    derived += "\n# Added on the command line (--set): applied after every experiment's own "
               "settings.\noverrides:\n";
    for (const std::string& assignment : derivation.overrides) {
      const std::size_t eq = assignment.find('=');  // ApplyOverrides checked the form
      derived += "  " + assignment.substr(0, eq) + ": " + assignment.substr(eq + 1) + "\n";
    }
  }
  LoadSweepText(derived, source_name + " (with --name/--set)");  // throws if the result is bad
  return derived;
}

}  // namespace gps::config
