#include "models/admets/svg_figures.h"

#include <cmath>
#include <regex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace safetune::admets {
namespace {

// Checks that every tag is closed in order (self-closing tags and the XML declaration aside)
// and that no '<' or '&' appears raw in text. Returns the empty string when well-formed.
std::string WellFormed(const std::string& svg) {
  std::vector<std::string> stack;
  std::size_t i = 0;
  while (i < svg.size()) {
    if (svg[i] == '&') {
      const std::size_t semi = svg.find(';', i);
      const std::string ent = semi == std::string::npos ? "" : svg.substr(i, semi - i + 1);
      if (ent != "&amp;" && ent != "&lt;" && ent != "&gt;" && ent != "&quot;" && ent != "&apos;")
        return "raw & at " + std::to_string(i);
      i = semi + 1;
      continue;
    }
    if (svg[i] != '<') {
      if (svg[i] == '>') return "raw > at " + std::to_string(i);
      ++i;
      continue;
    }
    const std::size_t end = svg.find('>', i);
    if (end == std::string::npos) return "unterminated tag at " + std::to_string(i);
    const std::string tag = svg.substr(i + 1, end - i - 1);
    if (tag.find('<') != std::string::npos) return "'<' inside a tag at " + std::to_string(i);
    i = end + 1;
    if (tag.empty()) return "empty tag";
    if (tag[0] == '?') continue;
    if (tag.back() == '/') continue;
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name) return "unbalanced </" + name + ">";
      stack.pop_back();
      continue;
    }
    stack.push_back(tag.substr(0, tag.find_first_of(" \n\t")));
  }
  if (!stack.empty()) return "unclosed <" + stack.back() + ">";
  return "";
}

// Every numeric attribute value (coordinates, sizes) parses to a finite number.
std::string NumbersFinite(const std::string& svg) {
  if (svg.find("nan") != std::string::npos || svg.find("inf\"") != std::string::npos)
    return "nan/inf in output";
  static const std::regex kAttr(R"re(\s(x|y|x1|x2|y1|y2|cx|cy|r|width|height)="([^"]*)")re");
  int count = 0;
  for (std::sregex_iterator it(svg.begin(), svg.end(), kAttr), end; it != end; ++it) {
    const std::string v = (*it)[2];
    char* stop = nullptr;
    const double d = std::strtod(v.c_str(), &stop);
    if (stop == v.c_str() || *stop != '\0' || !std::isfinite(d)) return "bad number '" + v + "'";
    ++count;
  }
  static const std::regex kPoints(R"re(points="([^"]*)")re");
  for (std::sregex_iterator it(svg.begin(), svg.end(), kPoints), end; it != end; ++it) {
    const std::string v = (*it)[1];
    static const std::regex kNum(R"([-0-9.eE+]+)");
    for (std::sregex_iterator n(v.begin(), v.end(), kNum), e; n != e; ++n) {
      if (!std::isfinite(std::stod((*n)[0]))) return "bad point";
      ++count;
    }
  }
  return count > 0 ? "" : "no numbers at all";
}

PolicyBenchResult Policy(const std::string& label, double gain, double ms, double p_safe) {
  PolicyBenchResult p;
  p.label = p.policy = label;
  p.info_gain.mean = gain;
  p.info_gain.lo = gain - 0.1;
  p.info_gain.hi = gain + 0.1;
  p.info_gain_pooled = gain + 0.05;
  p.decision_ms_median = ms;
  p.p_no_unsafe = p_safe;
  p.unsafe_rate = 1.0 - p_safe;
  for (int k = 1; k <= 15; ++k) {
    p.info_gain_per_step.push_back(gain * k / 15.0);
    p.info_gain_pooled_per_step.push_back((gain + 0.05) * k / 15.0);
  }
  return p;
}

AdmetsBenchResult HandMade() {
  AdmetsBenchResult r;
  r.subjects = {"A", "B"};
  r.policies = {Policy("meta", 0.6, 3.0, 0.97), Policy("bao", -0.4, 0.002, 0.9),
                Policy("odd <name> & \"q\"", 0.2, 0.5, 0.95)};
  PolicyBenchResult nan = Policy("bad_policy", std::nan(""), 0.0, 0.9);  // non-finite, x = 0 on log
  r.policies.push_back(nan);
  PolicyBenchResult skipped = Policy("skipped_policy", 0.1, 1.0, 1.0);
  skipped.status = PolicyBenchResult::Status::kSkipped;
  r.policies.push_back(skipped);
  for (double l : {0.0, 0.3, 1.0, 10.0}) {
    PolicyBenchResult p = Policy("meta lambda1=x", 0.1 + 0.05 * l, 3.0, 1.0 - 0.02 * l);
    p.options.lambda1 = l;
    r.lambda_sweep.push_back(p);
  }
  r.unconstrained = Policy("meta unconstrained", 0.7, 3.0, 0.5);
  return r;
}

TEST(SvgFiguresTest, EveryFigureIsWellFormedFiniteAndNamesEverySeries) {
  const AdmetsBenchResult r = HandMade();
  const std::vector<std::pair<std::string, std::string>> figures = {
      {"per_step", InfoGainPerStepSvg(r, false)},
      {"per_step_pooled", InfoGainPerStepSvg(r, true)},
      {"bars", InfoGainBarsSvg(r)},
      {"vs_time", AccuracyVsTimeSvg(r, false)},
      {"tradeoff", SafetyTradeoffSvg(r, false)}};
  for (const auto& [name, svg] : figures) {
    SCOPED_TRACE(name);
    EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
    EXPECT_NE(svg.find("<svg xmlns=\"http://www.w3.org/2000/svg\""), std::string::npos);
    EXPECT_EQ(WellFormed(svg), "");
    EXPECT_EQ(NumbersFinite(svg), "");
    EXPECT_EQ(svg.find("odd <name>"), std::string::npos);  // escaped, never raw
    EXPECT_EQ(svg.find("skipped_policy"), std::string::npos);
  }
  for (const std::string label : {"meta", "bao", "meta unconstrained"}) {
    for (int f : {0, 1, 2, 3}) {
      EXPECT_NE(figures[f].second.find("data-name=\"" + label + "\""), std::string::npos)
          << label << " in " << figures[f].first;
    }
  }
  EXPECT_NE(figures[2].second.find("data-name=\"odd &lt;name&gt; &amp; &quot;q&quot;\""),
            std::string::npos);
  // The trade-off: the sweep as one series with a label per lambda1, the variant, the baselines.
  const std::string& t = figures[4].second;
  EXPECT_NE(t.find("data-name=\"meta lambda1 sweep\""), std::string::npos);
  for (const char* l : {"lambda1=0<", "lambda1=0.3<", "lambda1=1<", "lambda1=10<"}) {
    EXPECT_NE(t.find(l), std::string::npos) << l;
  }
  EXPECT_NE(t.find("data-name=\"bao\""), std::string::npos);
  // Axis titles are present.
  EXPECT_NE(figures[3].second.find("log scale"), std::string::npos);
  EXPECT_NE(figures[0].second.find("step (proposals after the safe seeds)"), std::string::npos);
}

TEST(SvgFiguresTest, LogAxisTicksAreDecadesAndPointsLieInsideThePlot) {
  SvgLineChart c;
  c.title = "t";
  c.x_label = "x";
  c.y_label = "y";
  c.log_x = true;
  c.series.push_back({"s", {0.002, 0.5, 30.0}, {0.1, 0.2, 0.3}, {}, false});
  const std::string svg = LineChartSvg(c);
  EXPECT_EQ(WellFormed(svg), "");
  for (const char* tick : {">0.001<", ">0.01<", ">0.1<", ">1<", ">10<", ">100<"}) {
    EXPECT_NE(svg.find(tick), std::string::npos) << tick;
  }
  static const std::regex kCircle(R"re(<circle cx="([^"]*)" cy="([^"]*)")re");
  int n = 0;
  for (std::sregex_iterator it(svg.begin(), svg.end(), kCircle), end; it != end; ++it) {
    const double cx = std::stod((*it)[1]);
    const double cy = std::stod((*it)[2]);
    if (cx > 720 - 190) continue;  // the legend's marker
    EXPECT_GE(cx, 72.0);
    EXPECT_LE(cy, 440.0 - 64.0 + 1e-9);
    EXPECT_GE(cy, 44.0 - 1e-9);
    ++n;
  }
  EXPECT_EQ(n, 3);
}

TEST(SvgFiguresTest, EscapesAllFiveXmlCharacters) {
  EXPECT_EQ(SvgEscape("a<b>&\"'"), "a&lt;b&gt;&amp;&quot;&apos;");
}

}  // namespace
}  // namespace safetune::admets
