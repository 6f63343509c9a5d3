// SVG figures of an ADMETS bench (the paper's Fig. 3 a–c and the safety trade-off), as text.
//
// Pure functions: data in, a standalone SVG document out (no plotting library, no files). Three
// chart primitives (line/point chart with optional log x axis, bar chart with 95% CI whiskers)
// and four figures built on them from an AdmetsBenchResult:
//   InfoGainPerStepSvg   (Fig. 3a) mean information gain after each step, one line per policy
//   InfoGainBarsSvg      (Fig. 3b) overall information gain per policy, 95% CI whiskers, pooled
//                        gain as a second marker
//   AccuracyVsTimeSvg    (Fig. 3c) information gain versus median decision time (log x axis)
//   SafetyTradeoffSvg    the λ1 sweep (and the unconstrained variant): information gain versus
//                        the probability of a trial without any unsafe proposal
// Text is XML-escaped; points with a non-finite coordinate (or a non-positive x on a log axis)
// are left out, so every number written is finite.
//
//   std::ofstream("fig3a_info_gain_per_step.svg") << InfoGainPerStepSvg(result);
#pragma once

#include <string>
#include <vector>

#include "models/admets/admets_bench.h"

namespace safetune::admets {

struct SvgSeries {
  std::string name;
  std::vector<double> x, y;
  std::vector<std::string> point_labels;  // empty, or one per point (drawn beside it)
  bool line = true;                       // connect the points
};

struct SvgLineChart {
  std::string title, x_label, y_label;
  bool log_x = false;
  std::vector<SvgSeries> series;
  int width = 720, height = 440;
};
std::string LineChartSvg(const SvgLineChart& chart);

struct SvgBar {
  std::string name;
  double value = 0.0;
  double lo = 0.0, hi = 0.0;  // whisker ends (equal to value: none)
  double marker = 0.0;        // a second value drawn as a diamond, when has_marker
  bool has_marker = false;
};

struct SvgBarChart {
  std::string title, y_label;
  std::string bar_legend = "mean", marker_legend;  // legend entries (empty: none)
  std::vector<SvgBar> bars;
  int width = 720, height = 440;
};
std::string BarChartSvg(const SvgBarChart& chart);

// XML text escaping (&, <, >, ", ').
std::string SvgEscape(const std::string& text);

// The four bench figures. `pooled` chooses the pooled gain instead of the mean per-trial gain.
std::string InfoGainPerStepSvg(const AdmetsBenchResult& result, bool pooled);
std::string InfoGainBarsSvg(const AdmetsBenchResult& result);
std::string AccuracyVsTimeSvg(const AdmetsBenchResult& result, bool pooled);
std::string SafetyTradeoffSvg(const AdmetsBenchResult& result, bool pooled);

}  // namespace safetune::admets
