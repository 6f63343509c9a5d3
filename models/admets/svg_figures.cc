#include "models/admets/svg_figures.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

namespace safetune::admets {

std::string SvgEscape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

namespace {

constexpr const char* kPalette[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
constexpr int kPaletteSize = 10;

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

std::string TickLabel(double v) {
  if (std::abs(v) < 1e-12) return "0";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

// "Nice" linear ticks covering [lo, hi] (steps 1, 2, 5 × 10^k); lo/hi are widened to the ticks.
std::vector<double> NiceTicks(double* lo, double* hi, int target) {
  if (!(*hi > *lo)) {
    const double pad = std::max(1e-3, std::abs(*lo) * 0.1);
    *lo -= pad;
    *hi += pad;
  }
  const double raw = (*hi - *lo) / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    step = m * mag;
    if (step >= raw) break;
  }
  const double first = std::floor(*lo / step + 1e-9) * step;
  const double last = std::ceil(*hi / step - 1e-9) * step;
  std::vector<double> ticks;
  for (double t = first; t <= last + step * 1e-6; t += step) ticks.push_back(t);
  *lo = first;
  *hi = last;
  return ticks;
}

// Decade ticks (with 2 and 5 when the range spans at most two decades) on [lo, hi] > 0.
std::vector<double> LogTicks(double* lo, double* hi) {
  if (!(*hi > *lo)) {
    *lo /= 2.0;
    *hi *= 2.0;
  }
  const int d0 = static_cast<int>(std::floor(std::log10(*lo) + 1e-9));
  const int d1 = static_cast<int>(std::ceil(std::log10(*hi) - 1e-9));
  *lo = std::pow(10.0, d0);
  *hi = std::pow(10.0, std::max(d1, d0 + 1));
  std::vector<double> ticks;
  const bool fine = d1 - d0 <= 2;
  for (int d = d0; d <= std::max(d1, d0 + 1); ++d) {
    const double base = std::pow(10.0, d);
    ticks.push_back(base);
    if (fine && d < std::max(d1, d0 + 1)) {
      ticks.push_back(2.0 * base);
      ticks.push_back(5.0 * base);
    }
  }
  return ticks;
}

struct Frame {
  double left = 72, right = 190, top = 44, bottom = 64;
  double width = 720, height = 440;
  double x0() const { return left; }
  double x1() const { return width - right; }
  double y0() const { return height - bottom; }  // bottom edge in pixels
  double y1() const { return top; }
};

void Header(std::ostringstream& os, const Frame& f, const std::string& title) {
  os << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
     << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << f.width << "\" height=\""
     << f.height << "\" viewBox=\"0 0 " << f.width << " " << f.height
     << "\" font-family=\"DejaVu Sans, Arial, sans-serif\" font-size=\"12\">\n"
     << "<rect x=\"0\" y=\"0\" width=\"" << f.width << "\" height=\"" << f.height
     << "\" fill=\"white\"/>\n"
     << "<text x=\"" << Num(f.width / 2) << "\" y=\"24\" text-anchor=\"middle\" font-size=\"15\""
     << " font-weight=\"bold\">" << SvgEscape(title) << "</text>\n";
}

void YAxis(std::ostringstream& os, const Frame& f, const std::vector<double>& ticks, double lo,
           double hi, const std::string& label) {
  auto py = [&](double v) { return f.y0() - (v - lo) / (hi - lo) * (f.y0() - f.y1()); };
  os << "<g stroke=\"#dddddd\" stroke-width=\"1\">\n";
  for (double t : ticks) {
    os << "<line x1=\"" << Num(f.x0()) << "\" y1=\"" << Num(py(t)) << "\" x2=\"" << Num(f.x1())
       << "\" y2=\"" << Num(py(t)) << "\"/>\n";
  }
  os << "</g>\n<g text-anchor=\"end\">\n";
  for (double t : ticks) {
    os << "<text x=\"" << Num(f.x0() - 6) << "\" y=\"" << Num(py(t) + 4) << "\">"
       << SvgEscape(TickLabel(t)) << "</text>\n";
  }
  os << "</g>\n";
  if (lo < 0.0 && hi > 0.0) {
    os << "<line x1=\"" << Num(f.x0()) << "\" y1=\"" << Num(py(0.0)) << "\" x2=\"" << Num(f.x1())
       << "\" y2=\"" << Num(py(0.0)) << "\" stroke=\"#888888\" stroke-width=\"1\"/>\n";
  }
  const double cy = (f.y0() + f.y1()) / 2;
  os << "<text x=\"18\" y=\"" << Num(cy) << "\" text-anchor=\"middle\" transform=\"rotate(-90 18 "
     << Num(cy) << ")\">" << SvgEscape(label) << "</text>\n";
}

void FrameBox(std::ostringstream& os, const Frame& f) {
  os << "<rect x=\"" << Num(f.x0()) << "\" y=\"" << Num(f.y1()) << "\" width=\""
     << Num(f.x1() - f.x0()) << "\" height=\"" << Num(f.y0() - f.y1())
     << "\" fill=\"none\" stroke=\"#333333\" stroke-width=\"1\"/>\n";
}

bool Finite(double v) { return std::isfinite(v); }

}  // namespace

std::string LineChartSvg(const SvgLineChart& chart) {
  Frame f;
  f.width = chart.width;
  f.height = chart.height;
  // Data ranges over the drawable points.
  double xlo = std::numeric_limits<double>::infinity(), xhi = -xlo, ylo = xlo, yhi = -xlo;
  auto usable = [&](double x, double y) {
    return Finite(x) && Finite(y) && (!chart.log_x || x > 0.0);
  };
  for (const SvgSeries& s : chart.series) {
    for (std::size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (!usable(s.x[i], s.y[i])) continue;
      xlo = std::min(xlo, s.x[i]);
      xhi = std::max(xhi, s.x[i]);
      ylo = std::min(ylo, s.y[i]);
      yhi = std::max(yhi, s.y[i]);
    }
  }
  if (!Finite(xlo)) {
    xlo = chart.log_x ? 1.0 : 0.0;
    xhi = chart.log_x ? 10.0 : 1.0;
    ylo = 0.0;
    yhi = 1.0;
  }
  const std::vector<double> xt = chart.log_x ? LogTicks(&xlo, &xhi) : NiceTicks(&xlo, &xhi, 8);
  const std::vector<double> yt = NiceTicks(&ylo, &yhi, 6);
  auto px = [&](double x) {
    const double u = chart.log_x
                         ? (std::log10(x) - std::log10(xlo)) / (std::log10(xhi) - std::log10(xlo))
                         : (x - xlo) / (xhi - xlo);
    return f.x0() + u * (f.x1() - f.x0());
  };
  auto py = [&](double y) { return f.y0() - (y - ylo) / (yhi - ylo) * (f.y0() - f.y1()); };

  std::ostringstream os;
  Header(os, f, chart.title);
  YAxis(os, f, yt, ylo, yhi, chart.y_label);
  os << "<g stroke=\"#eeeeee\" stroke-width=\"1\">\n";
  for (double t : xt) {
    os << "<line x1=\"" << Num(px(t)) << "\" y1=\"" << Num(f.y1()) << "\" x2=\"" << Num(px(t))
       << "\" y2=\"" << Num(f.y0()) << "\"/>\n";
  }
  os << "</g>\n<g text-anchor=\"middle\">\n";
  for (double t : xt) {
    os << "<text x=\"" << Num(px(t)) << "\" y=\"" << Num(f.y0() + 18) << "\">"
       << SvgEscape(TickLabel(t)) << "</text>\n";
  }
  os << "</g>\n<text x=\"" << Num((f.x0() + f.x1()) / 2) << "\" y=\"" << Num(f.height - 18)
     << "\" text-anchor=\"middle\">" << SvgEscape(chart.x_label) << "</text>\n";
  FrameBox(os, f);

  int k = 0;
  for (const SvgSeries& s : chart.series) {
    const char* color = kPalette[k % kPaletteSize];
    os << "<g class=\"series\" data-name=\"" << SvgEscape(s.name) << "\">\n";
    std::string points;
    for (std::size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (!usable(s.x[i], s.y[i])) continue;
      points += (points.empty() ? "" : " ") + Num(px(s.x[i])) + "," + Num(py(s.y[i]));
    }
    if (s.line && !points.empty()) {
      os << "<polyline fill=\"none\" stroke=\"" << color << "\" stroke-width=\"2\" points=\""
         << points << "\"/>\n";
    }
    for (std::size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
      if (!usable(s.x[i], s.y[i])) continue;
      os << "<circle cx=\"" << Num(px(s.x[i])) << "\" cy=\"" << Num(py(s.y[i]))
         << "\" r=\"3.5\" fill=\"" << color << "\"/>\n";
      if (i < s.point_labels.size() && !s.point_labels[i].empty()) {
        os << "<text x=\"" << Num(px(s.x[i]) + 6) << "\" y=\"" << Num(py(s.y[i]) - 6)
           << "\" font-size=\"10\" fill=\"" << color << "\">" << SvgEscape(s.point_labels[i])
           << "</text>\n";
      }
    }
    os << "</g>\n";
    // Legend entry.
    const double ly = f.y1() + 8 + 18 * k;
    os << "<line x1=\"" << Num(f.x1() + 12) << "\" y1=\"" << Num(ly) << "\" x2=\""
       << Num(f.x1() + 32) << "\" y2=\"" << Num(ly) << "\" stroke=\"" << color
       << "\" stroke-width=\"2\"/>\n<circle cx=\"" << Num(f.x1() + 22) << "\" cy=\"" << Num(ly)
       << "\" r=\"3.5\" fill=\"" << color << "\"/>\n<text x=\"" << Num(f.x1() + 38) << "\" y=\""
       << Num(ly + 4) << "\">" << SvgEscape(s.name) << "</text>\n";
    ++k;
  }
  os << "</svg>\n";
  return os.str();
}

std::string BarChartSvg(const SvgBarChart& chart) {
  Frame f;
  f.width = chart.width;
  f.height = chart.height;
  f.bottom = 96;  // room for rotated names
  double ylo = 0.0, yhi = 0.0;
  for (const SvgBar& b : chart.bars) {
    for (double v : {b.value, b.lo, b.hi}) {
      if (Finite(v)) {
        ylo = std::min(ylo, v);
        yhi = std::max(yhi, v);
      }
    }
    if (b.has_marker && Finite(b.marker)) {
      ylo = std::min(ylo, b.marker);
      yhi = std::max(yhi, b.marker);
    }
  }
  if (!(yhi > ylo)) yhi = ylo + 1.0;
  const std::vector<double> yt = NiceTicks(&ylo, &yhi, 6);
  auto py = [&](double y) { return f.y0() - (y - ylo) / (yhi - ylo) * (f.y0() - f.y1()); };
  std::ostringstream os;
  Header(os, f, chart.title);
  YAxis(os, f, yt, ylo, yhi, chart.y_label);
  FrameBox(os, f);
  const double n = std::max<double>(1.0, static_cast<double>(chart.bars.size()));
  const double slot = (f.x1() - f.x0()) / n;
  const double bw = slot * 0.6;
  for (std::size_t i = 0; i < chart.bars.size(); ++i) {
    const SvgBar& b = chart.bars[i];
    const char* color = kPalette[i % kPaletteSize];
    const double cx = f.x0() + slot * (static_cast<double>(i) + 0.5);
    os << "<g class=\"bar\" data-name=\"" << SvgEscape(b.name) << "\">\n";
    if (Finite(b.value)) {
      const double top = py(std::max(b.value, 0.0));
      const double bottom = py(std::min(b.value, 0.0));
      os << "<rect x=\"" << Num(cx - bw / 2) << "\" y=\"" << Num(top) << "\" width=\"" << Num(bw)
         << "\" height=\"" << Num(std::max(0.5, bottom - top)) << "\" fill=\"" << color
         << "\" fill-opacity=\"0.8\"/>\n";
      double label_at = std::max(b.value, 0.0);
      if (Finite(b.hi)) label_at = std::max(label_at, b.hi);
      if (b.has_marker && Finite(b.marker)) label_at = std::max(label_at, b.marker);
      os << "<text x=\"" << Num(cx) << "\" y=\"" << Num(py(label_at) - 9)
         << "\" text-anchor=\"middle\" font-size=\"10\">"
         << SvgEscape(TickLabel(std::round(b.value * 1000.0) / 1000.0)) << "</text>\n";
    }
    if (Finite(b.lo) && Finite(b.hi) && b.hi > b.lo) {
      os << "<g stroke=\"#222222\" stroke-width=\"1.5\">\n<line x1=\"" << Num(cx) << "\" y1=\""
         << Num(py(b.lo)) << "\" x2=\"" << Num(cx) << "\" y2=\"" << Num(py(b.hi)) << "\"/>\n"
         << "<line x1=\"" << Num(cx - bw / 5) << "\" y1=\"" << Num(py(b.lo)) << "\" x2=\""
         << Num(cx + bw / 5) << "\" y2=\"" << Num(py(b.lo)) << "\"/>\n<line x1=\""
         << Num(cx - bw / 5) << "\" y1=\"" << Num(py(b.hi)) << "\" x2=\"" << Num(cx + bw / 5)
         << "\" y2=\"" << Num(py(b.hi)) << "\"/>\n</g>\n";
    }
    if (b.has_marker && Finite(b.marker)) {
      const double my = py(b.marker);
      os << "<polygon points=\"" << Num(cx) << "," << Num(my - 6) << " " << Num(cx + 6) << ","
         << Num(my) << " " << Num(cx) << "," << Num(my + 6) << " " << Num(cx - 6) << "," << Num(my)
         << "\" fill=\"white\" stroke=\"#222222\" stroke-width=\"1.5\"/>\n";
    }
    const double ly = f.y0() + 14;
    os << "<text x=\"" << Num(cx) << "\" y=\"" << Num(ly) << "\" text-anchor=\"end\" transform="
       << "\"rotate(-35 " << Num(cx) << " " << Num(ly) << ")\">" << SvgEscape(b.name)
       << "</text>\n</g>\n";
  }
  // Legend.
  double ly = f.y1() + 8;
  if (!chart.bar_legend.empty()) {
    os << "<rect x=\"" << Num(f.x1() + 12) << "\" y=\"" << Num(ly - 6) << "\" width=\"20\" "
       << "height=\"12\" fill=\"#7f7f7f\" fill-opacity=\"0.8\"/>\n<line x1=\"" << Num(f.x1() + 22)
       << "\" y1=\"" << Num(ly - 8) << "\" x2=\"" << Num(f.x1() + 22) << "\" y2=\"" << Num(ly + 8)
       << "\" stroke=\"#222222\" stroke-width=\"1.5\"/>\n<text x=\"" << Num(f.x1() + 38)
       << "\" y=\"" << Num(ly + 4) << "\">" << SvgEscape(chart.bar_legend) << "</text>\n";
    ly += 20;
  }
  if (!chart.marker_legend.empty()) {
    const double cx = f.x1() + 22;
    os << "<polygon points=\"" << Num(cx) << "," << Num(ly - 6) << " " << Num(cx + 6) << ","
       << Num(ly) << " " << Num(cx) << "," << Num(ly + 6) << " " << Num(cx - 6) << "," << Num(ly)
       << "\" fill=\"white\" stroke=\"#222222\" stroke-width=\"1.5\"/>\n<text x=\""
       << Num(f.x1() + 38) << "\" y=\"" << Num(ly + 4) << "\">" << SvgEscape(chart.marker_legend)
       << "</text>\n";
  }
  os << "</svg>\n";
  return os.str();
}

namespace {

bool Ok(const PolicyBenchResult& p) { return p.status == PolicyBenchResult::Status::kOk; }

// The main policies that ran, then the unconstrained variant when it ran.
std::vector<const PolicyBenchResult*> Shown(const AdmetsBenchResult& r) {
  std::vector<const PolicyBenchResult*> out;
  for (const PolicyBenchResult& p : r.policies) {
    if (Ok(p)) out.push_back(&p);
  }
  if (r.unconstrained && Ok(*r.unconstrained)) out.push_back(&*r.unconstrained);
  return out;
}

double Gain(const PolicyBenchResult& p, bool pooled) {
  return pooled ? p.info_gain_pooled : p.info_gain.mean;
}

std::string Protocol(const AdmetsBenchResult& r) {
  std::ostringstream os;
  os << r.subjects.size() << " rats x " << r.options.replay.trials << " trials, "
     << r.options.replay.steps << " steps, seed " << r.options.replay.seed;
  return os.str();
}

std::string GainName(bool pooled) {
  return pooled ? "pooled information gain 1 - mean(e_t)/mean(e_0)"
                : "information gain (mean over trials)";
}

}  // namespace

std::string InfoGainPerStepSvg(const AdmetsBenchResult& result, bool pooled) {
  SvgLineChart c;
  c.title = "Information gain per step (" + Protocol(result) + ")";
  c.x_label = "step (proposals after the safe seeds)";
  c.y_label = GainName(pooled);
  for (const PolicyBenchResult* p : Shown(result)) {
    SvgSeries s;
    s.name = p->label;
    const std::vector<double>& curve =
        pooled ? p->info_gain_pooled_per_step : p->info_gain_per_step;
    s.x.push_back(0.0);
    s.y.push_back(0.0);
    for (std::size_t k = 0; k < curve.size(); ++k) {
      s.x.push_back(static_cast<double>(k + 1));
      s.y.push_back(curve[k]);
    }
    c.series.push_back(std::move(s));
  }
  return LineChartSvg(c);
}

std::string InfoGainBarsSvg(const AdmetsBenchResult& result) {
  SvgBarChart c;
  c.title = "Overall information gain (" + Protocol(result) + ")";
  c.y_label = "information gain after the last step";
  c.bar_legend = "mean, 95% CI";
  c.marker_legend = "pooled gain";
  for (const PolicyBenchResult* p : Shown(result)) {
    SvgBar b;
    b.name = p->label;
    b.value = p->info_gain.mean;
    b.lo = p->info_gain.lo;
    b.hi = p->info_gain.hi;
    b.marker = p->info_gain_pooled;
    b.has_marker = true;
    c.bars.push_back(std::move(b));
  }
  return BarChartSvg(c);
}

std::string AccuracyVsTimeSvg(const AdmetsBenchResult& result, bool pooled) {
  SvgLineChart c;
  c.title = "Information gain versus decision time (" + Protocol(result) + ")";
  c.x_label = "median decision time per proposal, ms (log scale)";
  c.y_label = GainName(pooled);
  c.log_x = true;
  for (const PolicyBenchResult* p : Shown(result)) {
    SvgSeries s;
    s.name = p->label;
    s.line = false;
    s.x.push_back(p->decision_ms_median);
    s.y.push_back(Gain(*p, pooled));
    c.series.push_back(std::move(s));
  }
  return LineChartSvg(c);
}

std::string SafetyTradeoffSvg(const AdmetsBenchResult& result, bool pooled) {
  SvgLineChart c;
  c.title = "Safety trade-off: " + result.options.sweep_policy + " lambda1 sweep (" +
            Protocol(result) + ")";
  c.x_label = "probability of a trial without an unsafe proposal (true DS < 0)";
  c.y_label = GainName(pooled);
  SvgSeries sweep;
  sweep.name = result.options.sweep_policy + " lambda1 sweep";
  for (const PolicyBenchResult& p : result.lambda_sweep) {
    if (!Ok(p)) continue;
    sweep.x.push_back(p.p_no_unsafe);
    sweep.y.push_back(Gain(p, pooled));
    sweep.point_labels.push_back("lambda1=" + TickLabel(p.options.lambda1));
  }
  if (!sweep.x.empty()) c.series.push_back(std::move(sweep));
  if (result.unconstrained && Ok(*result.unconstrained)) {
    SvgSeries u;
    u.name = result.unconstrained->label;
    u.line = false;
    u.x.push_back(result.unconstrained->p_no_unsafe);
    u.y.push_back(Gain(*result.unconstrained, pooled));
    c.series.push_back(std::move(u));
  }
  for (const PolicyBenchResult& p : result.policies) {
    if (!Ok(p) || p.label == result.options.sweep_policy) continue;
    SvgSeries b;
    b.name = p.label;
    b.line = false;
    b.x.push_back(p.p_no_unsafe);
    b.y.push_back(Gain(p, pooled));
    c.series.push_back(std::move(b));
  }
  return LineChartSvg(c);
}

}  // namespace safetune::admets
