#include "gps/report/figures.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "gps/config/experiment.h"
#include "text_helpers.h"

namespace gps::report {
namespace {

using internal::CsvRow;
using internal::Range;

// Okabe–Ito colours (distinguishable with the common colour-vision deficiencies), then grey: the
// gnuplot figures' palette, so a series has one colour in every rendering.
constexpr const char* kColours[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7",
                                    "#E69F00", "#56B4E9", "#000000", "#999999"};
constexpr int kNumColours = static_cast<int>(sizeof(kColours) / sizeof(kColours[0]));
const char* Colour(std::size_t index) { return kColours[index % kNumColours]; }

constexpr double kWidth = 960;
constexpr double kHeight = 440;
constexpr double kLeft = 72;  // room for the y tick labels and the y label
constexpr double kRight = 24;
constexpr double kBottom = 48;      // x tick labels and the x label
constexpr double kCharWidth = 6.9;  // mean advance of 12 px DejaVu Sans, for the legend layout

// Text for an SVG element or attribute: escaped, and valid UTF-8 without the control characters XML
// forbids (names come from sweep files and stored rows, which a figure must not trust).
std::string Xml(const std::string& raw) { return gps::EscapeMarkup(raw); }

// Pixel coordinates with one decimal: exact enough on screen, short in the file.
std::string Px(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.1f", v);
  return buffer;
}

// Values in labels and tooltips: three significant digits.
std::string Value(double v) {
  if (std::isnan(v)) return "–";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.3g", v);
  return buffer;
}

// A value → pixel map along one axis, linear or logarithmic; values outside the range are
// clamped just past the plot edge (an infinite band end is drawn to the edge, not to infinity).
class Scale {
 public:
  Scale(double lo, double hi, double px_lo, double px_hi, bool log)
      : log_(log),
        lo_(log ? std::log10(lo) : lo),
        hi_(log ? std::log10(hi) : hi),
        px_lo_(px_lo),
        px_hi_(px_hi) {}
  double operator()(double v) const {
    double t;
    if (log_) {
      t = v > 0 ? std::log10(v) : -std::numeric_limits<double>::infinity();
    } else {
      t = v;
    }
    if (std::isnan(t)) t = lo_;
    const double f = std::clamp((t - lo_) / (hi_ - lo_), -0.02, 1.02);
    return px_lo_ + f * (px_hi_ - px_lo_);
  }

 private:
  bool log_;
  double lo_, hi_, px_lo_, px_hi_;
};

struct Tick {
  double value = 0.0;
  bool labelled = true;
};

// Ticks at 1, 2 or 5 × 10^k with at most about `wanted` labelled ones.
std::vector<Tick> LinearTicks(double lo, double hi, int wanted) {
  std::vector<Tick> ticks;
  const double span = hi - lo;
  if (!(span > 0)) return {{lo, true}};
  const double raw = span / wanted;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = magnitude;
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    step = m * magnitude;
    if (step >= raw) break;
  }
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) {
    ticks.push_back({std::abs(v) < step * 1e-9 ? 0.0 : v, true});
  }
  return ticks;
}

// Ticks of a logarithmic axis at m × 10^k, m in steps of 0.1 from 1 to 9.9. Labelled: the densest
// of the mantissa sets {1..9.9 by 0.1}, {1..9.5 by 0.5}, {1..9}, {1, 2, 5}, {1} with at most
// kMaxLogLabels labels in [lo, hi]; unlabelled grid lines: the next denser set (if it has at most
// kMaxLogGrid lines), so values such as 0.209 and 0.223 can be told apart on a narrow axis.
std::vector<Tick> LogTicks(double lo, double hi) {
  constexpr int kMaxLogLabels = 10;
  constexpr int kMaxLogGrid = 60;
  // Mantissas as tenths (10..99); each set keeps those its predicate accepts.
  const std::vector<bool (*)(int)> sets = {
      [](int) { return true; },          [](int m) { return m % 5 == 0; },
      [](int m) { return m % 10 == 0; }, [](int m) { return m == 10 || m == 20 || m == 50; },
      [](int m) { return m == 10; },
  };
  std::vector<std::pair<double, int>> candidates;  // value, mantissa in tenths
  const int first = static_cast<int>(std::floor(std::log10(lo)));
  const int last = static_cast<int>(std::ceil(std::log10(hi)));
  for (int k = first; k <= last; ++k) {
    for (int m = 10; m <= 99; ++m) {
      const double v = m * std::pow(10.0, k - 1);
      if (v < lo * (1 - 1e-9) || v > hi * (1 + 1e-9)) continue;
      candidates.push_back({v, m});
    }
  }
  auto count = [&](std::size_t set) {
    int n = 0;
    for (const auto& c : candidates) n += sets[set](c.second) ? 1 : 0;
    return n;
  };
  std::size_t labelled = sets.size() - 1;
  for (std::size_t set = 0; set < sets.size(); ++set) {
    if (count(set) <= kMaxLogLabels) {
      labelled = set;
      break;
    }
  }
  std::size_t grid = labelled;
  if (labelled > 0 && count(labelled - 1) <= kMaxLogGrid) grid = labelled - 1;
  std::vector<Tick> ticks;
  for (const auto& c : candidates) {
    if (sets[grid](c.second) || sets[labelled](c.second))
      ticks.push_back({c.first, sets[labelled](c.second)});
  }
  return ticks;
}

// Iterations are integers: every one up to 20, otherwise a 1-2-5 step.
std::vector<Tick> IterationTicks(double lo, double hi) {
  std::vector<Tick> ticks;
  const double span = hi - lo;
  double step = 1;
  if (span > 20) {
    for (double s : {2.0, 5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0, 500.0, 1000.0}) {
      step = s;
      if (span / s <= 12) break;
    }
  }
  for (double v = std::ceil(lo / step) * step; v <= hi; v += step) ticks.push_back({v, true});
  return ticks;
}

struct LegendEntry {
  std::string text;
  std::size_t colour = 0;
  bool dashed = false;
  bool bar = false;  // a filled square rather than a line
};

// The legend as rows under the title; returns the y where the plot may start.
double Legend(std::string& svg, const std::vector<LegendEntry>& entries, double left, double top,
              double right) {
  double x = left, y = top;
  for (const LegendEntry& e : entries) {
    const double width = 30 + kCharWidth * static_cast<double>(e.text.size()) + 18;
    if (x > left && x + width > right) {
      x = left;
      y += 18;
    }
    const char* colour = Colour(e.colour);
    if (e.bar) {
      svg += "<rect x=\"" + Px(x) + "\" y=\"" + Px(y - 9) +
             "\" width=\"20\" height=\"10\" fill=\"" + colour + "\" fill-opacity=\"0.85\"/>";
    } else {
      svg += "<rect x=\"" + Px(x) + "\" y=\"" + Px(y - 10) +
             "\" width=\"22\" height=\"12\" fill-opacity=\"0.18\" fill=\"" + colour + "\"/>";
      svg += "<line x1=\"" + Px(x) + "\" y1=\"" + Px(y - 4) + "\" x2=\"" + Px(x + 22) + "\" y2=\"" +
             Px(y - 4) + "\" stroke=\"" + colour + "\" stroke-width=\"2\"" +
             (e.dashed ? " stroke-dasharray=\"6 4\"" : "") + "/>";
    }
    svg += "<text x=\"" + Px(x + 28) + "\" y=\"" + Px(y) + "\">" + Xml(e.text) + "</text>";
    x += width;
  }
  return entries.empty() ? top : y + 16;
}

std::string Open(const char* kind, double width, double height, const std::string& title) {
  std::string svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"gps-figure\" data-kind=\"";
  svg += kind;
  svg += "\" data-points=\"@POINTS@\" viewBox=\"0 0 " + Px(width) + " " + Px(height) +
         "\" width=\"" + Px(width) + "\" height=\"" + Px(height) + "\" role=\"img\" aria-label=\"" +
         Xml(title) +
         "\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\" font-size=\"12\" "
         "fill=\"#222\">\n";
  svg += "<rect width=\"100%\" height=\"100%\" fill=\"#fff\"/>\n";
  svg += "<text x=\"" + Px(width / 2) +
         "\" y=\"22\" text-anchor=\"middle\" font-size=\"15\" "
         "font-weight=\"bold\">" +
         Xml(title) + "</text>\n";
  return svg;
}

// Fills in the point count (known only once everything is drawn) and closes the element.
std::string Close(std::string svg, long points) {
  const std::size_t at = svg.find("@POINTS@");
  svg.replace(at, 8, std::to_string(points));
  return svg + "</svg>\n";
}

struct Frame {
  double left, top, right, bottom;
};

// Grid, ticks, labels and the frame of one plot area.
void Axes(std::string& svg, const Frame& f, const Scale& x, const std::vector<Tick>& x_ticks,
          const Scale& y, const std::vector<Tick>& y_ticks, const std::string& x_label,
          const std::string& y_label, bool y_tick_labels) {
  for (const Tick& t : y_ticks) {
    const std::string py = Px(y(t.value));
    svg += "<line x1=\"" + Px(f.left) + "\" y1=\"" + py + "\" x2=\"" + Px(f.right) + "\" y2=\"" +
           py + "\" stroke=\"" + (t.labelled ? "#d8d8d8" : "#eeeeee") + "\"/>";
    if (t.labelled && y_tick_labels) {
      svg += "<text x=\"" + Px(f.left - 6) + "\" y=\"" + Px(y(t.value) + 4) +
             "\" text-anchor=\"end\">" + Value(t.value) + "</text>";
    }
  }
  for (const Tick& t : x_ticks) {
    const std::string px = Px(x(t.value));
    svg += "<line x1=\"" + px + "\" y1=\"" + Px(f.top) + "\" x2=\"" + px + "\" y2=\"" +
           Px(f.bottom) + "\" stroke=\"#eeeeee\"/>";
    svg += "<text x=\"" + px + "\" y=\"" + Px(f.bottom + 16) + "\" text-anchor=\"middle\">" +
           Value(t.value) + "</text>";
  }
  svg += "\n<rect x=\"" + Px(f.left) + "\" y=\"" + Px(f.top) + "\" width=\"" +
         Px(f.right - f.left) + "\" height=\"" + Px(f.bottom - f.top) +
         "\" fill=\"none\" stroke=\"#888\"/>\n";
  svg += "<text x=\"" + Px((f.left + f.right) / 2) + "\" y=\"" + Px(f.bottom + 36) +
         "\" text-anchor=\"middle\">" + Xml(x_label) + "</text>\n";
  if (!y_label.empty()) {
    const double cy = (f.top + f.bottom) / 2;
    svg += "<text transform=\"translate(16 " + Px(cy) + ") rotate(-90)\" text-anchor=\"middle\">" +
           Xml(y_label) + "</text>\n";
  }
}

void NoData(std::string& svg, const Frame& f) {
  svg += "<text x=\"" + Px((f.left + f.right) / 2) + "\" y=\"" + Px((f.top + f.bottom) / 2) +
         "\" text-anchor=\"middle\" fill=\"#888\" font-size=\"14\">no data</text>\n";
}

// A median line with its band over consecutive points; gaps (no value) split it.
struct BandPoint {
  double x = 0.0;
  Band band;
  std::string tooltip;  // empty: no marker
};

// Bands of several series overlap: the more there are, the lighter each, so that stacked bands
// stay readable (six at 0.18 would merge into one dark area).
double BandOpacity(std::size_t bands) {
  return std::clamp(0.4 / static_cast<double>(std::max<std::size_t>(1, bands)), 0.06, 0.18);
}

long DrawBandLine(std::string& svg, const std::vector<std::vector<BandPoint>>& segments,
                  const Scale& x, const Scale& y, const char* colour, bool dashed,
                  double band_opacity, bool markers, const std::string& line_tooltip,
                  std::string* lines) {
  const bool shaded = band_opacity > 0;
  long points = 0;
  for (const std::vector<BandPoint>& seg : segments) {
    if (seg.empty()) continue;
    if (shaded) {
      std::string polygon;
      for (const BandPoint& p : seg) polygon += Px(x(p.x)) + "," + Px(y(p.band.upper)) + " ";
      for (auto it = seg.rbegin(); it != seg.rend(); ++it) {
        polygon += Px(x(it->x)) + "," + Px(y(it->band.lower)) + " ";
      }
      polygon.pop_back();
      char opacity[16];
      std::snprintf(opacity, sizeof opacity, "%.3g", band_opacity);
      svg += std::string("<polygon fill=\"") + colour + "\" fill-opacity=\"" + opacity +
             "\" points=\"" + polygon + "\"/>\n";
    }
    std::string line;
    for (const BandPoint& p : seg) line += Px(x(p.x)) + "," + Px(y(p.band.median)) + " ";
    line.pop_back();
    *lines += std::string("<polyline fill=\"none\" stroke=\"") + colour +
              "\" stroke-width=\"2\" stroke-linejoin=\"round\"" +
              (dashed ? " stroke-dasharray=\"6 4\"" : "") + " points=\"" + line + "\">" +
              (line_tooltip.empty() ? "" : "<title>" + Xml(line_tooltip) + "</title>") +
              "</polyline>\n";
    if (markers) {
      for (const BandPoint& p : seg) {
        *lines += "<circle cx=\"" + Px(x(p.x)) + "\" cy=\"" + Px(y(p.band.median)) +
                  "\" r=\"2.6\" fill=\"" + colour + "\"><title>" + Xml(p.tooltip) +
                  "</title></circle>";
      }
      *lines += "\n";
    }
    points += static_cast<long>(seg.size());
  }
  return points;
}

std::string BandTooltip(const std::string& who, const std::string& where, const Band& band) {
  return who + ", " + where + ": median " + Value(band.median) + ", 68.27 % band [" +
         Value(band.lower) + ", " + Value(band.upper) + "], " + std::to_string(band.count) +
         " values";
}

Range LogRange(Range r) {
  if (r.empty()) return {1e-3, 1.0};
  if (r.lo == r.hi) return {r.lo / 2, r.hi * 2};
  return {r.lo / 1.15, r.hi * 1.15};
}

double XOf(const IterationSummary& s, XAxis axis) {
  return axis == XAxis::kIteration ? static_cast<double>(s.iteration) : s.env_samples_per_run;
}

std::string XLabel(XAxis axis) {
  return axis == XAxis::kIteration ? "iteration" : "environment rollouts per run";
}

double XPad(const Range& xr, XAxis axis) {
  if (axis == XAxis::kIteration) return 0.5;
  return xr.hi > xr.lo ? 0.02 * (xr.hi - xr.lo) : 1.0;
}

std::vector<Tick> XTicks(const Range& xr, XAxis axis) {
  return axis == XAxis::kIteration ? IterationTicks(xr.lo, xr.hi) : LinearTicks(xr.lo, xr.hi, 6);
}

// ", N rollouts" in tooltips of the rollouts axis.
std::string RolloutsNote(const IterationSummary& s, XAxis axis) {
  if (axis == XAxis::kIteration) return "";
  return ", " + std::to_string(std::llround(s.env_samples_per_run)) + " rollouts";
}

}  // namespace

namespace {

// From this many series with data on, a cost figure adds small multiples under the overlay: bands
// of five or six experiments merge into one block.
constexpr std::size_t kPanelsFrom = 4;
constexpr int kPanelColumns = 3;
constexpr double kPanelHeight = 230;
constexpr double kPanelLeft = 56;  // a panel's room for its y tick labels

// The median lines (and bands) of `curves` for the series `which` (indices into `series`, which
// also pick the colours), drawn in `frame`'s scales: bands into `svg`, lines into `lines`. With
// `context` the lines are thin grey without markers or bands (the other experiments of a panel).
long DrawCostCurves(std::string& svg, std::string* lines, const std::vector<FigureSeries>& series,
                    const std::vector<std::size_t>& which,
                    const std::vector<CostFigureCurve>& curves, const Scale& x, const Scale& y,
                    double opacity, bool context, XAxis x_axis) {
  long points = 0;
  for (std::size_t e : which) {
    for (const CostFigureCurve& curve : curves) {
      std::vector<std::vector<BandPoint>> segments(1);
      int previous = 0;
      for (const IterationSummary& s : series[e].summary->iterations) {
        const Band& band = s.*curve.band;
        if (band.count == 0) continue;
        if (!segments.back().empty() && s.iteration != previous + 1) segments.emplace_back();
        previous = s.iteration;
        segments.back().push_back(
            {XOf(s, x_axis), band,
             BandTooltip(series[e].title + curve.suffix,
                         "iteration " + std::to_string(s.iteration) + " (" +
                             std::to_string(s.seeds) + " seeds" + RolloutsNote(s, x_axis) + ")",
                         band)});
      }
      if (context) {
        std::string grey;
        DrawBandLine(grey, segments, x, y, "#c8c8c8", curve.dashed, 0.0, false,
                     series[e].title + curve.suffix, lines);
      } else {
        points += DrawBandLine(svg, segments, x, y, Colour(e), curve.dashed,
                               curve.shaded ? opacity : 0.0, true, "", lines);
      }
    }
  }
  return points;
}

// Reference lines: one dash pattern each (the gnuplot figures' dt 2..5), so they stay apart;
// with `labels` each is named at its right end.
void DrawLevels(std::string& svg, const Frame& frame, const Scale& y,
                const std::vector<FigureLevel>& levels, bool labels) {
  const char* const kLevelDashes[] = {"6 4", "2 3", "10 3 2 3", "1 5"};
  std::size_t drawn_levels = 0;
  for (const FigureLevel& level : levels) {
    if (!(level.value > 0)) continue;
    const std::string py = Px(y(level.value));
    svg += "<line x1=\"" + Px(frame.left) + "\" y1=\"" + py + "\" x2=\"" + Px(frame.right) +
           "\" y2=\"" + py + "\" stroke=\"#555\" stroke-width=\"1.5\" stroke-dasharray=\"" +
           kLevelDashes[drawn_levels++ % 4] + "\"><title>" +
           Xml(level.name + " = " + Value(level.value)) + "</title></line>";
    if (labels) {
      svg += "<text x=\"" + Px(frame.right - 4) + "\" y=\"" + Px(y(level.value) - 4) +
             // A white halo keeps the name readable where it crosses curves and bands.
             "\" text-anchor=\"end\" fill=\"#555\" stroke=\"#fff\" stroke-width=\"3\" "
             "stroke-linejoin=\"round\" paint-order=\"stroke\">" +
             Xml(level.name + " = " + Value(level.value)) + "</text>";
    }
    svg += "\n";
  }
}

}  // namespace

const char* XAxisName(XAxis axis) { return axis == XAxis::kIteration ? "iteration" : "rollouts"; }

bool XAxisFromName(const std::string& name, XAxis* axis) {
  if (name == "iteration" || name == "iterations") {
    *axis = XAxis::kIteration;
  } else if (name == "rollouts") {
    *axis = XAxis::kRollouts;
  } else {
    return false;
  }
  return true;
}

std::string CostFigureSvg(const std::string& title, const std::string& ylabel,
                          const std::vector<FigureSeries>& series,
                          const std::vector<CostFigureCurve>& curves,
                          const std::vector<FigureLevel>& levels, XAxis x_axis) {
  const auto at = [x_axis](const IterationSummary& s) { return XOf(s, x_axis); };
  const std::string xlabel = XLabel(x_axis);
  std::vector<LegendEntry> legend;
  std::vector<std::size_t> with_data;
  std::size_t bands = 0;
  Range xr, yr;
  for (std::size_t e = 0; e < series.size(); ++e) {
    bool series_has_data = false;
    for (const CostFigureCurve& curve : curves) {
      bool any = false;
      for (const IterationSummary& s : series[e].summary->iterations) {
        const Band& band = s.*curve.band;
        if (band.count == 0) continue;
        any = true;
        xr.Add(at(s));
        yr.AddPositive(band.median);
        if (curve.shaded) {
          yr.AddPositive(band.lower);
          yr.AddPositive(band.upper);
        }
      }
      if (any) {
        legend.push_back({series[e].title + curve.suffix, e, curve.dashed, false});
        if (curve.shaded) ++bands;
        series_has_data = true;
      }
    }
    if (series_has_data) with_data.push_back(e);
  }
  for (const FigureLevel& level : levels) {
    if (level.value > 0) yr.Add(level.value);
  }
  // Small multiples: one panel per experiment, the others in grey behind it, shared axes.
  const bool panels = with_data.size() >= kPanelsFrom;
  const int panel_rows =
      panels ? static_cast<int>((with_data.size() + kPanelColumns - 1) / kPanelColumns) : 0;
  const double height = kHeight + panel_rows * kPanelHeight;
  std::string svg = Open("cost", kWidth, height, title);
  if (panels) {
    const std::string count = std::to_string(with_data.size());
    svg.insert(svg.find(" viewBox="), " data-panels=\"" + count + "\"");
  }
  const double top = Legend(svg, legend, kLeft, 46, kWidth - kRight) + 6;
  const Frame frame{kLeft, top, kWidth - kRight, kHeight - kBottom};
  if (xr.empty()) {
    NoData(svg, frame);
    Axes(svg, frame, Scale(0, 1, frame.left, frame.right, false), {},
         Scale(0, 1, frame.bottom, frame.top, false), {}, xlabel, ylabel, true);
    return Close(std::move(svg), 0);
  }
  const Range y_range = LogRange(yr);
  const double pad = XPad(xr, x_axis);
  const Scale x(xr.lo - pad, xr.hi + pad, frame.left, frame.right, false);
  const Scale y(y_range.lo, y_range.hi, frame.bottom, frame.top, true);
  Axes(svg, frame, x, XTicks(xr, x_axis), y, LogTicks(y_range.lo, y_range.hi), xlabel, ylabel,
       true);
  // Every band under every median line, so no band veils another experiment's line.
  std::string lines;
  const long points = DrawCostCurves(svg, &lines, series, with_data, curves, x, y,
                                     BandOpacity(bands), false, x_axis);
  svg += lines;
  DrawLevels(svg, frame, y, levels, true);

  if (panels) {
    const double column_width = (kWidth - kRight) / kPanelColumns;
    for (std::size_t p = 0; p < with_data.size(); ++p) {
      const double left = static_cast<double>(p % kPanelColumns) * column_width;
      const double panel_top = kHeight + static_cast<double>(p / kPanelColumns) * kPanelHeight;
      const Frame f{left + kPanelLeft, panel_top + 26, left + column_width - 8,
                    panel_top + kPanelHeight - 40};
      const std::size_t e = with_data[p];
      svg += "<g class=\"panel\"><text x=\"" + Px((f.left + f.right) / 2) + "\" y=\"" +
             Px(panel_top + 16) + "\" text-anchor=\"middle\" font-weight=\"bold\" fill=\"" +
             Colour(e) + "\">" + Xml(series[e].title) + "</text>\n";
      const Scale px(xr.lo - pad, xr.hi + pad, f.left, f.right, false);
      const Scale py(y_range.lo, y_range.hi, f.bottom, f.top, true);
      std::vector<Tick> x_ticks = LinearTicks(xr.lo, xr.hi, 4);
      Axes(svg, f, px, x_ticks, py, LogTicks(y_range.lo, y_range.hi), xlabel, "", true);
      std::vector<std::size_t> others;
      for (std::size_t o : with_data) {
        if (o != e) others.push_back(o);
      }
      std::string panel_lines;
      DrawCostCurves(svg, &panel_lines, series, others, curves, px, py, 0.0, true, x_axis);
      DrawCostCurves(svg, &panel_lines, series, {e}, curves, px, py, 0.18, false, x_axis);
      svg += panel_lines;
      DrawLevels(svg, f, py, levels, false);
      svg += "</g>\n";
    }
  }
  return Close(std::move(svg), points);
}

std::string UnstableFigureSvg(const std::string& title, const std::string& ylabel,
                              const std::vector<FigureSeries>& series,
                              double IterationSummary::*percent, int IterationSummary::*denominator,
                              XAxis x_axis) {
  std::string svg = Open("unstable", kWidth, kHeight, title);
  const auto at = [x_axis](const IterationSummary& s) { return XOf(s, x_axis); };
  const std::string xlabel = XLabel(x_axis);
  // Bar width in x units: the iteration, or the smallest rollout step between iterations.
  double step = x_axis == XAxis::kIteration ? 1.0 : 0.0;
  std::vector<LegendEntry> legend;
  Range xr;
  double highest = 0.0;
  for (std::size_t e = 0; e < series.size(); ++e) {
    bool any = false;
    for (const IterationSummary& s : series[e].summary->iterations) {
      if (s.*denominator == 0) continue;
      any = true;
      xr.Add(at(s));
      highest = std::max(highest, s.*percent);
    }
    const std::vector<IterationSummary>& its = series[e].summary->iterations;
    for (std::size_t k = 1; x_axis == XAxis::kRollouts && k < its.size(); ++k) {
      const double gap = (its[k].env_samples_per_run - its[k - 1].env_samples_per_run) /
                         std::max(1, its[k].iteration - its[k - 1].iteration);
      if (gap > 0 && (step == 0.0 || gap < step)) step = gap;
    }
    if (any) legend.push_back({series[e].title, e, false, true});
  }
  const double top = Legend(svg, legend, kLeft, 46, kWidth - kRight) + 6;
  const Frame frame{kLeft, top, kWidth - kRight, kHeight - kBottom};
  // Small percentages stay readable: the axis reaches 100 % only when a bar does (as gnuplot's).
  const double y_top = std::min(100.0, std::max(5.0, std::ceil(highest * 1.15 / 5.0) * 5.0));
  const Scale y(0, y_top, frame.bottom, frame.top, false);
  if (xr.empty()) {
    NoData(svg, frame);
    Axes(svg, frame, Scale(0, 1, frame.left, frame.right, false), {}, y, LinearTicks(0, y_top, 5),
         xlabel, ylabel, true);
    return Close(std::move(svg), 0);
  }
  if (step == 0.0) step = 1.0;
  // The bars of one iteration span 0.8 of it: 0.75 either side keeps the last clear of the frame.
  const double pad = x_axis == XAxis::kIteration ? 0.75 : step / 2;
  const Scale x(xr.lo - pad, xr.hi + pad, frame.left, frame.right, false);
  Axes(svg, frame, x, XTicks(xr, x_axis), y, LinearTicks(0, y_top, 5), xlabel, ylabel, true);
  const double num_series = static_cast<double>(std::max<std::size_t>(1, series.size()));
  // The bars of one step side by side (one iteration, or the smallest rollout step).
  const double width = 0.8 * step / num_series;
  long bars = 0;
  for (std::size_t e = 0; e < series.size(); ++e) {
    const double offset = (static_cast<double>(e) - 0.5 * (num_series - 1)) * width;
    for (const IterationSummary& s : series[e].summary->iterations) {
      const int n = s.*denominator;
      if (n == 0) continue;
      const double p = s.*percent;
      const double left = x(at(s) + offset - width / 2);
      const double right = x(at(s) + offset + width / 2);
      const double bar_top = y(p);
      const long count = std::lround(p * n / 100.0);
      svg += "<rect x=\"" + Px(left) + "\" y=\"" + Px(bar_top) + "\" width=\"" +
             Px(std::max(0.5, right - left)) + "\" height=\"" + Px(frame.bottom - bar_top) +
             "\" fill=\"" + Colour(e) + "\" fill-opacity=\"0.85\"><title>" +
             Xml(series[e].title + ", iteration " + std::to_string(s.iteration) +
                 RolloutsNote(s, x_axis) + ": " + Value(p) + " % unstable (" +
                 std::to_string(count) + " of " + std::to_string(n) + ")") +
             "</title></rect>";
      ++bars;
    }
    svg += "\n";
  }
  return Close(std::move(svg), bars);
}

std::string DistanceFigureSvg(const std::string& title, const std::vector<FigureSeries>& series,
                              const std::vector<int>& iterations) {
  const std::size_t panels = std::max<std::size_t>(1, iterations.size());
  const double width = std::max(kWidth, 80 + 400 * static_cast<double>(panels));
  std::string svg = Open("distance", width, kHeight, title);
  std::vector<LegendEntry> legend;
  Range xr, yr;
  bool all_seconds = true;
  for (std::size_t e = 0; e < series.size(); ++e) {
    bool any = false;
    for (const DistanceSummary& d : series[e].summary->distances) {
      if (std::find(iterations.begin(), iterations.end(), d.iteration) == iterations.end())
        continue;
      const double dt = series[e].dt_s;
      if (!(dt > 0)) all_seconds = false;
      for (std::size_t t = 0; t < d.per_step.size(); ++t) {
        const Band& band = d.per_step[t];
        if (band.count == 0) continue;
        any = true;
        xr.Add(dt > 0 ? dt * static_cast<double>(t) : static_cast<double>(t));
        yr.AddPositive(band.lower);
        yr.AddPositive(band.median);
        yr.AddPositive(band.upper);
      }
    }
    if (any) legend.push_back({series[e].title, e, false, false});
  }
  const double top = Legend(svg, legend, kLeft, 46, width - kRight) + 22;  // + panel titles
  const double gap = 28;
  const double panel_width = (width - kLeft - kRight - gap * static_cast<double>(panels - 1)) /
                             static_cast<double>(panels);
  const Range y_range = LogRange(yr);
  const std::string x_label = all_seconds ? "time [s]" : "time step";
  long points = 0;
  for (std::size_t p = 0; p < panels; ++p) {
    const double left = kLeft + static_cast<double>(p) * (panel_width + gap);
    const Frame frame{left, top, left + panel_width, kHeight - kBottom};
    const int iteration = p < iterations.size() ? iterations[p] : 0;
    svg +=
        "<text x=\"" + Px((frame.left + frame.right) / 2) + "\" y=\"" + Px(top - 6) +
        "\" text-anchor=\"middle\" font-weight=\"bold\">" +
        (iteration > 0 ? "iteration " + std::to_string(iteration) : std::string("no iteration")) +
        "</text>\n";
    const std::string y_label = p == 0 ? "distance to target [m] (median, 68.27 % band)" : "";
    if (xr.empty()) {
      NoData(svg, frame);
      Axes(svg, frame, Scale(0, 1, frame.left, frame.right, false), {},
           Scale(0, 1, frame.bottom, frame.top, false), {}, x_label, y_label, true);
      continue;
    }
    const Scale x(xr.lo, xr.hi > xr.lo ? xr.hi : xr.lo + 1, frame.left, frame.right, false);
    const Scale y(y_range.lo, y_range.hi, frame.bottom, frame.top, true);
    Axes(svg, frame, x, LinearTicks(xr.lo, xr.hi, 5), y, LogTicks(y_range.lo, y_range.hi), x_label,
         y_label, true);
    std::string lines;
    bool panel_has_data = false;
    for (std::size_t e = 0; e < series.size(); ++e) {
      const DistanceSummary* found = nullptr;
      for (const DistanceSummary& d : series[e].summary->distances) {
        if (d.iteration == iteration) found = &d;
      }
      if (found == nullptr) continue;
      const double dt = series[e].dt_s;
      std::vector<std::vector<BandPoint>> segments(1);
      for (std::size_t t = 0; t < found->per_step.size(); ++t) {
        const Band& band = found->per_step[t];
        if (band.count == 0) {
          if (!segments.back().empty()) segments.emplace_back();
          continue;
        }
        segments.back().push_back(
            {dt > 0 ? dt * static_cast<double>(t) : static_cast<double>(t), band, ""});
      }
      if (found->per_step.empty()) continue;
      panel_has_data = true;
      const Band& last = found->per_step.back();
      points +=
          DrawBandLine(svg, segments, x, y, Colour(e), false, BandOpacity(legend.size()), false,
                       BandTooltip(series[e].title,
                                   "iteration " + std::to_string(iteration) + ", last step", last) +
                           " m",
                       &lines);
    }
    svg += lines;
    if (!panel_has_data) NoData(svg, frame);
  }
  return Close(std::move(svg), points);
}

namespace {

// A canonical value for a legend: a number in the fewest digits that read back exactly (the
// canonical text holds 17), anything else as it is.
std::string LegendValue(const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || !std::isfinite(v)) return text;
  // The fewest digits that read back exactly, without an exponent where plain digits are short
  // (10, not 1e+01).
  const bool plain = v == 0 || (std::fabs(v) >= 1e-4 && std::fabs(v) < 1e15);
  char buffer[32];
  for (int digits = 1; digits <= 17; ++digits) {
    std::snprintf(buffer, sizeof buffer, "%.*g", digits, v);
    if (std::strtod(buffer, nullptr) == v && (!plain || std::strchr(buffer, 'e') == nullptr)) break;
  }
  return buffer;
}

}  // namespace

std::vector<std::string> LegendTitles(const std::vector<std::string>& names,
                                      const std::vector<std::string>& papers,
                                      const std::vector<const config::ExperimentConfig*>& configs) {
  constexpr std::size_t kMaxVaried = 2;
  std::vector<std::string> titles;
  for (std::size_t i = 0; i < names.size(); ++i) {
    const std::string& paper = i < papers.size() ? papers[i] : "";
    titles.push_back(paper.empty() ? names[i] : names[i] + " (" + paper + ")");
  }
  // Each configuration as (dotted key, value) lines: its canonical text, one `key=value` a line.
  std::vector<std::map<std::string, std::string>> settings;
  for (const config::ExperimentConfig* c : configs) {
    if (c == nullptr) continue;
    std::map<std::string, std::string> lines;
    std::istringstream text(config::CanonicalText(*c));
    for (std::string line; std::getline(text, line);) {
      const std::size_t eq = line.find('=');
      if (eq != std::string::npos) lines[line.substr(0, eq)] = line.substr(eq + 1);
    }
    settings.push_back(std::move(lines));
  }
  if (settings.size() < 2) return titles;
  // Every key any of them sets, varied where one differs. The canonical text leaves some
  // top-level defaults out (`algorithm` for MD-GPS) together with the blocks only another value
  // has (`bc.*`): a top-level key that some leave out is varied, the keys of such blocks are not
  // (the top-level key names them).
  std::set<std::string> keys;
  for (const auto& lines : settings) {
    for (const auto& [key, value] : lines) keys.insert(key);
  }
  std::vector<std::string> varied;
  for (const std::string& key : keys) {
    const auto first = settings.front().find(key);
    for (std::size_t k = 1; k < settings.size(); ++k) {
      const auto other = settings[k].find(key);
      const bool left_out = (first == settings.front().end()) != (other == settings[k].end());
      if (left_out ? key.find('.') == std::string::npos
                   : other != settings[k].end() && other->second != first->second) {
        varied.push_back(key);
        break;
      }
    }
  }
  if (varied.empty() || varied.size() > kMaxVaried) return titles;
  auto leaf = [](const std::string& key) { return key.substr(key.rfind('.') + 1); };
  const bool clash = varied.size() == 2 && leaf(varied[0]) == leaf(varied[1]);
  std::size_t next = 0;
  for (std::size_t i = 0; i < names.size() && i < configs.size(); ++i) {
    if (configs[i] == nullptr) continue;
    const std::map<std::string, std::string>& own = settings[next++];
    std::string suffix;
    for (const std::string& key : varied) {
      const auto value = own.find(key);
      suffix += (suffix.empty() ? ": " : ", ") + (clash ? key : leaf(key)) + " " +
                (value == own.end() ? "default" : LegendValue(value->second));
    }
    titles[i] += suffix;
  }
  return titles;
}

std::string GroupFigureSvg(config::FigureKind kind, bool policy, const std::string& title,
                           const std::vector<FigureSeries>& series,
                           const std::vector<int>& iterations,
                           const std::vector<FigureLevel>& levels, XAxis x_axis) {
  switch (kind) {
    case config::FigureKind::kCost:
      if (policy) {
        return CostFigureSvg(title, "global-policy cost (median, 68.27 % band)", series,
                             {{&IterationSummary::policy_cost, " training", false, true},
                              {&IterationSummary::test_cost, " held-out", true, false}},
                             levels, x_axis);
      }
      return CostFigureSvg(title, "sample cost (median, 68.27 % band)", series, {CostFigureCurve()},
                           levels, x_axis);
    case config::FigureKind::kDistance: return DistanceFigureSvg(title, series, iterations);
    case config::FigureKind::kUnstable:
      if (policy) {
        return UnstableFigureSvg(title, "unstable global-policy rollouts [%]", series,
                                 &IterationSummary::policy_unstable_percent,
                                 &IterationSummary::policy_evaluations, x_axis);
      }
      return UnstableFigureSvg(title, "unstable sampled trajectories [%]", series,
                               &IterationSummary::sample_unstable_percent,
                               &IterationSummary::samples, x_axis);
  }
  return "";
}

namespace {

std::string CsvNumber(double value) {
  if (std::isnan(value)) return "";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.10g", value);
  return buffer;
}

}  // namespace

std::string GroupFigureCsv(config::FigureKind kind, bool policy,
                           const std::vector<FigureSeries>& series,
                           const std::vector<int>& iterations) {
  std::ostringstream out;
  switch (kind) {
    case config::FigureKind::kCost: {
      CsvRow(out, {"experiment", "curve", "iteration", "seeds", "values", "median", "lower",
                   "upper", "rollouts"});
      const std::vector<std::pair<Band IterationSummary::*, const char*>> curves =
          policy ? std::vector<std::pair<Band IterationSummary::*,
                                         const char*>>{{&IterationSummary::policy_cost, "training"},
                                                       {&IterationSummary::test_cost, "held-out"}}
                 : std::vector<std::pair<Band IterationSummary::*, const char*>>{
                       {&IterationSummary::sample_cost, "sample"}};
      for (const FigureSeries& s : series) {
        for (const auto& [band_of, curve] : curves) {
          for (const IterationSummary& it : s.summary->iterations) {
            const Band& b = it.*band_of;
            if (b.count == 0) continue;
            CsvRow(out, {s.title, curve, std::to_string(it.iteration), std::to_string(it.seeds),
                         std::to_string(b.count), CsvNumber(b.median), CsvNumber(b.lower),
                         CsvNumber(b.upper), CsvNumber(it.env_samples_per_run)});
          }
        }
      }
      break;
    }
    case config::FigureKind::kUnstable: {
      CsvRow(out, {"experiment", "iteration", "trajectories", "unstable", "unstable_percent",
                   "rollouts"});
      for (const FigureSeries& s : series) {
        for (const IterationSummary& it : s.summary->iterations) {
          const int n = policy ? it.policy_evaluations : it.samples;
          if (n == 0) continue;
          const int unstable = policy ? it.policy_unstable : it.sample_unstable;
          const double percent = policy ? it.policy_unstable_percent : it.sample_unstable_percent;
          CsvRow(out,
                 {s.title, std::to_string(it.iteration), std::to_string(n),
                  std::to_string(unstable), CsvNumber(percent), CsvNumber(it.env_samples_per_run)});
        }
      }
      break;
    }
    case config::FigureKind::kDistance: {
      CsvRow(out, {"experiment", "iteration", "time_step", "time_s", "trajectories", "median",
                   "lower", "upper", "rollouts"});
      for (const FigureSeries& s : series) {
        for (int iteration : iterations) {
          for (const DistanceSummary& d : s.summary->distances) {
            if (d.iteration != iteration) continue;
            const IterationSummary* at = FindIteration(*s.summary, iteration);
            const std::string rollouts = at != nullptr ? CsvNumber(at->env_samples_per_run) : "";
            for (std::size_t t = 0; t < d.per_step.size(); ++t) {
              const Band& b = d.per_step[t];
              CsvRow(out, {s.title, std::to_string(iteration), std::to_string(t),
                           s.dt_s > 0 ? CsvNumber(s.dt_s * static_cast<double>(t)) : "",
                           std::to_string(b.count), CsvNumber(b.median), CsvNumber(b.lower),
                           CsvNumber(b.upper), rollouts});
            }
          }
        }
      }
      break;
    }
  }
  return out.str();
}

}  // namespace gps::report
