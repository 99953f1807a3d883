#include "gps/config/sweep.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <unordered_map>

#include "gps/base/hash.h"
#include "gps/base/text.h"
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
  return "'" + Excerpt(node.Scalar()) + "'";
}

constexpr std::int64_t kUnbounded = std::numeric_limits<std::int64_t>::max();

// a * b, or kUnbounded if that overflows (counts of points and jobs, which may be absurd).
std::int64_t SaturatingProduct(std::int64_t a, std::int64_t b) {
  return b != 0 && a > kUnbounded / b ? kUnbounded : a * b;
}

std::string CountText(std::int64_t n) {
  return n == kUnbounded ? "more than 9.2e18" : std::to_string(n);
}

// " (raise it with --max-jobs N)": how a limit that refused an input is raised.
std::string RaiseWith(const char* option) {
  return std::string(" (raise it with ") + option + " N)";
}

// Walks the YAML tree without recursion, counting every node (an alias once per use: that is how
// often the reader visits it) and the nesting of maps and lists. Stops at the first limit
// exceeded and reports it there; returns false then.
bool CheckTreeSize(const YAML::Node& root, const SweepLimits& limits, const SourceMap& map,
                   DiagnosticSink* sink) {
  std::vector<std::pair<YAML::Node, int>> pending = {{root, root.IsMap() || root.IsSequence()}};
  std::int64_t nodes = 0;
  while (!pending.empty()) {
    // Not a structured binding: clang 14 (the fuzz build) cannot capture one in a lambda.
    const YAML::Node node = pending.back().first;
    const int depth = pending.back().second;
    pending.pop_back();
    auto refuse = [&](const std::string& message) {
      int line = 0;
      int column = 0;
      map.Position(node.Mark(), &line, &column);
      sink->Add(map.source, line, column, "", message);
      return false;
    };
    if (++nodes > limits.yaml_nodes) {
      return refuse("the file has more than " + std::to_string(limits.yaml_nodes) +
                    " YAML nodes (an alias counts once per use)" + RaiseWith("--max-yaml-nodes"));
    }
    if (depth > limits.yaml_depth) {
      return refuse("maps and lists nested more than " + std::to_string(limits.yaml_depth) +
                    " deep" + RaiseWith("--max-yaml-depth"));
    }
    auto push = [&](const YAML::Node& child) {
      pending.emplace_back(child, child.IsMap() || child.IsSequence() ? depth + 1 : depth);
    };
    if (node.IsMap()) {
      for (auto it = node.begin(); it != node.end(); ++it) {
        push(it->first);
        push(it->second);
      }
    } else if (node.IsSequence()) {
      for (auto it = node.begin(); it != node.end(); ++it) push(*it);
    }
  }
  return true;
}

// The points an experiment entry of a sweep file expands to, counted without expanding: the
// product of its grid's list lengths (1 without a grid). A malformed grid counts as 1 point; the
// reader reports it.
struct GridSize {
  bool has_grid = false;
  YAML::Mark mark;
  std::int64_t points = 1;
  std::string factors;  // "50 x 50 x 50"
};

GridSize CountGrid(const YAML::Node& experiment) {
  GridSize size;
  if (!experiment.IsMap()) return size;
  YAML::Node grid;
  for (auto it = experiment.begin(); it != experiment.end(); ++it) {
    if (it->first.IsScalar() && it->first.Scalar() == "grid") {
      grid = it->second;
      break;
    }
  }
  if (!grid.IsDefined() || !grid.IsMap()) return size;
  size.has_grid = true;
  size.mark = grid.Mark();
  std::size_t axes = 0;
  for (auto it = grid.begin(); it != grid.end(); ++it, ++axes) {
    const std::int64_t values = it->second.IsSequence() && it->second.size() > 0
                                    ? static_cast<std::int64_t>(it->second.size())
                                    : 1;
    size.points = SaturatingProduct(size.points, values);
    if (axes < 8) size.factors += (axes ? " x " : "") + std::to_string(values);
  }
  if (axes > 8) size.factors += " x ... (" + std::to_string(axes) + " settings)";
  return size;
}

// Reads one sweep file, collecting diagnostics.
class SweepReader {
 public:
  SweepReader(const std::string& source, const SweepLimits& limits, DiagnosticSink* sink)
      : map_{source, 1, 0}, limits_(limits), sink_(sink) {}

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
  // Whether the experiments (grids expanded) and their jobs stay within the limits, counted
  // before anything is expanded; reports each limit exceeded.
  bool WithinLimits(const YAML::Node& experiments_key, const YAML::Node& experiments,
                    std::size_t seeds);
  void ReadFigure(const YAML::Node& key, const YAML::Node& value, const Sweep& sweep,
                  SweepFigure* figure);

  // Applies the top-level `overrides` (if valid) on top of an experiment's own settings.
  void ApplyOverridesBlock(ExperimentConfig* config, Origins* origins) {
    if (!overrides_valid_) return;
    internal::ConfigWriter writer(&map_, sink_, origins);
    writer.ApplyMap(overrides_, config, "overrides", "");
  }

  SourceMap map_;
  SweepLimits limits_;
  DiagnosticSink* sink_;
  std::map<std::string, std::string> paper_owner_;  // paper code → experiment
  // For the figures: experiment indices by name, and a grid's points by its base name, in order.
  std::unordered_map<std::string, std::vector<std::size_t>> experiments_by_name_;
  std::vector<std::string> base_names_;
  YAML::Node overrides_;          // the top-level `overrides` map, if any
  bool overrides_valid_ = false;  // it applied without errors to the defaults (checked once)
};

std::vector<std::pair<YAML::Node, YAML::Node>> SweepReader::Entries(
    const YAML::Node& map, const std::string& path, const std::vector<std::string>* allowed) {
  std::vector<std::pair<YAML::Node, YAML::Node>> entries;
  std::map<std::string, YAML::Mark> seen;
  for (auto it = map.begin(); it != map.end() && !sink_->full(); ++it) {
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
      Error(node.Mark(), "seeds",
            "expected a seed count or a list of seeds, got " + Describe(node));
    } else if (v < 1 || v > 1000000) {
      Error(node.Mark(), "seeds",
            "seed count must be between 1 and 1000000, got " + Excerpt(node.Scalar()));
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
  for (std::size_t i = 0; i < node.size() && !sink_->full(); ++i) {
    const std::string path = "seeds[" + std::to_string(i) + "]";
    if (!parse(node[i], &v)) {
      Error(node[i].Mark(), path, "expected a non-negative integer seed, got " + Describe(node[i]));
    } else if (v < 0) {
      Error(node[i].Mark(), path, "seed must be non-negative, got " + Excerpt(node[i].Scalar()));
    } else if (!seen.emplace(v, node[i].Mark().line + 1).second) {
      Error(node[i].Mark(), path, "seed " + Excerpt(node[i].Scalar()) + " is listed twice");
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
    Error(value.Mark(), path,
          "expected a map (paper, label, description, set, grid), got " + Describe(value));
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
                  "paper code " + Excerpt(c.Scalar()) + " already belongs to experiment '" +
                      owner->second + "'");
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

bool SweepReader::WithinLimits(const YAML::Node& experiments_key, const YAML::Node& experiments,
                               std::size_t seeds) {
  // Entries first: each costs a grid count below.
  const auto entries = static_cast<std::int64_t>(experiments.size());
  if (entries > limits_.experiments) {
    Error(experiments_key.Mark(), "experiments",
          std::to_string(entries) + " experiments, more than the limit of " +
              std::to_string(limits_.experiments) + RaiseWith("--max-experiments"));
    return false;
  }
  bool within = true;
  std::int64_t points = 0;
  for (auto it = experiments.begin(); it != experiments.end(); ++it) {
    const GridSize grid = CountGrid(it->second);
    if (grid.has_grid && grid.points > limits_.grid_points) {
      Error(grid.mark, "experiments." + it->first.Scalar() + ".grid",
            "the grid has " + grid.factors + " = " + CountText(grid.points) +
                " points, more than the limit of " + std::to_string(limits_.grid_points) +
                RaiseWith("--max-grid-points"));
      within = false;
    }
    points = grid.points > kUnbounded - points ? kUnbounded : points + grid.points;
  }
  // Experiments are the costly unit (each is expanded, identified and stored with its whole
  // configuration), so they are bounded after expansion too. (Beyond a grid's limit, that grid's
  // message says it all.)
  if (within && points > limits_.experiments) {
    Error(experiments_key.Mark(), "experiments",
          "the sweep expands to " + CountText(points) + " experiments, more than the limit of " +
              std::to_string(limits_.experiments) + RaiseWith("--max-experiments"));
    within = false;
  }
  // A seed list that did not load counts as one seed (its own error is reported).
  const auto seed_count = static_cast<std::int64_t>(std::max<std::size_t>(seeds, 1));
  const std::int64_t jobs = SaturatingProduct(points, seed_count);
  if (within && jobs > limits_.jobs) {
    Error(experiments_key.Mark(), "experiments",
          "the sweep expands to " + CountText(points) + " experiments x " +
              std::to_string(seed_count) + (seed_count == 1 ? " seed = " : " seeds = ") +
              CountText(jobs) + " jobs, more than the limit of " + std::to_string(limits_.jobs) +
              RaiseWith("--max-jobs"));
    within = false;
  }
  return within;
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
      for (std::size_t i = 0; i < v.size() && !sink_->full(); ++i) {
        const YAML::Node n = v[i];
        const std::string element_path = field_path + "[" + std::to_string(i) + "]";
        if (!n.IsScalar()) {
          Error(n.Mark(), element_path, "expected an experiment name, got " + Describe(n));
          continue;
        }
        // An experiment by its name, or every point of a grid by the grid's name.
        const auto found = experiments_by_name_.find(n.Scalar());
        if (found == experiments_by_name_.end()) {
          Error(n.Mark(), element_path,
                internal::UnknownKeyMessage("experiment", n.Scalar(), base_names_));
          continue;
        }
        for (std::size_t index : found->second) {
          figure->experiments.push_back(sweep.experiments[index].name);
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
    const int k = sweep.experiments[experiments_by_name_.at(name).front()].config.iterations();
    fewest = fewest == 0 ? k : std::min(fewest, k);
  }
  if (has_iterations) {
    if (std::find(figure->kinds.begin(), figure->kinds.end(), FigureKind::kDistance) ==
        figure->kinds.end()) {
      Error(iterations.Mark(), path + ".iterations", "iterations apply to distance figures only");
    }
    for (std::size_t i = 0; i < iterations.size() && !sink_->full(); ++i) {
      const YAML::Node n = iterations[i];
      const std::string element_path = path + ".iterations[" + std::to_string(i) + "]";
      int it = 0;
      std::istringstream in(n.IsScalar() ? n.Scalar() : "x");
      in >> it;
      if (!n.IsScalar() || n.Tag() == "!" || in.fail() || !in.eof()) {
        Error(n.Mark(), element_path, "expected an iteration number, got " + Describe(n));
      } else if (it < 1) {
        Error(n.Mark(), element_path, "iterations count from 1, got " + Excerpt(n.Scalar()));
      } else if (fewest > 0 && it > fewest) {
        Error(n.Mark(), element_path,
              "iteration " + Excerpt(n.Scalar()) + " is beyond the " + std::to_string(fewest) +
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
  static const std::vector<std::string> kAllowed = {
      "name", "seeds", "defaults", "overrides", "experiments", "figures", "description"};
  Sweep sweep;
  if (!root.IsMap()) {
    Error(root.Mark(), "",
          "a sweep file is a map (name, seeds, defaults, experiments, figures), got " +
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
  // The same rule as an experiment's description: one schema for every key.
  if (top.count("description")) {
    ReadString(top["description"].second, "description", &sweep.description);
  }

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
    } else if (!WithinLimits(top["experiments"].first, experiments, sweep.seeds.size())) {
      return sweep;  // refused before any expansion; nothing else is worth reading
    } else {
      for (const auto& [k, v] : Entries(experiments, "experiments", nullptr)) {
        ReadExperiment(k, v, base, base_origins, &sweep.experiments, &marks);
      }
    }
  }
  // Names unique after grid expansion; identical configurations would share job ids (compared by
  // the hash of their canonical text, as the job ids are: a grid of 100,000 points keeps 100,000
  // short hashes, not 100,000 texts).
  std::map<std::string, std::string> by_hash;
  for (std::size_t i = 0; i < sweep.experiments.size(); ++i) {
    const SweepExperiment& e = sweep.experiments[i];
    const std::string path = "experiments." + e.base_name;
    auto& indices = experiments_by_name_[e.name];
    if (!indices.empty()) {
      Error(marks[i], path, "experiment name '" + e.name + "' is used twice");
      continue;
    }
    indices.push_back(i);
    if (e.name != e.base_name) experiments_by_name_[e.base_name].push_back(i);
    if (base_names_.empty() || base_names_.back() != e.base_name)
      base_names_.push_back(e.base_name);
    const auto [other, inserted] = by_hash.emplace(Blake2b128Hex(CanonicalText(e.config)), e.name);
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
    case FigureKind::kCost: return "cost";
    case FigureKind::kDistance: return "distance";
    case FigureKind::kUnstable: return "unstable";
  }
  return "?";
}

std::vector<Job> Sweep::Jobs() const {
  std::vector<Job> jobs;
  jobs.reserve(experiments.size() * seeds.size());
  for (std::size_t e = 0; e < experiments.size(); ++e) {
    const std::string text = CanonicalText(experiments[e].config);
    for (std::uint64_t seed : seeds) {
      jobs.push_back(
          Job{static_cast<int>(e), experiments[e].name, seed, JobIdOfCanonicalText(text, seed)});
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

SweepLimits SweepLimits::Unbounded() {
  SweepLimits limits;
  limits.file_bytes = kUnbounded;
  limits.yaml_depth = std::numeric_limits<int>::max();
  limits.yaml_nodes = kUnbounded;
  limits.experiments = kUnbounded;
  limits.grid_points = kUnbounded;
  limits.jobs = kUnbounded;
  return limits;
}

Sweep LoadSweepText(const std::string& text, const std::string& source_name,
                    const SweepLimits& limits) {
  DiagnosticSink sink;
  const auto refuse = [&](const std::string& message) {
    sink.Add(source_name, 0, 0, "", message);
    sink.ThrowIfAny();
  };
  if (static_cast<std::int64_t>(text.size()) > limits.file_bytes) {
    refuse("the file has " + std::to_string(text.size()) + " bytes, more than the limit of " +
           std::to_string(limits.file_bytes) + RaiseWith("--max-sweep-bytes"));
  }
  // Validated once, here, where the text enters: everything after (YAML, protobuf strings, the
  // store, the terminal) may take it as UTF-8.
  if (const TextFault fault = FindTextFault(text); !fault.ok()) {
    refuse("not UTF-8 at byte " + std::to_string(fault.byte) + " (line " +
           std::to_string(fault.line) + "): " + fault.why);
  }
  const SourceMap map{source_name, 1, 0};
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    int line = 0;
    int column = 0;
    map.Position(e.mark, &line, &column);
    // yaml-cpp's messages may quote the offending character: escaped, like all input.
    sink.Add(source_name, line, column, "", "invalid YAML: " + Excerpt(e.msg, 120));
    sink.ThrowIfAny();
  }
  if (!CheckTreeSize(root, limits, map, &sink)) sink.ThrowIfAny();
  SweepReader reader(source_name, limits, &sink);
  Sweep sweep = reader.Read(root);
  sink.ThrowIfAny();
  sweep.source_path = source_name;
  sweep.source_text = text;
  return sweep;
}

namespace {

// The file's bytes; at most one byte more than the limit is read (LoadSweepText refuses the rest),
// so a huge file (or /dev/zero) costs no more than the limit.
std::string ReadSweepFile(const std::string& path, const SweepLimits& limits) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw SweepError({Diagnostic{path, 0, 0, "", "cannot open the sweep file"}});
  }
  const std::int64_t most = limits.file_bytes == kUnbounded ? kUnbounded : limits.file_bytes + 1;
  std::string text;
  char buffer[64 * 1024];
  while (in && static_cast<std::int64_t>(text.size()) < most) {
    const std::int64_t want =
        std::min<std::int64_t>(sizeof buffer, most - static_cast<std::int64_t>(text.size()));
    in.read(buffer, want);
    text.append(buffer, static_cast<std::size_t>(in.gcount()));
  }
  if (in.bad()) throw SweepError({Diagnostic{path, 0, 0, "", "cannot read the sweep file"}});
  if (static_cast<std::int64_t>(text.size()) > limits.file_bytes) {
    throw SweepError(
        {Diagnostic{path, 0, 0, "",
                    "the file is larger than the limit of " + std::to_string(limits.file_bytes) +
                        " bytes" + RaiseWith("--max-sweep-bytes")}});
  }
  return text;
}

}  // namespace

Sweep LoadSweepFile(const std::string& path, const SweepLimits& limits) {
  return LoadSweepText(ReadSweepFile(path, limits), path, limits);
}

Sweep LoadSweepFile(const std::string& path, const SweepDerivation& derivation,
                    const SweepLimits& limits) {
  const std::string text = ReadSweepFile(path, limits);
  if (derivation.empty()) return LoadSweepText(text, path, limits);
  return LoadSweepText(DeriveSweepText(text, path, derivation, limits),
                       path + " (with --name/--set)", limits);
}

Status LoadSweep(const std::string& path, const SweepDerivation& derivation, Sweep* out,
                 const SweepLimits& limits) {
  try {
    *out = LoadSweepFile(path, derivation, limits);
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
                            const SweepDerivation& derivation, const SweepLimits& limits) {
  if (derivation.empty()) return text;
  auto refuse = [&source_name](const std::string& key, const std::string& message) {
    throw SweepError({Diagnostic{source_name, 0, 0, key, message}});
  };
  const Sweep original = LoadSweepText(text, source_name, limits);  // the file itself must be valid
  // Each override as `train --set` checks it (same keys, same messages).
  ExperimentConfig probe = DefaultExperimentConfig();
  ApplyOverrides(&probe, derivation.overrides);

  const YAML::Node root = YAML::Load(text);
  if (!derivation.overrides.empty() && root["overrides"]) {
    refuse("overrides",
           "the file already has an 'overrides' block; add the settings there "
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
      refuse("name", "--name '" + Excerpt(derivation.name) +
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
    derived +=
        "\n# Added on the command line (--set): applied after every experiment's own "
        "settings.\noverrides:\n";
    for (const std::string& assignment : derivation.overrides) {
      const std::size_t eq = assignment.find('=');  // ApplyOverrides checked the form
      derived += "  " + assignment.substr(0, eq) + ": " + assignment.substr(eq + 1) + "\n";
    }
  }
  // Throws if the result is bad (a --set value that is not UTF-8, a derived sweep over a limit).
  LoadSweepText(derived, source_name + " (with --name/--set)", limits);
  return derived;
}

}  // namespace gps::config
