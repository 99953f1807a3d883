#include "gps/report/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <ostream>
#include <set>
#include <sstream>
#include <stdexcept>

#include "gnuplot.h"
#include "gps/base/text.h"
#include "gps/report/figures.h"
#include "text_helpers.h"

namespace gps::report {
namespace {

using internal::CsvRow;

namespace fs = std::filesystem;
using config::FigureKind;

// ---- formatting ---------------------------------------------------------------------------------

std::string Number(double value) {
  if (std::isnan(value)) return "";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.10g", value);
  return buffer;
}

// Short form for the HTML tables.
std::string Short(double value) {
  if (std::isnan(value)) return "–";
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.3g", value);
  return buffer;
}

std::string Html(const std::string& text) { return gps::EscapeMarkup(text); }

// File names from figure names: keep [A-Za-z0-9_.-], replace the rest.
std::string FileStem(const std::string& name) {
  std::string out;
  for (char c : name) {
    const bool keep = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                      c == '_' || c == '.' || c == '-';
    out += keep ? c : '_';
  }
  return out.empty() || out[0] == '.' ? "_" + out : out;
}

// ---- the report's model
// --------------------------------------------------------------------------

struct Experiment {
  std::string name;
  std::string paper;  // codes joined by "/"
  std::string label;
  const config::ExperimentConfig* config = nullptr;  // null if the sweep does not know it
  double dt_s = 0.0;                                 // 0 if the sweep does not know the experiment
  const ExperimentData* data = nullptr;              // null: no data
  ExperimentSummary summary;
  bool has_data() const { return !summary.iterations.empty(); }
};

struct Level {
  std::string name;
  double value = 0.0;
};

struct Figure {
  std::string group;
  std::string title;
  FigureKind kind = FigureKind::kCost;
  std::string stem;                            // file stem in figures/
  std::vector<const Experiment*> experiments;  // as the group lists them (with data or not)
  std::vector<int> iterations;                 // distance panels
  bool policy = false;  // the global policy's figure (cost or unstable), not the samples'
};

// "cost", "policy-cost", ...: the kind as the file stem and the HTML heading name it.
std::string KindName(const Figure& f) {
  return std::string(f.policy ? "policy-" : "") + config::FigureKindName(f.kind);
}

std::string Legend(const Experiment& e) {
  return e.paper.empty() ? e.name : e.name + " (" + e.paper + ")";
}

// The legend titles of a figure's experiments with data (gps::report::LegendTitles: the varied
// setting named), in order.
std::vector<std::string> FigureLegends(const std::vector<const Experiment*>& experiments) {
  std::vector<std::string> names, papers;
  std::vector<const config::ExperimentConfig*> configs;
  for (const Experiment* e : experiments) {
    if (!e->has_data()) continue;
    names.push_back(e->name);
    papers.push_back(e->paper);
    configs.push_back(e->config);
  }
  return LegendTitles(names, papers, configs);
}

// First, middle and last iteration of a summary that have sample costs.
std::vector<const IterationSummary*> Milestones(const ExperimentSummary& summary) {
  std::vector<const IterationSummary*> with_data;
  for (const IterationSummary& s : summary.iterations) {
    if (s.sample_cost.count > 0) with_data.push_back(&s);
  }
  if (with_data.empty()) return {};
  // Always three entries (repeated when fewer iterations exist); each table cell names its
  // iteration.
  return {with_data.front(), with_data[(with_data.size() - 1) / 2], with_data.back()};
}

double FinalMedian(const ExperimentSummary& summary) {
  const auto milestones = Milestones(summary);
  return milestones.empty() ? std::nan("") : milestones.back()->sample_cost.median;
}

// ---- CSV
// ------------------------------------------------------------------------------------------

// The `rollouts` cell that ends every CSV row naming an iteration (gps/report/report.h), for rows
// built from something other than the iteration's summary (a seed's iteration, a distance step):
// the environment rollouts one run of `summary`'s experiment has flown through `iteration`,
// pre-training and demonstrations included. It is IterationSummary::env_samples_per_run, the count
// the rollouts x-axis plots, whatever ReportOptions::x_axis is; empty without data there.
std::string RolloutsCell(const ExperimentSummary& summary, int iteration) {
  const IterationSummary* s = FindIteration(summary, iteration);
  return s != nullptr ? Number(s->env_samples_per_run) : "";
}

// The median of `values` without NaN ("" if none is left), for the per-seed table.
std::string MedianText(const std::vector<double>& values) {
  const Band band = ComputeBand(values);
  return band.count > 0 ? Number(band.median) : "";
}

// seeds.csv: every seed's own numbers per iteration, so a statement about one seed can be checked
// (iterations.csv pools the seeds).
std::string SeedsCsv(const std::vector<Experiment>& experiments) {
  std::ostringstream out;
  CsvRow(out,
         {"experiment", "paper", "seed", "iteration", "samples", "cost_median", "cost_min",
          "cost_max", "unstable", "policy_evaluations", "policy_cost_median", "policy_unstable",
          "test_evaluations", "test_cost_median", "test_unstable", "rollouts"});
  for (const Experiment& e : experiments) {
    if (e.data == nullptr) continue;
    std::vector<const SeedRun*> seeds;
    for (const SeedRun& run : e.data->seeds) seeds.push_back(&run);
    std::sort(seeds.begin(), seeds.end(),
              [](const SeedRun* a, const SeedRun* b) { return a->seed < b->seed; });
    for (const SeedRun* run : seeds) {
      std::vector<const IterationData*> iterations;
      for (const IterationData& d : run->iterations) iterations.push_back(&d);
      std::sort(iterations.begin(), iterations.end(),
                [](const IterationData* a, const IterationData* b) {
                  return a->iteration < b->iteration;
                });
      for (const IterationData* d : iterations) {
        double lo = std::numeric_limits<double>::quiet_NaN(), hi = lo;
        for (double c : d->sample_cost) {
          if (std::isnan(c)) continue;
          lo = std::isnan(lo) ? c : std::min(lo, c);
          hi = std::isnan(hi) ? c : std::max(hi, c);
        }
        CsvRow(out, {e.name, e.paper, std::to_string(run->seed), std::to_string(d->iteration),
                     std::to_string(d->sample_cost.size()), MedianText(d->sample_cost),
                     std::isnan(lo) ? "" : Number(lo), std::isnan(hi) ? "" : Number(hi),
                     std::to_string(d->sample_unstable), std::to_string(d->policy_cost.size()),
                     MedianText(d->policy_cost),
                     d->policy_cost.empty() ? "" : std::to_string(d->policy_unstable),
                     std::to_string(d->test_cost.size()), MedianText(d->test_cost),
                     d->test_unstable >= 0 ? std::to_string(d->test_unstable) : "",
                     RolloutsCell(e.summary, d->iteration)});
      }
    }
  }
  return out.str();
}

std::string IterationsCsv(const std::vector<Experiment>& experiments) {
  std::ostringstream out;
  CsvRow(out, {"experiment",
               "paper",
               "iteration",
               "seeds",
               "samples",
               "cost_median",
               "cost_lower",
               "cost_upper",
               "cost_nan",
               "unstable",
               "unstable_percent",
               "seed_median",
               "seed_median_ci_lower",
               "seed_median_ci_upper",
               "policy_evaluations",
               "policy_cost_median",
               "policy_cost_lower",
               "policy_cost_upper",
               "policy_unstable_percent",
               "test_evaluations",
               "test_cost_median",
               "test_cost_lower",
               "test_cost_upper",
               "test_unstable_percent",
               "env_samples_per_run",
               "policy_variance_median",
               "policy_variance_lower",
               "policy_variance_upper",
               "rollouts"});
  for (const Experiment& e : experiments) {
    for (const IterationSummary& s : e.summary.iterations) {
      const bool seed = s.seed_median.has_value();
      CsvRow(out,
             {e.name,
              e.paper,
              std::to_string(s.iteration),
              std::to_string(s.seeds),
              std::to_string(s.samples),
              Number(s.sample_cost.median),
              Number(s.sample_cost.lower),
              Number(s.sample_cost.upper),
              std::to_string(s.sample_cost.dropped),
              std::to_string(s.sample_unstable),
              s.samples > 0 ? Number(s.sample_unstable_percent) : "",
              seed ? Number(s.seed_median->median) : "",
              seed ? Number(s.seed_median->lower) : "",
              seed ? Number(s.seed_median->upper) : "",
              std::to_string(s.policy_evaluations),
              Number(s.policy_cost.median),
              Number(s.policy_cost.lower),
              Number(s.policy_cost.upper),
              s.policy_evaluations > 0 ? Number(s.policy_unstable_percent) : "",
              std::to_string(s.test_evaluations),
              Number(s.test_cost.median),
              Number(s.test_cost.lower),
              Number(s.test_cost.upper),
              s.test_evaluations > 0 && s.test_unstable >= 0 ? Number(s.test_unstable_percent) : "",
              Number(s.env_samples_per_run),
              s.policy_variance.count > 0 ? Number(s.policy_variance.median) : "",
              s.policy_variance.count > 0 ? Number(s.policy_variance.lower) : "",
              s.policy_variance.count > 0 ? Number(s.policy_variance.upper) : "",
              Number(s.env_samples_per_run)});
    }
  }
  return out.str();
}

std::string DistancesCsv(const std::vector<Experiment>& experiments) {
  std::ostringstream out;
  CsvRow(out, {"experiment", "paper", "iteration", "time_step", "time_s", "trajectories",
               "distance_median", "distance_lower", "distance_upper", "rollouts"});
  for (const Experiment& e : experiments) {
    for (const DistanceSummary& d : e.summary.distances) {
      for (std::size_t t = 0; t < d.per_step.size(); ++t) {
        const Band& b = d.per_step[t];
        CsvRow(out, {e.name, e.paper, std::to_string(d.iteration), std::to_string(t),
                     e.dt_s > 0 ? Number(e.dt_s * static_cast<double>(t)) : "",
                     std::to_string(b.count), Number(b.median), Number(b.lower), Number(b.upper),
                     RolloutsCell(e.summary, d.iteration)});
      }
    }
  }
  return out.str();
}

std::string LevelsCsv(const std::vector<Experiment>& experiments,
                      const std::vector<Level>& levels) {
  std::ostringstream out;
  CsvRow(out, {"level_name", "level", "experiment", "paper", "first_iteration", "median_at_first",
               "env_samples_per_run", "rollouts"});
  for (const Level& level : levels) {
    for (const Experiment& e : experiments) {
      if (!e.has_data()) continue;
      const std::optional<int> first = FirstIterationAtLevel(e.summary, level.value);
      const IterationSummary* s = first ? FindIteration(e.summary, *first) : nullptr;
      CsvRow(out,
             {level.name, Number(level.value), e.name, e.paper, first ? std::to_string(*first) : "",
              s ? Number(s->sample_cost.median) : "", s ? Number(s->env_samples_per_run) : "",
              s ? Number(s->env_samples_per_run) : ""});
    }
  }
  return out.str();
}

// The summaries of `e` at the requested iterations (an iteration past the last → the last; without
// requests the first, middle and last), in request order, without repeats.
std::vector<const IterationSummary*> SnapshotRows(const Experiment& e,
                                                  const std::vector<int>& wanted) {
  if (wanted.empty()) {
    std::vector<const IterationSummary*> rows = Milestones(e.summary);
    rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
    return rows;
  }
  std::vector<const IterationSummary*> rows;
  for (int iteration : wanted) {
    const IterationSummary* s = FindIteration(e.summary, iteration);
    if (s == nullptr && !e.summary.iterations.empty() &&
        iteration > e.summary.iterations.back().iteration) {
      s = &e.summary.iterations.back();
    }
    if (s != nullptr && std::find(rows.begin(), rows.end(), s) == rows.end()) rows.push_back(s);
  }
  return rows;
}

std::string SnapshotCsv(const std::vector<Experiment>& experiments,
                        const std::vector<int>& wanted) {
  std::ostringstream out;
  CsvRow(out, {"experiment", "paper", "iteration", "seeds", "cost_median", "cost_lower",
               "cost_upper", "unstable_percent", "policy_cost_median", "policy_unstable_percent",
               "test_cost_median", "test_unstable_percent", "env_samples_per_run", "rollouts"});
  for (const Experiment& e : experiments) {
    if (!e.has_data()) continue;
    for (const IterationSummary* s : SnapshotRows(e, wanted)) {
      const bool policy = s->policy_evaluations > 0;
      const bool test = s->test_evaluations > 0 && s->test_unstable >= 0;
      CsvRow(out, {e.name, e.paper, std::to_string(s->iteration), std::to_string(s->seeds),
                   Number(s->sample_cost.median), Number(s->sample_cost.lower),
                   Number(s->sample_cost.upper), Number(s->sample_unstable_percent),
                   policy ? Number(s->policy_cost.median) : "",
                   policy ? Number(s->policy_unstable_percent) : "",
                   s->test_evaluations > 0 ? Number(s->test_cost.median) : "",
                   test ? Number(s->test_unstable_percent) : "", Number(s->env_samples_per_run),
                   Number(s->env_samples_per_run)});
    }
  }
  return out.str();
}

// "0.367 [0.301, 0.419]" with three significant digits, for the Markdown tables.
std::string BandMarkdown(const Band& band) {
  if (band.count == 0) return "–";
  return Short(band.median) + " [" + Short(band.lower) + ", " + Short(band.upper) + "]";
}

// Rollouts are whole flights (a mean over seeds only when seeds ran different lengths).
std::string Rollouts(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.0f", value);
  return buffer;
}

std::string Percent(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.0f %%", value);
  return buffer;
}

std::string TablesMarkdown(const config::Sweep& sweep, const std::vector<Experiment>& experiments,
                           const std::vector<int>& wanted, const std::vector<Level>& levels) {
  std::ostringstream md;
  md << "# Numbers of sweep `" << sweep.name << "`\n\n"
     << "Written by `gpsfarm report` (tables.md). Costs: median and central 68.27 % band of the "
        "pooled sample costs of all seeds; π_θ: the global policy, noise-free, from the training "
        "conditions and from the held-out conditions; rollouts: environment rollouts one run has "
        "flown through that iteration, pre-training and demonstrations included.\n\n"
     << "| experiment | paper | iteration | sample cost | unstable | π_θ cost (training) | "
        "π_θ unstable | π_θ cost (held-out) | π_θ unstable (held-out) | rollouts |\n"
     << "|---|---|---:|---|---:|---|---:|---|---:|---:|\n";
  for (const Experiment& e : experiments) {
    if (!e.has_data()) continue;
    for (const IterationSummary* s : SnapshotRows(e, wanted)) {
      const bool policy = s->policy_evaluations > 0;
      const bool test = s->test_evaluations > 0;
      md << "| " << e.name << " | " << e.paper << " | " << s->iteration << " | "
         << BandMarkdown(s->sample_cost) << " | " << Percent(s->sample_unstable_percent) << " | "
         << (policy ? BandMarkdown(s->policy_cost) : "–") << " | "
         << (policy ? Percent(s->policy_unstable_percent) : "–") << " | "
         << (test ? BandMarkdown(s->test_cost) : "–") << " | "
         << (test && s->test_unstable >= 0 ? Percent(s->test_unstable_percent) : "–") << " | "
         << Rollouts(s->env_samples_per_run) << " |\n";
    }
  }
  if (!levels.empty()) {
    md << "\n## First iteration at a cost level\n\n"
       << "| level | value | experiment | paper | first iteration | median there | rollouts |\n"
       << "|---|---:|---|---|---:|---:|---:|\n";
    for (const Level& level : levels) {
      for (const Experiment& e : experiments) {
        if (!e.has_data()) continue;
        const std::optional<int> first = FirstIterationAtLevel(e.summary, level.value);
        const IterationSummary* s = first ? FindIteration(e.summary, *first) : nullptr;
        md << "| " << level.name << " | " << Short(level.value) << " | " << e.name << " | "
           << e.paper << " | " << (first ? std::to_string(*first) : "never") << " | "
           << (s ? Short(s->sample_cost.median) : "–") << " | "
           << (s ? Rollouts(s->env_samples_per_run) : "–") << " |\n";
      }
    }
  }
  return md.str();
}

// ---- HTML
// -----------------------------------------------------------------------------------------

// "median [lower, upper]" for a table cell.
std::string BandText(const Band& band) {
  if (band.count == 0) return "–";
  return Short(band.median) + " <span class=band>[" + Short(band.lower) + ", " + Short(band.upper) +
         "]</span>";
}

std::string BandCell(const Band& band) { return "<td>" + BandText(band) + "</td>"; }

std::string FigureTable(const Figure& figure) {
  std::ostringstream t;
  t << "<table>\n";
  if (figure.kind == FigureKind::kDistance) {
    t << "<tr><th>experiment</th>";
    for (int k : figure.iterations) t << "<th>it. " << k << ", final step</th>";
    t << "</tr>\n";
    for (const Experiment* e : figure.experiments) {
      t << "<tr><td>" << Html(Legend(*e)) << "</td>";
      for (int k : figure.iterations) {
        const DistanceSummary* found = nullptr;
        for (const DistanceSummary& d : e->summary.distances) {
          if (d.iteration == k) found = &d;
        }
        if (found == nullptr || found->per_step.empty()) {
          t << "<td>–</td>";
        } else {
          t << BandCell(found->per_step.back());
        }
      }
      t << "</tr>\n";
    }
    t << "</table>\n<p class=note>Distance to the target [m] at the last time step: median "
         "[68.27 % band] over all sampled trajectories of all seeds.</p>\n";
    return t.str();
  }
  const bool cost = figure.kind == FigureKind::kCost;
  t << "<tr><th>experiment</th><th>seeds</th><th>first</th><th>middle</th><th>last</th></tr>\n";
  for (const Experiment* e : figure.experiments) {
    const auto milestones = Milestones(e->summary);
    t << "<tr><td>" << Html(Legend(*e)) << "</td>";
    if (milestones.empty()) {
      t << "<td colspan=4>no data</td></tr>\n";
      continue;
    }
    t << "<td>" << milestones.back()->seeds << "</td>";
    for (const IterationSummary* s : milestones) {
      t << "<td>it. " << s->iteration << ": ";
      if (figure.policy && cost) {
        t << BandText(s->policy_cost) << "<br>held-out: " << BandText(s->test_cost);
      } else if (figure.policy) {
        t << Short(s->policy_unstable_percent) << " %";
      } else {
        t << (cost ? BandText(s->sample_cost) : Short(s->sample_unstable_percent) + " %");
      }
      t << "</td>";
    }
    t << "</tr>\n";
  }
  t << "</table>\n<p class=note>"
    << (figure.policy
            ? (cost ? "Global-policy cost (noise-free, one rollout per condition) at the first, "
                      "middle and last iteration: median [68.27 % band] over the training "
                      "conditions of all seeds, then over the held-out conditions."
                    : "Unstable global-policy rollouts on the training conditions [%].")
        : cost ? "Sample cost at the first, middle and last iteration: median [68.27 % band] over "
                 "all sampled trajectories of all seeds."
               : "Unstable sampled trajectories [%] at the first, middle and last iteration.")
    << "</p>\n";
  return t.str();
}

std::string IndexHtml(const config::Sweep& sweep, const std::vector<Experiment>& experiments,
                      const std::vector<Figure>& figures,
                      const std::vector<std::string>& inline_svgs, const std::vector<Level>& levels,
                      const ReportOptions& options, const std::vector<std::string>& failed_stems) {
  std::ostringstream h;
  const std::string name = sweep.name.empty() ? "(unnamed sweep)" : sweep.name;
  h << "<!DOCTYPE html>\n<html lang=en>\n<head>\n<meta charset=utf-8>\n<title>gpsfarm report: "
    << Html(name) << "</title>\n<style>\n"
    << "body{font-family:'DejaVu Sans',Helvetica,Arial,sans-serif;margin:1.5em auto;"
       "max-width:1700px;padding:0 1em;color:#222}\n"
    << "h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em;"
       "margin-top:2em}\n"
    // Figures at the page's full width (up to their natural 1.5x), their table below: readable
    // at 1400 px, not thumbnails beside a table.
    << ".figure{margin:1em 0 2em}\n"
    << ".figure svg{display:block;width:100%;max-width:1440px;height:auto;border:1px solid #eee}\n"
    << ".gps-figure circle:hover{r:5}.gps-figure rect[fill-opacity]:hover{fill-opacity:1}\n"
    << "table{border-collapse:collapse;font-size:.9em}\n"
    << "th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left;white-space:nowrap}\n"
    << "th{background:#f3f3f3}.band{color:#666}.note{color:#555;font-size:.85em;max-width:40em}\n"
    << ".error{color:#b00}\nnav a{margin-right:.8em}\n"
    << "</style>\n</head>\n<body>\n<h1>gpsfarm report: sweep " << Html(name) << "</h1>\n";
  h << "<p class=note>Every curve: the median of the sample-trajectory costs (or distances) over "
       "all M&middot;N sampled trajectories of all seeds, and the central 68.27 % interval "
       "(quantiles "
    << kBandLowerQuantile << " and " << kBandUpperQuantile
    << ", Hyndman&ndash;Fan type 7, i.e. linear interpolation), "
       "as the thesis plots them. Data: <a href=\"iterations.csv\">iterations.csv</a>, "
       "<a href=\"seeds.csv\">seeds.csv</a> (each seed's own numbers), "
       "<a href=\"distances.csv\">distances.csv</a>, <a href=\"levels.csv\">levels.csv</a>, "
       "<a href=\"snapshot.csv\">snapshot.csv</a>, <a href=\"tables.md\">tables.md</a>.";
  if (options.seed_median_bootstrap) {
    char text[160];
    std::snprintf(text, sizeof(text),
                  " iterations.csv also holds the median over seeds with a %.4g %% percentile "
                  "bootstrap interval (B = %d, seed %llu).",
                  100.0 * options.bootstrap.confidence, options.bootstrap.resamples,
                  static_cast<unsigned long long>(options.bootstrap.seed));
    h << text;
  }
  h << "</p>\n";

  std::vector<std::string> missing;
  for (const Experiment& e : experiments) {
    if (!e.has_data()) missing.push_back(e.name);
  }
  if (!missing.empty()) {
    h << "<p class=error>No completed runs yet for: ";
    for (std::size_t i = 0; i < missing.size(); ++i) h << (i ? ", " : "") << Html(missing[i]);
    h << ".</p>\n";
  }

  if (!figures.empty()) {
    h << "<nav>";
    std::string previous;
    for (const Figure& f : figures) {
      if (f.group == previous) continue;
      previous = f.group;
      h << "<a href=\"#" << Html(FileStem(f.group)) << "\">" << Html(f.group) << "</a>";
    }
    h << "</nav>\n";
  }

  std::string group;
  for (std::size_t i = 0; i < figures.size(); ++i) {
    const Figure& f = figures[i];
    if (f.group != group) {
      group = f.group;
      h << "<h2 id=\"" << Html(FileStem(f.group)) << "\">" << Html(f.group)
        << (f.title.empty() ? "" : ": " + Html(f.title)) << "</h2>\n";
    }
    // The figure itself is drawn inline (gps/report/figures.h, the dashboard's figure); the
    // gnuplot files beside it are the print versions.
    h << "<div class=figure id=\"" << Html(f.stem) << "\">\n<h3>" << KindName(f) << "</h3>\n"
      << inline_svgs[i];
    if (options.figures) {
      const bool failed =
          std::find(failed_stems.begin(), failed_stems.end(), f.stem) != failed_stems.end();
      if (failed) {
        h << "<p class=error>" << Html(f.stem) << ": gnuplot failed (see figures/" << Html(f.stem)
          << ".gp)</p>\n";
      } else {
        h << "<p class=note>Print versions (gnuplot): <a href=\"figures/" << Html(f.stem)
          << ".svg\">SVG</a> &middot; <a href=\"figures/" << Html(f.stem)
          << ".png\">PNG</a> &middot; <a href=\"figures/" << Html(f.stem)
          << ".gp\">gnuplot script</a> &middot; <a href=\"figures/data/" << Html(f.stem)
          << ".dat\">data</a></p>\n";
      }
    }
    h << FigureTable(f) << "</div>\n";
  }

  if (!levels.empty()) {
    h << "<h2 id=levels>Cost levels</h2>\n<table>\n<tr><th>level</th><th>value</th>";
    for (const Experiment& e : experiments) {
      if (e.has_data()) h << "<th>" << Html(Legend(e)) << "</th>";
    }
    h << "</tr>\n";
    for (const Level& level : levels) {
      h << "<tr><td>" << Html(level.name) << "</td><td>" << Short(level.value) << "</td>";
      for (const Experiment& e : experiments) {
        if (!e.has_data()) continue;
        const std::optional<int> first = FirstIterationAtLevel(e.summary, level.value);
        if (!first) {
          h << "<td>never</td>";
        } else {
          char text[96];
          std::snprintf(text, sizeof(text), "it. %d (%.0f samples/run)", *first,
                        FindIteration(e.summary, *first)->env_samples_per_run);
          h << "<td>" << text << "</td>";
        }
      }
      h << "</tr>\n";
    }
    h << "</table>\n<p class=note>First iteration at which the median sample cost is at or below "
         "the level, and the environment rollouts one run had used by then (pre-training "
         "included).</p>\n";
  }

  h << "<h2 id=experiments>All experiments (last iteration)</h2>\n<table>\n<tr><th>experiment</th>"
       "<th>label</th><th>seeds</th><th>iteration</th><th>sample cost</th><th>unstable %</th>"
       "<th>global policy cost</th><th>held-out cost</th><th>samples/run</th></tr>\n";
  for (const Experiment& e : experiments) {
    h << "<tr><td>" << Html(Legend(e)) << "</td><td>" << Html(e.label) << "</td>";
    if (!e.has_data()) {
      h << "<td colspan=7>no data</td></tr>\n";
      continue;
    }
    const IterationSummary& s = e.summary.iterations.back();
    h << "<td>" << s.seeds << "</td><td>" << s.iteration << "</td>" << BandCell(s.sample_cost)
      << "<td>" << Short(s.sample_unstable_percent) << "</td>" << BandCell(s.policy_cost)
      << BandCell(s.test_cost) << "<td>" << Short(s.env_samples_per_run) << "</td></tr>\n";
  }
  h << "</table>\n</body>\n</html>\n";
  return h.str();
}

Status WriteFile(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) return Status::IoError("cannot write " + path.string());
  return Status::Ok();
}

}  // namespace

Status WriteReport(const ReportInput& input, const std::string& out_dir, std::ostream& err) {
  const ReportOptions& options = input.options;
  if (options.seed_median_bootstrap) {
    std::string why;
    if (!options.bootstrap.IsValid(&why)) {
      return Status::InvalidArgument(why);
    }
  }
  std::string gnuplot;
  if (options.figures) {
    gnuplot = internal::FindProgram(options.gnuplot);
    if (gnuplot.empty()) {
      return Status::InvalidArgument(
          "gnuplot not found (looked for '" + options.gnuplot +
          "'); install it (Debian/Ubuntu: apt-get install gnuplot-nox) or write the report "
          "without figures");
    }
  }

  // Experiments: the sweep's in file order, then data the sweep does not name.
  std::map<std::string, const ExperimentData*> data_by_name;
  for (const ExperimentData& data : input.experiments) {
    if (!data_by_name.emplace(data.name, &data).second) {
      return Status::InvalidArgument("experiment " + data.name + " is given twice");
    }
  }
  std::vector<Experiment> experiments;
  for (const config::SweepExperiment& se : input.sweep.experiments) {
    Experiment e;
    e.name = se.name;
    for (std::size_t i = 0; i < se.paper_codes.size(); ++i) {
      e.paper += (i ? "/" : "") + se.paper_codes[i];
    }
    e.label = se.label;
    e.config = &se.config;
    e.dt_s = se.config.plant().dt_s();
    const auto found = data_by_name.find(se.name);
    if (found != data_by_name.end()) e.data = found->second;
    experiments.push_back(std::move(e));
  }
  for (const ExperimentData& data : input.experiments) {
    if (input.sweep.FindExperiment(data.name) != nullptr) continue;
    Experiment e;
    e.name = data.name;
    e.data = &data;
    experiments.push_back(std::move(e));
  }

  // Distance iterations: those of every distance figure that lists the experiment, else the
  // loader's default {1, (K+1)/2, K} on the iterations present.
  std::map<std::string, std::set<int>> distance_iterations;
  for (const config::SweepFigure& figure : input.sweep.figures) {
    if (std::find(figure.kinds.begin(), figure.kinds.end(), FigureKind::kDistance) ==
        figure.kinds.end()) {
      continue;
    }
    for (const std::string& name : figure.experiments) {
      distance_iterations[name].insert(figure.iterations.begin(), figure.iterations.end());
    }
  }
  try {
    for (Experiment& e : experiments) {
      e.summary.name = e.name;
      if (e.data == nullptr) continue;
      AggregateOptions aggregate;
      aggregate.seed_median_bootstrap = options.seed_median_bootstrap;
      aggregate.bootstrap = options.bootstrap;
      const auto chosen = distance_iterations.find(e.name);
      if (chosen != distance_iterations.end()) {
        aggregate.distance_iterations.assign(chosen->second.begin(), chosen->second.end());
      } else {
        int last = 0;
        for (const SeedRun& run : e.data->seeds) {
          for (const IterationData& it : run.iterations) last = std::max(last, it.iteration);
        }
        if (last > 0) aggregate.distance_iterations = {1, (last + 1) / 2, last};
      }
      e.summary = AggregateExperiment(*e.data, aggregate);
    }
  } catch (const std::invalid_argument& error) {
    return Status::InvalidArgument(error.what());
  }

  std::vector<Level> levels;
  for (double value : options.cost_levels) levels.push_back({"level", value});
  for (const std::string& name : options.level_experiments) {
    const auto found = std::find_if(experiments.begin(), experiments.end(),
                                    [&](const Experiment& e) { return e.name == name; });
    if (found == experiments.end() || !found->has_data()) {
      err << "report: level experiment " << name << " has no data; level skipped\n";
      continue;
    }
    levels.push_back({"final:" + name, FinalMedian(found->summary)});
  }

  std::vector<Figure> figures;
  for (const config::SweepFigure& group : input.sweep.figures) {
    for (FigureKind kind : group.kinds) {
      Figure f;
      f.group = group.name;
      f.title = group.title.empty() ? group.name : group.title;
      f.kind = kind;
      f.stem = FileStem(group.name) + "-" + config::FigureKindName(kind);
      f.iterations = group.iterations;
      for (const std::string& name : group.experiments) {
        for (const Experiment& e : experiments) {
          if (e.name == name) f.experiments.push_back(&e);
        }
      }
      // The global policy beside the samples (the thesis plots only training samples).
      if (options.policy_figures && kind != FigureKind::kDistance) {
        Figure policy = f;
        policy.policy = true;
        policy.title = f.title + " (global policy)";
        policy.stem = FileStem(group.name) + "-" + KindName(policy);
        figures.push_back(std::move(f));
        figures.push_back(std::move(policy));
      } else {
        figures.push_back(std::move(f));
      }
    }
  }

  const fs::path out(out_dir);
  const fs::path figures_dir = out / "figures";
  std::error_code ec;
  fs::create_directories(options.figures ? figures_dir / "data" : out, ec);
  if (ec) {
    return Status::IoError("cannot create " + out.string() + ": " + ec.message());
  }
  const std::pair<const char*, std::string> tables[] = {
      {"iterations.csv", IterationsCsv(experiments)},
      {"seeds.csv", SeedsCsv(experiments)},
      {"distances.csv", DistancesCsv(experiments)},
      {"levels.csv", LevelsCsv(experiments, levels)},
      {"snapshot.csv", SnapshotCsv(experiments, options.snapshot_iterations)},
      {"tables.md", TablesMarkdown(input.sweep, experiments, options.snapshot_iterations, levels)},
  };
  for (const auto& [name, text] : tables) {
    if (Status s = WriteFile(out / name, text); !s.ok()) return s;
  }

  // One description of each figure for both writers: the gnuplot print version and the SVG of
  // index.html (and of the dashboard).
  std::vector<FigureLevel> figure_levels;
  for (const Level& level : levels) figure_levels.push_back({level.name, level.value});
  std::vector<std::vector<FigureSeries>> figure_series;
  for (const Figure& f : figures) {
    std::vector<FigureSeries>& series = figure_series.emplace_back();
    const std::vector<std::string> legends = FigureLegends(f.experiments);
    for (const Experiment* e : f.experiments) {
      if (e->has_data()) series.push_back({legends[series.size()], &e->summary, e->dt_s});
    }
  }
  std::vector<std::string> failed;
  if (options.figures) {
    for (std::size_t i = 0; i < figures.size(); ++i) {
      const Figure& f = figures[i];
      const std::vector<FigureSeries>& series = figure_series[i];
      internal::PlotFiles files;
      switch (f.kind) {
        case FigureKind::kCost:
          if (f.policy) {
            files = internal::CostPlot(
                f.stem, f.title, "global-policy cost (line: median, band: central 68.27 %)", series,
                {{&IterationSummary::policy_cost, " training", false, true},
                 {&IterationSummary::test_cost, " held-out", true, false}},
                figure_levels, options.x_axis);
          } else {
            files = internal::CostPlot(
                f.stem, f.title, "sample trajectory cost (line: median, band: central 68.27 %)",
                series, {{}}, figure_levels, options.x_axis);
          }
          break;
        case FigureKind::kDistance:
          files = internal::DistancePlot(f.stem, f.title, series, f.iterations);
          break;
        case FigureKind::kUnstable:
          files =
              f.policy
                  ? internal::UnstablePlot(f.stem, f.title, "unstable global-policy rollouts [%]",
                                           series, &IterationSummary::policy_unstable_percent,
                                           &IterationSummary::policy_evaluations, options.x_axis)
                  : internal::UnstablePlot(f.stem, f.title, "unstable sampled trajectories [%]",
                                           series, &IterationSummary::sample_unstable_percent,
                                           &IterationSummary::samples, options.x_axis);
          break;
      }
      if (Status s = WriteFile(figures_dir / "data" / (f.stem + ".dat"), files.data); !s.ok()) {
        return s;
      }
      if (Status s = WriteFile(figures_dir / (f.stem + ".gp"), files.script); !s.ok()) return s;
      std::string error;
      if (!internal::RunGnuplot(gnuplot, figures_dir.string(), f.stem + ".gp", &error)) {
        err << "report: " << error << "\n";
        failed.push_back(f.stem);
      }
    }
  }
  std::vector<std::string> inline_svgs;
  for (std::size_t i = 0; i < figures.size(); ++i) {
    const Figure& f = figures[i];
    std::string svg = GroupFigureSvg(f.kind, f.policy, f.title, figure_series[i], f.iterations,
                                     figure_levels, options.x_axis);
    // The page's figure as a file of its own too (small multiples, labelled minor tics), for
    // documents that show the figures outside index.html.
    if (options.figures) {
      std::error_code made;
      fs::create_directories(figures_dir / "page", made);
      if (made) {
        return Status::IoError("cannot create " + (figures_dir / "page").string() + ": " +
                               made.message());
      }
      if (Status s = WriteFile(figures_dir / "page" / (f.stem + ".svg"), svg); !s.ok()) return s;
    }
    // Inside HTML an <svg> is in the SVG namespace without saying so; the page keeps no URL.
    const std::string xmlns = " xmlns=\"http://www.w3.org/2000/svg\"";
    if (const std::size_t at = svg.find(xmlns); at != std::string::npos)
      svg.erase(at, xmlns.size());
    inline_svgs.push_back(std::move(svg));
  }
  if (Status s = WriteFile(out / "index.html", IndexHtml(input.sweep, experiments, figures,
                                                         inline_svgs, levels, options, failed));
      !s.ok()) {
    return s;
  }
  if (!failed.empty()) {
    return Status::Error(Status::Code::kIncomplete,
                         std::to_string(failed.size()) + " of " + std::to_string(figures.size()) +
                             " figures failed; the CSV files and index.html are written");
  }
  return Status::Ok();
}

}  // namespace gps::report
