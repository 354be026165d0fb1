#include "fullslam/report/svg_plot.h"

#include <algorithm>
#include <sstream>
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

TEST(SvgPlot, ThinsALinesPointsToThePixelButKeepsItsShape) {
  // 20000 points out along x and back along y = 1: the plot is a few
  // hundred pixels wide, so most points fall within half a pixel of the
  // last one written; the turn and both ends stay.
  std::vector<Eigen::Vector2d> points;
  for (int i = 0; i <= 10000; ++i) points.emplace_back(i * 1e-4, 0.0);
  for (int i = 10000; i >= 0; --i) points.emplace_back(i * 1e-4, 1.0);
  SvgPlot plot{SvgPlot::Options()};
  plot.AddLine("dense", points, "#000000");
  const std::string svg = plot.ToSvg();
  const std::size_t begin = svg.find("points=\"") + 8;
  const std::string list = svg.substr(begin, svg.find('"', begin) - begin);
  std::vector<std::pair<double, double>> written;
  std::istringstream in(list);
  double x = 0, y = 0;
  char comma = 0;
  while (in >> x >> comma >> y) written.emplace_back(x, y);
  EXPECT_LT(written.size(), 4000U);
  EXPECT_GT(written.size(), 100U);
  // Ends: the first point (0, 0) and the last (0, 1) are both at the left edge.
  EXPECT_NEAR(written.front().first, written.back().first, 1e-6);
  EXPECT_NE(written.front().second, written.back().second);
  // The far end of the out leg (x = 1) is reached.
  double right = 0;
  for (const auto& p : written) right = std::max(right, p.first);
  EXPECT_GT(right - written.front().first, 100.0);
  EXPECT_TRUE(WellFormed(svg));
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
