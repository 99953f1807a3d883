#include "gnuplot.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

extern char** environ;

#include "text_helpers.h"

namespace gps::report::internal {
namespace {

// Okabe–Ito colours (distinguishable with the common colour-vision deficiencies), then grey.
constexpr const char* kColours[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7",
                                    "#E69F00", "#56B4E9", "#000000", "#999999"};
constexpr int kNumColours = static_cast<int>(sizeof(kColours) / sizeof(kColours[0]));

const char* Colour(int index) { return kColours[index % kNumColours]; }

// A gnuplot single-quoted string literal ('' stands for one quote; nothing else is special).
std::string Quote(const std::string& text) {
  std::string out = "'";
  for (char c : text) {
    if (c == '\'') out += '\'';
    out += c;
  }
  out += '\'';
  return out;
}

std::string Number(double value) {
  if (std::isnan(value)) return "NaN";
  if (std::isinf(value)) return value > 0 ? "1e308" : "-1e308";
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.10g", value);
  return buffer;
}

// The script draws the same body once per terminal; `noenhanced` keeps _ ^ @ { } literal.
std::string BothTerminals(const std::string& stem, const std::string& body, int width, int height) {
  std::ostringstream s;
  s << "# gpsfarm report: " << stem << " (run in this directory: gnuplot " << stem << ".gp)\n"
    << "set datafile missing 'NaN'\n"
    << "set terminal svg size " << width << "," << height
    << " dynamic noenhanced font 'DejaVu Sans,13' background rgb 'white'\n"
    << "set output " << Quote(stem + ".svg") << "\n"
    << body << "unset output\n"
    << "reset\nset datafile missing 'NaN'\n"
    << "set terminal pngcairo size " << width << "," << height
    << " noenhanced font 'DejaVu Sans,11' background rgb 'white'\n"
    << "set output " << Quote(stem + ".png") << "\n"
    << body << "unset output\n";
  return s.str();
}

// What every panel without any data draws instead of a plot command that would fail.
std::string NoDataPlot() {
  return "set label 1 'no data' at graph 0.5, 0.5 center\n"
         "unset logscale y\nset yrange [0:1]\nplot NaN notitle\nunset label 1\n";
}

// `margin` iterations of room either side: 0.5 for lines, more for bars, whose last one must
// stand clear of the frame.
std::string XRange(const Range& x, double margin = 0.5) {
  double lo = x.lo - margin, hi = x.hi + margin;
  if (x.empty()) lo = 0, hi = 1;
  // Up to 20 iterations: a tic on every one.
  const std::string tics = !x.empty() && x.hi - x.lo <= 20 ? "set xtics 1\n" : "";
  return "set xrange [" + Number(lo) + ":" + Number(hi) + "]\n" + tics;
}

// The x range of a rollouts axis (padded by `pad` rollouts), tics chosen by gnuplot.
std::string RolloutsRange(const Range& x, double pad) {
  if (x.empty()) return "set xrange [0:1]\n";
  return "set xrange [" + Number(x.lo - pad) + ":" + Number(x.hi + pad) + "]\n";
}

double XValue(const IterationSummary& s, XAxis axis) {
  return axis == XAxis::kIteration ? static_cast<double>(s.iteration) : s.env_samples_per_run;
}

// The data files hold both x values of every row, whatever the axis: column 1 the iteration,
// column 2 the environment rollouts one run has flown through it (env_samples_per_run); the script
// plots the chosen one.
const char* XColumn(XAxis axis) { return axis == XAxis::kIteration ? "1" : "2"; }

std::string XCells(const IterationSummary& s) {
  return std::to_string(s.iteration) + ' ' + Number(s.env_samples_per_run);
}

const char* XLabelText(XAxis axis) {
  return axis == XAxis::kIteration ? "'iteration'" : "'environment rollouts per run'";
}

}  // namespace

PlotFiles CostPlot(const std::string& stem, const std::string& title, const std::string& ylabel,
                   const std::vector<FigureSeries>& series,
                   const std::vector<CostFigureCurve>& curves,
                   const std::vector<FigureLevel>& levels, XAxis x_axis) {
  PlotFiles files;
  std::ostringstream data, plot;
  const std::string file = Quote("data/" + stem + ".dat");
  Range x;
  int block = 0;
  std::vector<std::string> bands, clauses;
  for (std::size_t e = 0; e < series.size(); ++e) {
    for (const CostFigureCurve& curve : curves) {
      std::ostringstream rows;
      int count = 0;
      for (const IterationSummary& s : series[e].summary->iterations) {
        const Band& band = s.*curve.band;
        if (band.count == 0) continue;
        rows << XCells(s) << ' ' << Number(band.median) << ' ' << Number(band.lower) << ' '
             << Number(band.upper) << '\n';
        x.Add(XValue(s, x_axis));
        ++count;
      }
      if (count == 0) continue;
      const std::string legend = series[e].title + curve.suffix;
      data << "# " << legend << ": iteration rollouts median lower upper\n" << rows.str() << "\n\n";
      const std::string colour = Quote(Colour(static_cast<int>(e)));
      if (curve.shaded) {
        bands.push_back(file + " index " + std::to_string(block) + " using " + XColumn(x_axis) +
                        ":4:5 with filledcurves lc rgb " + colour + " notitle");
      }
      clauses.push_back(file + " index " + std::to_string(block) + " using " + XColumn(x_axis) +
                        ":3 with linespoints" + (curve.dashed ? " dt 2" : "") +
                        " lw 2 pt 7 ps 0.5 lc rgb " + colour + " title " + Quote(legend));
      ++block;
    }
  }
  // Every band under every median line, so no band veils another experiment's line.
  clauses.insert(clauses.begin(), bands.begin(), bands.end());
  // Reference lines: one dash pattern each (as the SVG figures), so three levels stay apart.
  const char* const kLevelDashTypes[] = {"2", "3", "4", "5"};
  std::size_t drawn_levels = 0;
  for (const FigureLevel& level : levels) {
    if (!(level.value > 0)) continue;  // not drawable on a log axis
    char text[64];
    std::snprintf(text, sizeof(text), " = %.3g", level.value);
    clauses.push_back(Number(level.value) + " with lines dt " +
                      kLevelDashTypes[drawn_levels++ % 4] + " lw 1.5 lc rgb '#555555' title " +
                      Quote(level.name + text));
  }
  plot << "set title " << Quote(title) << "\n"
       << "set xlabel " << XLabelText(x_axis) << "\n"
       << "set ylabel " << Quote(ylabel) << "\n"
       << "set grid xtics ytics mytics lc rgb '#dddddd'\n"
       << "set key outside right top\n"
       << "set style fill transparent solid 0.2 noborder\n"
       << (x_axis == XAxis::kIteration ? XRange(x) : RolloutsRange(x, 0.02 * (x.hi - x.lo)));
  if (block == 0) {
    plot << NoDataPlot();
  } else {
    plot << "set logscale y\nset format y '%g'\nplot ";
    for (std::size_t i = 0; i < clauses.size(); ++i) {
      plot << (i ? ", \\\n     " : "") << clauses[i];
    }
    plot << "\n";
  }
  files.data = data.str();
  files.script = BothTerminals(stem, plot.str(), 1000, 560);
  return files;
}

PlotFiles DistancePlot(const std::string& stem, const std::string& title,
                       const std::vector<FigureSeries>& series,
                       const std::vector<int>& iterations) {
  PlotFiles files;
  std::ostringstream data;
  const std::string file = Quote("data/" + stem + ".dat");
  // clauses[p]: the plot clauses of panel p (iteration iterations[p]).
  std::vector<std::vector<std::string>> clauses(iterations.size());
  std::vector<int> bands_in_panel(iterations.size(), 0);
  Range x, y;
  bool all_seconds = true;
  int block = 0;
  for (std::size_t p = 0; p < iterations.size(); ++p) {
    for (std::size_t e = 0; e < series.size(); ++e) {
      const DistanceSummary* found = nullptr;
      for (const DistanceSummary& d : series[e].summary->distances) {
        if (d.iteration == iterations[p]) found = &d;
      }
      if (found == nullptr) continue;
      std::ostringstream rows;
      int count = 0;
      const double dt = series[e].dt_s;
      if (!(dt > 0)) all_seconds = false;
      for (std::size_t t = 0; t < found->per_step.size(); ++t) {
        const Band& band = found->per_step[t];
        if (band.count == 0) continue;
        const double time = dt > 0 ? dt * static_cast<double>(t) : static_cast<double>(t);
        rows << Number(time) << ' ' << Number(band.median) << ' ' << Number(band.lower) << ' '
             << Number(band.upper) << '\n';
        x.Add(time);
        y.AddPositive(band.lower);
        y.AddPositive(band.median);
        y.AddPositive(band.upper);
        ++count;
      }
      if (count == 0) continue;
      // The block's iteration and the rollouts one run had flown through it.
      const IterationSummary* at = FindIteration(*series[e].summary, iterations[p]);
      data << "# " << series[e].title << ", iteration " << iterations[p];
      if (at != nullptr) data << ", " << Number(at->env_samples_per_run) << " rollouts";
      data << ": time median lower upper\n" << rows.str() << "\n\n";
      const std::string colour = Quote(Colour(static_cast<int>(e)));
      // The legend is drawn once, in the first panel.
      const std::string key = p == 0 ? " title " + Quote(series[e].title) : " notitle";
      // Bands go before every line of the panel (see CostPlot).
      clauses[p].insert(clauses[p].begin() + bands_in_panel[p]++,
                        file + " index " + std::to_string(block) +
                            " using 1:3:4 with filledcurves lc rgb " + colour + " notitle");
      clauses[p].push_back(file + " index " + std::to_string(block) +
                           " using 1:2 with lines lw 2 lc rgb " + colour + key);
      ++block;
    }
  }
  const int panels = std::max<int>(1, static_cast<int>(iterations.size()));
  std::ostringstream plot;
  plot << "set multiplot layout 1," << panels << " title " << Quote(title) << "\n"
       << "set xlabel " << (all_seconds ? "'time [s]'" : "'time step'") << "\n"
       << "set ylabel 'distance to target [m] (median, 68.27 % band)'\n"
       << "set grid xtics ytics mytics lc rgb '#dddddd'\n"
       // Distances start high at t = 0 and fall: the lower left corner is usually free.
       << "set key bottom left box opaque\n"
       << "set style fill transparent solid 0.2 noborder\n";
  if (!x.empty()) plot << "set xrange [" << Number(x.lo) << ":" << Number(x.hi) << "]\n";
  for (std::size_t p = 0; p < iterations.size(); ++p) {
    plot << "set title " << Quote("iteration " + std::to_string(iterations[p])) << "\n";
    if (p == 1) plot << "unset key\n";  // the legend is the first panel's
    if (clauses[p].empty()) {
      plot << NoDataPlot();
      continue;
    }
    // One y range for all panels, so the panels compare at a glance.
    plot << "set logscale y\nset format y '%g'\nset yrange [" << Number(y.lo / 1.2) << ":"
         << Number(y.hi * 1.2) << "]\nplot ";
    for (std::size_t i = 0; i < clauses[p].size(); ++i) {
      plot << (i ? ", \\\n     " : "") << clauses[p][i];
    }
    plot << "\n";
  }
  if (iterations.empty()) plot << NoDataPlot();
  plot << "unset multiplot\n";
  files.data = data.str();
  files.script = BothTerminals(stem, plot.str(), 100 + 460 * panels, 520);
  return files;
}

// Room beside the first and last bars, in iterations (bars of one iteration span 0.8).
constexpr double kBarMargin = 0.75;

PlotFiles UnstablePlot(const std::string& stem, const std::string& title, const std::string& ylabel,
                       const std::vector<FigureSeries>& series, double IterationSummary::*percent,
                       int IterationSummary::*denominator, XAxis x_axis) {
  PlotFiles files;
  std::ostringstream data;
  const std::string file = Quote("data/" + stem + ".dat");
  const int num_series = std::max<int>(1, static_cast<int>(series.size()));
  // Bars of one step side by side: one iteration, or the smallest rollout step of an iteration.
  double step = x_axis == XAxis::kIteration ? 1.0 : 0.0;
  for (std::size_t e = 0; x_axis == XAxis::kRollouts && e < series.size(); ++e) {
    const std::vector<IterationSummary>& its = series[e].summary->iterations;
    for (std::size_t k = 1; k < its.size(); ++k) {
      const double gap = (its[k].env_samples_per_run - its[k - 1].env_samples_per_run) /
                         std::max(1, its[k].iteration - its[k - 1].iteration);
      if (gap > 0 && (step == 0.0 || gap < step)) step = gap;
    }
  }
  if (step == 0.0) step = 1.0;
  const double width = 0.8 * step / num_series;
  std::vector<std::string> clauses;
  Range x;
  double highest = 0.0;
  int block = 0;
  for (std::size_t e = 0; e < series.size(); ++e) {
    std::ostringstream rows;
    int count = 0;
    for (const IterationSummary& s : series[e].summary->iterations) {
      if (s.*denominator == 0) continue;
      rows << XCells(s) << ' ' << Number(s.*percent) << '\n';
      x.Add(XValue(s, x_axis));
      highest = std::max(highest, s.*percent);
      ++count;
    }
    if (count == 0) continue;
    data << "# " << series[e].title << ": iteration rollouts unstable_percent\n"
         << rows.str() << "\n\n";
    // Bars of one iteration side by side, centred on the iteration.
    const double offset = (static_cast<double>(e) - 0.5 * (num_series - 1)) * width;
    clauses.push_back(file + " index " + std::to_string(block) + " using ($" + XColumn(x_axis) +
                      " + " + Number(offset) + "):3 with boxes fs solid 0.85 noborder lc rgb " +
                      Quote(Colour(static_cast<int>(e))) + " title " + Quote(series[e].title));
    ++block;
  }
  // Small percentages stay readable: the axis reaches 100 % only when a bar does.
  const double top = std::min(100.0, std::max(5.0, std::ceil(highest * 1.15 / 5.0) * 5.0));
  std::ostringstream plot;
  plot << "set title " << Quote(title) << "\n"
       << "set xlabel " << XLabelText(x_axis) << "\n"
       << "set ylabel " << Quote(ylabel) << "\n"
       << "set grid ytics lc rgb '#dddddd'\n"
       << "set key outside right top\n"
       << "set boxwidth " << Number(width) << " absolute\n"
       << (x_axis == XAxis::kIteration ? XRange(x, kBarMargin) : RolloutsRange(x, step / 2))
       << "set yrange [0:" << Number(top) << "]\n";
  if (block == 0) {
    plot << NoDataPlot();
  } else {
    plot << "plot ";
    for (std::size_t i = 0; i < clauses.size(); ++i) {
      plot << (i ? ", \\\n     " : "") << clauses[i];
    }
    plot << "\n";
  }
  files.data = data.str();
  // Wider for many bars (e.g. 6 experiments × 50 iterations), so each stays a few pixels wide.
  const int bars = num_series * (x.empty() ? 1 : static_cast<int>((x.hi - x.lo) / step + 1));
  const int figure_width = std::clamp(300 + 4 * bars, 1000, 1800);
  files.script = BothTerminals(stem, plot.str(), figure_width, 520);
  return files;
}

std::string FindProgram(const std::string& program) {
  if (program.empty()) return "";
  auto executable = [](const std::string& path) {
    struct stat info {};
    return ::stat(path.c_str(), &info) == 0 && S_ISREG(info.st_mode) &&
           ::access(path.c_str(), X_OK) == 0;
  };
  if (program.find('/') != std::string::npos) return executable(program) ? program : "";
  const char* path = std::getenv("PATH");
  std::string dirs = path != nullptr ? path : "/usr/bin:/bin";
  std::size_t start = 0;
  while (start <= dirs.size()) {
    const std::size_t end = std::min(dirs.find(':', start), dirs.size());
    const std::string dir = end > start ? dirs.substr(start, end - start) : ".";
    const std::string candidate = dir + "/" + program;
    if (executable(candidate)) return candidate;
    start = end + 1;
  }
  return "";
}

bool RunGnuplot(const std::string& program_path, const std::string& dir,
                const std::string& script_name, std::string* error) {
  const std::string log_name = script_name + ".log";
  // posix_spawn rather than fork: safe in the multi-threaded coordinator; the child changes into
  // `dir` so the script's relative paths resolve there.
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addchdir_np(&actions, dir.c_str());
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, log_name.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::string arg0 = program_path, arg1 = script_name;
  char* argv[] = {arg0.data(), arg1.data(), nullptr};
  pid_t pid = 0;
  const int spawn_error = posix_spawn(&pid, program_path.c_str(), &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawn_error != 0) {
    *error = "cannot start " + program_path + ": " + std::strerror(spawn_error);
    return false;
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) {
      *error = "waiting for " + program_path + ": " + std::strerror(errno);
      return false;
    }
  }
  const std::filesystem::path log_path = std::filesystem::path(dir) / log_name;
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
    std::error_code ignored;
    std::filesystem::remove(log_path, ignored);
    return true;
  }
  std::ifstream log(log_path);
  std::ostringstream messages;
  messages << log.rdbuf();
  *error = program_path + " " + script_name + " (in " + dir + ") " +
           (WIFEXITED(status) ? "exited with status " + std::to_string(WEXITSTATUS(status))
                              : std::string("was killed by a signal")) +
           ":\n" + messages.str();
  return false;
}

}  // namespace gps::report::internal
