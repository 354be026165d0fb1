#include "fullslam/report/svg_plot.h"

#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace fullslam {
namespace {

using ::testing::HasSubstr;

// Minimal well-formedness check: every element opened is closed in order.
bool WellFormed(const std::string& xml) {
  std::vector<std::string> stack;
  std::size_t i = 0;
  while ((i = xml.find('<', i)) != std::string::npos) {
    const std::size_t end = xml.find('>', i);
    if (end == std::string::npos) return false;
    const std::string tag = xml.substr(i + 1, end - i - 1);
    i = end + 1;
    if (tag.empty() || tag[0] == '?' || tag[0] == '!') continue;
    if (tag.back() == '/') continue;
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name) return false;
      stack.pop_back();
    } else {
      stack.push_back(tag.substr(0, tag.find_first_of(" \n")));
    }
  }
  return stack.empty();
}

TEST(SvgPlot, WritesWellFormedSvgWithEverySeries) {
  SvgPlot::Options o;
  o.title = "a <title> & more";
  o.x_label = "x [m]";
  o.y_label = "y [m]";
  o.equal_aspect = true;
  SvgPlot plot(o);
  plot.AddLine("truth", {{0, 0}, {1, 1}, {2, 0}}, "#000000", 1.5, true);
  plot.AddPoints("landmarks", {{0.5, 0.5}}, "#ff0000");
  plot.AddEllipses("ellipses", {{0.5, 0.5}}, {Eigen::Vector2d(0.01, 0.04).asDiagonal()}, "#ff0000");
  plot.AddBand("bounds", 0.2, 0.8, "#00ff00");
  const std::string svg = plot.ToSvg();
  EXPECT_TRUE(WellFormed(svg)) << svg;
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  for (const char* name : {"truth", "landmarks", "ellipses", "bounds"}) {
    EXPECT_THAT(svg, HasSubstr(std::string("data-name=\"") + name + "\""));
  }
  EXPECT_THAT(svg, HasSubstr("a &lt;title&gt; &amp; more"));
  EXPECT_THAT(svg, HasSubstr("x [m]"));
  EXPECT_THAT(svg, HasSubstr("<ellipse"));
  EXPECT_THAT(svg, HasSubstr("<polyline"));
}

TEST(SvgPlot, EmptyPlotIsStillValid) {
  EXPECT_TRUE(WellFormed(SvgPlot(SvgPlot::Options()).ToSvg()));
}

}  // namespace
}  // namespace fullslam
