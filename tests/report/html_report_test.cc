#include "fullslam/report/html_report.h"

#include <fstream>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace fullslam {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// A run's summary.json, with the figures the table shows.
std::string RunSummary() {
  nlohmann::json j;
  j["log"] = "constructed.log";
  j["ate_reference"] = "truth";
  j["map_alignment"] = "trajectory";
  j["graph"] = {{"ate", {{"rmse", 0.0510871}, {"median", 0.04321}, {"max", 0.123456}}},
                {"map_error", {{"rmse", 0.0587873}}},
                {"map_error_all", {{"rmse", 0.0912345}, {"mapped_landmarks", 75}}},
                {"landmarks", 75}};
  j["ekf"] = {{"ate", {{"rmse", 0.0674801}, {"median", 0.05}, {"max", 0.2}}},
              {"map_error", {{"rmse", 0.101551}}},
              {"map_error_all", {{"rmse", 0.25}}},
              {"landmarks", 74},
              {"nees_pose_mean", 3.14159}};
  j["odometry"] = {{"ate", {{"rmse", 1.532605}, {"median", 1.2}, {"max", 12345.6}}}};
  j["config"] = {{"solve_every", 100}};
  return j.dump();
}

// The cells of the comparison table's row for `estimator`.
std::string Row(const std::string& html, const std::string& estimator) {
  const std::size_t table = html.find("<table id=\"comparison\">");
  const std::size_t at = html.find("<tr><th>" + estimator + "</th>", table);
  if (table == std::string::npos || at == std::string::npos) return "";
  return html.substr(at, html.find("</tr>", at) - at);
}

TEST(ComparisonRows, ReadsEveryEstimatorOfARunSummary) {
  auto rows = ComparisonRows(RunSummary());
  ASSERT_TRUE(rows.ok()) << rows.status().ToString();
  ASSERT_EQ(rows->size(), 3U);
  EXPECT_EQ((*rows)[0].estimator, "graph");
  EXPECT_EQ((*rows)[0].ate_rmse, 0.0510871);
  EXPECT_EQ((*rows)[0].map_error_all, 0.0912345);
  EXPECT_FALSE((*rows)[0].nees.has_value());
  EXPECT_EQ((*rows)[1].estimator, "EKF");
  EXPECT_EQ((*rows)[1].nees, 3.14159);
  EXPECT_EQ((*rows)[2].estimator, "odometry (dead reckoning)");
  EXPECT_FALSE((*rows)[2].map_error.has_value());
  EXPECT_EQ(nlohmann::json::parse((*rows)[1].ToJson())["landmarks"].get<double>(), 74.0);
  EXPECT_FALSE(ComparisonRows("{not json").ok());
}

TEST(HtmlReport, OpensWithTheComparisonTableToFourDigits) {
  HtmlReport report;
  report.title = "constructed.log";
  report.summary_json = RunSummary();
  report.comparison = *ComparisonRows(report.summary_json);
  report.figures.push_back({"Position error over time", "<?xml?>\n<svg id=\"e\"></svg>"});
  const std::string html = report.ToHtml();
  // The table comes first, before any figure; the key dump is folded away.
  EXPECT_LT(html.find("<table id=\"comparison\">"), html.find("<h2>Position error over time"));
  EXPECT_LT(html.find("<svg id=\"e\">"), html.find("<details>"));
  EXPECT_LT(html.find("<details>"), html.find("<table id=\"summary\">"));
  EXPECT_THAT(html, Not(HasSubstr("<?xml")));
  EXPECT_EQ(Row(html, "graph"),
            "<tr><th>graph</th><td class=\"num\">0.05109</td><td class=\"num\">0.04321</td>"
            "<td class=\"num\">0.1235</td><td class=\"num\">0.05879</td>"
            "<td class=\"num\">0.09123</td><td class=\"num\">75</td><td class=\"num\">n/a</td>");
  EXPECT_EQ(Row(html, "EKF"),
            "<tr><th>EKF</th><td class=\"num\">0.06748</td><td class=\"num\">0.05</td>"
            "<td class=\"num\">0.2</td><td class=\"num\">0.1016</td><td class=\"num\">0.25</td>"
            "<td class=\"num\">74</td><td class=\"num\">3.142</td>");
  EXPECT_EQ(Row(html, "odometry (dead reckoning)"),
            "<tr><th>odometry (dead reckoning)</th><td class=\"num\">1.533</td>"
            "<td class=\"num\">1.2</td><td class=\"num\">12346</td><td class=\"num\">n/a</td>"
            "<td class=\"num\">n/a</td><td class=\"num\">n/a</td><td class=\"num\">n/a</td>");
  EXPECT_THAT(html, HasSubstr("<th>map error RMSE [m], every landmark</th>"));
  // Every key is still there, below: the nested ones flattened.
  EXPECT_THAT(html, HasSubstr("<td>graph.map_error_all.mapped_landmarks</td><td>75</td>"));
}

TEST(HtmlReport, LeavesOutColumnsNoEstimatorHas) {
  nlohmann::json j;
  j["runs"] = 2;
  j["pose_nees"] = {{"ekf", {{"overall_average", 3.72512}}},
                    {"graph", {{"overall_average", 3.69401}}}};
  HtmlReport report;
  report.comparison = *ComparisonRows(j.dump());
  const std::string html = report.ToHtml();
  EXPECT_EQ(Row(html, "EKF"), "<tr><th>EKF</th><td class=\"num\">3.725</td>");
  EXPECT_EQ(Row(html, "graph"), "<tr><th>graph</th><td class=\"num\">3.694</td>");
  EXPECT_THAT(html, Not(HasSubstr("ATE RMSE")));
}

TEST(FormatFigure, FourSignificantDigits) {
  EXPECT_EQ(FormatFigure(0.0510871), "0.05109");
  EXPECT_EQ(FormatFigure(1234.56), "1235");
  EXPECT_EQ(FormatFigure(98765.4), "98765");
  EXPECT_EQ(FormatFigure(std::nullopt), "n/a");
}

TEST(PlotRunFolder, NotAnOutputFolderIsAClearError) {
  auto r = PlotRunFolder(::testing::TempDir());
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("is not an output folder"));
}

}  // namespace
}  // namespace fullslam
