#include "fullslam/report/html_report.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <initializer_list>
#include <sstream>
#include <tuple>

#include <nlohmann/json.hpp>

#include "fullslam/eval/metrics.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/data_lines.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/report/occupancy_grid.h"
#include "fullslam/report/svg_plot.h"

namespace fullslam {
namespace {

using Json = nlohmann::json;

// One colour per estimator, the same in every plot.
constexpr const char* kGraphColor = "#ff7f0e";
constexpr const char* kEkfColor = "#1f77b4";
constexpr const char* kOdometryColor = "#9467bd";
constexpr const char* kTruthColor = "#222222";

bool Exists(const std::string& path) { return static_cast<bool>(std::ifstream(path)); }

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// RFC 4648 base64, for the data: URIs of embedded images.
std::string Base64(const std::string& bytes) {
  constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    const std::size_t n = std::min<std::size_t>(3, bytes.size() - i);
    std::uint32_t v = 0;
    for (std::size_t k = 0; k < 3; ++k) {
      v = (v << 8) | (k < n ? static_cast<unsigned char>(bytes[i + k]) : 0U);
    }
    for (std::size_t k = 0; k < 4; ++k) {
      out += k <= n ? kAlphabet[(v >> (18 - 6 * k)) & 0x3f] : '=';
    }
  }
  return out;
}

Result<Json> ParseJson(const std::string& text, const std::string& name) {
  try {
    return Json::parse(text);
  } catch (const Json::exception& e) {
    return Status::ParseError(name + ": " + e.what());
  }
}

Result<Json> ReadJson(const std::string& path) { return ParseJson(Slurp(path), path); }

// "a.b" rows of a JSON object's numbers, strings and booleans, nested
// objects flattened (arrays are left to the plots).
void Flatten(const Json& j,
             const std::string& prefix,
             std::vector<std::pair<std::string, std::string>>* rows) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string key = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object()) {
      Flatten(*it, key, rows);
    } else if (!it->is_array()) {
      rows->emplace_back(key, it->is_string() ? it->get<std::string>() : it->dump());
    }
  }
}

// The number at a path of keys, if there is one.
std::optional<double> Number(const Json& j, std::initializer_list<const char*> path) {
  const Json* at = &j;
  for (const char* key : path) {
    if (!at->is_object() || !at->contains(key)) return std::nullopt;
    at = &(*at)[key];
  }
  if (!at->is_number()) return std::nullopt;
  return at->get<double>();
}

// A row from an estimator's block: ate{rmse, median, max}, map_error,
// map_error_all, landmarks and nees_pose_mean where present.
ComparisonRow RowFrom(const std::string& name, const Json& block) {
  ComparisonRow r;
  r.estimator = name;
  r.ate_rmse = Number(block, {"ate", "rmse"});
  r.ate_median = Number(block, {"ate", "median"});
  r.ate_max = Number(block, {"ate", "max"});
  r.map_error = Number(block, {"map_error", "rmse"});
  r.map_error_all = Number(block, {"map_error_all", "rmse"});
  r.landmarks = Number(block, {"landmarks"});
  r.nees = Number(block, {"nees_pose_mean"});
  return r;
}

Json MaybeJson(const std::optional<double>& v) { return v ? Json(*v) : Json(); }

}  // namespace

Result<RunFolderKind> DetectRunFolder(const std::string& dir) {
  if (Exists(dir + "/graph_trajectory.tum")) return RunFolderKind::kRun;
  if (Exists(dir + "/consistency.json")) return RunFolderKind::kConsistency;
  if (Exists(dir + "/trajectory.tum")) return RunFolderKind::kEkf;
  return Status::InvalidArgument("'" + dir +
                                 "' is not an output folder of fullslam ekf, run or consistency "
                                 "(no trajectory.tum, graph_trajectory.tum or consistency.json)");
}

std::string ComparisonRow::ToJson() const {
  const Json j = {{"estimator", estimator},
                  {"ate_rmse", MaybeJson(ate_rmse)},
                  {"ate_median", MaybeJson(ate_median)},
                  {"ate_max", MaybeJson(ate_max)},
                  {"map_error", MaybeJson(map_error)},
                  {"map_error_all", MaybeJson(map_error_all)},
                  {"landmarks", MaybeJson(landmarks)},
                  {"nees", MaybeJson(nees)}};
  return j.dump(2);
}

Result<std::vector<ComparisonRow>> ComparisonRows(const std::string& summary_json) {
  auto parsed = ParseJson(summary_json, "summary");
  if (!parsed.ok()) return parsed.status();
  const Json& j = *parsed;
  if (!j.is_object()) return Status::ParseError("summary: expected a JSON object");
  std::vector<ComparisonRow> rows;
  if (j.contains("pose_nees")) {  // consistency.json
    for (const auto& [key, name] : {std::pair{"ekf", "EKF"}, {"graph", "graph"}}) {
      ComparisonRow r;
      r.estimator = name;
      r.nees = Number(j, {"pose_nees", key, "overall_average"});
      rows.push_back(r);
    }
  } else if (j.contains("graph")) {  // run
    rows.push_back(RowFrom("graph", j["graph"]));
    if (j.contains("ekf")) rows.push_back(RowFrom("EKF", j["ekf"]));
    if (j.contains("odometry")) rows.push_back(RowFrom("odometry (dead reckoning)", j["odometry"]));
  } else {  // ekf: the EKF's figures at the top level.
    rows.push_back(RowFrom("EKF", j));
  }
  return rows;
}

std::string FormatFigure(const std::optional<double>& value) {
  if (!value) return "n/a";
  char text[32];
  if (std::abs(*value) >= 1e4 && std::abs(*value) < 1e15) {
    std::snprintf(text, sizeof text, "%.0f", *value);
  } else {
    std::snprintf(text, sizeof text, "%.4g", *value);
  }
  return text;
}

namespace {

// The comparison table, leaving out the columns no row has a figure for.
std::string ComparisonTable(const std::vector<ComparisonRow>& rows) {
  using Field = std::optional<double> ComparisonRow::*;
  const std::vector<std::pair<const char*, Field>> columns = {
      {"ATE RMSE [m]", &ComparisonRow::ate_rmse},
      {"ATE median [m]", &ComparisonRow::ate_median},
      {"ATE max [m]", &ComparisonRow::ate_max},
      {"map error RMSE [m], per identity", &ComparisonRow::map_error},
      {"map error RMSE [m], every landmark", &ComparisonRow::map_error_all},
      {"landmarks", &ComparisonRow::landmarks},
      {"pose NEES (mean, 3 dof)", &ComparisonRow::nees}};
  std::vector<std::pair<const char*, Field>> shown;
  for (const auto& column : columns) {
    for (const auto& r : rows) {
      if (r.*column.second) {
        shown.push_back(column);
        break;
      }
    }
  }
  std::ostringstream html;
  html << "<table id=\"comparison\">\n<tr><th>estimator</th>";
  for (const auto& [heading, field] : shown) html << "<th>" << XmlEscape(heading) << "</th>";
  html << "</tr>\n";
  for (const auto& r : rows) {
    html << "<tr><th>" << XmlEscape(r.estimator) << "</th>";
    for (const auto& [heading, field] : shown) {
      html << "<td class=\"num\">" << FormatFigure(r.*field) << "</td>";
    }
    html << "</tr>\n";
  }
  html << "</table>\n";
  return html.str();
}

void KeyValueTable(const char* id,
                   const char* key_heading,
                   const std::vector<std::pair<std::string, std::string>>& rows,
                   std::ostream& html) {
  html << "<table id=\"" << id << "\"><tr><th>" << key_heading << "</th><th>value</th></tr>\n";
  for (const auto& [key, value] : rows) {
    html << "<tr><td>" << XmlEscape(key) << "</td><td>" << XmlEscape(value) << "</td></tr>\n";
  }
  html << "</table>\n";
}

}  // namespace

std::string HtmlReport::ToHtml() const {
  std::vector<std::pair<std::string, std::string>> keys;
  if (auto j = ParseJson(summary_json, "summary"); j.ok() && j->is_object()) {
    j->erase("config");
    Flatten(*j, "", &keys);
  }
  std::ostringstream html;
  html << "<!DOCTYPE html>\n<!-- Generated by fullslam plot; do not edit. -->\n"
       << "<html lang=\"en\"><head><meta charset=\"utf-8\"><title>fullslam report</title>\n"
       << "<style>body{font-family:sans-serif;margin:2em;max-width:1200px}"
       << "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:4px 10px;"
       << "text-align:left}th{background:#eee}td.num{text-align:right;"
       << "font-variant-numeric:tabular-nums}h1{font-size:1.5em}"
       << "figure{margin:0}figure svg{max-width:100%;height:auto}"
       << "figure img{max-width:100%;height:auto;image-rendering:pixelated;"
       << "border:1px solid #bbb}figcaption{color:#444;max-width:60em}"
       << "p.note{color:#444;max-width:60em}details{margin-top:2em}</style></head><body>\n"
       << "<h1>fullslam report: " << XmlEscape(title) << "</h1>\n";
  if (!comparison.empty()) html << "<h2>Comparison</h2>\n" << ComparisonTable(comparison);
  if (!note.empty()) html << "<p class=\"note\">" << XmlEscape(note) << "</p>\n";
  for (const auto& f : figures) {
    const std::size_t start = f.svg.find("<svg");
    html << "<h2>" << XmlEscape(f.heading) << "</h2>\n<figure>"
         << (start == std::string::npos ? f.svg : f.svg.substr(start)) << "</figure>\n";
  }
  for (const auto& image : images) {
    html << "<h2>" << XmlEscape(image.heading) << "</h2>\n<figure><img alt=\""
         << XmlEscape(image.heading) << "\" src=\"data:image/png;base64," << Base64(image.png)
         << "\">";
    if (!image.caption.empty()) {
      html << "<figcaption>" << XmlEscape(image.caption) << "</figcaption>";
    }
    html << "</figure>\n";
  }
  if (!configuration.empty()) {
    html << "<h2>Configuration</h2>\n";
    KeyValueTable("configuration", "setting", configuration, html);
  }
  html << "<details><summary>Every figure of the summary (" << keys.size() << " keys)</summary>\n";
  KeyValueTable("summary", "metric", keys, html);
  html << "</details>\n</body></html>\n";
  return html.str();
}

namespace {

struct MapEntry {
  Eigen::Vector2d position;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  bool confirmed = true;
  bool has_covariance = false;
};

// ekf map.txt ("id x y cxx cxy cyy confirmed true_id"), graph_map.txt ("id
// x y [cxx cxy cyy]") or truth_landmarks.txt ("id x y").
Result<std::vector<MapEntry>> ReadMap(const std::string& path, bool ekf_map) {
  std::vector<MapEntry> out;
  const Status read = ForEachDataLine(path, [&](std::size_t n, const std::string& line) {
    std::istringstream fields(line);
    int id = 0, confirmed = 1;
    MapEntry e;
    double cxx = 0, cxy = 0, cyy = 0;
    fields >> id >> e.position.x() >> e.position.y();
    if (ekf_map) fields >> cxx >> cxy >> cyy >> confirmed;
    if (!fields) {
      return Status::ParseError(path + ":" + std::to_string(n) + ": expected " +
                                (ekf_map ? "'id x y cxx cxy cyy confirmed true_id'" : "'id x y'"));
    }
    e.has_covariance = ekf_map || static_cast<bool>(fields >> cxx >> cxy >> cyy);
    e.covariance << cxx, cxy, cxy, cyy;
    e.confirmed = confirmed != 0;
    out.push_back(e);
    return Status::Ok();
  });
  if (!read.ok()) return read;
  return out;
}

// A map's confirmed landmarks, and the 95% ellipses of those with covariances.
Status AddMap(const std::string& path,
              const std::string& name,
              const std::string& color,
              bool ekf_map,
              bool ellipses,
              double radius,
              SvgPlot* plot) {
  auto map = ReadMap(path, ekf_map);
  if (!map.ok()) return map.status();
  std::vector<Eigen::Vector2d> centres, with_covariance;
  std::vector<Eigen::Matrix2d> covariances;
  for (const auto& e : *map) {
    if (!e.confirmed) continue;
    centres.push_back(e.position);
    if (e.has_covariance) {
      with_covariance.push_back(e.position);
      covariances.push_back(e.covariance);
    }
  }
  plot->AddPoints(name, centres, color, radius);
  if (ellipses && !with_covariance.empty()) {
    plot->AddEllipses("95% ellipses (" + name + ")", with_covariance, covariances, color);
  }
  return Status::Ok();
}

// Rows of numbers from a CSV file with a header line (none: no rows).
std::vector<std::vector<double>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::vector<double>> rows;
  std::string line;
  std::getline(in, line);  // Header.
  while (std::getline(in, line)) {
    std::vector<double> row;
    std::istringstream fields(line);
    std::string field;
    while (std::getline(fields, field, ',')) row.push_back(std::strtod(field.c_str(), nullptr));
    rows.push_back(std::move(row));
  }
  return rows;
}

std::vector<Eigen::Vector2d> Xy(const std::vector<TimedPose>& p) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(p.size());
  for (const auto& x : p) out.emplace_back(x.translation.head<2>());
  return out;
}

std::vector<TimedPosition> Positions(const std::vector<TimedPose>& poses) {
  std::vector<TimedPosition> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back({p.time_s, p.translation});
  return out;
}

// An estimator's trajectory file, its name and colour.
struct Estimate {
  const char* file;
  const char* label;
  const char* color;
  bool graph = false;
  bool odometry = false;
};

std::vector<Estimate> Estimates(RunFolderKind kind) {
  if (kind == RunFolderKind::kRun) {
    return {{"graph_trajectory.tum", "graph (full SLAM)", kGraphColor, true},
            {"ekf_trajectory.tum", "EKF", kEkfColor},
            {"odometry.tum", "odometry only", kOdometryColor, false, true}};
  }
  return {{"trajectory.tum", "EKF estimate", kEkfColor}};
}

// |estimated − true position| against time, after each trajectory's SE2
// alignment (as ATE), one line per estimator; none without truth.
Result<std::optional<SvgPlot>> PositionErrorPlot(const std::string& dir,
                                                 RunFolderKind kind,
                                                 const std::string& reference) {
  if (!Exists(dir + "/truth.tum")) return std::optional<SvgPlot>();
  auto truth = ReadTumFile(dir + "/truth.tum");
  if (!truth.ok()) return truth.status();
  if (truth->empty()) return std::optional<SvgPlot>();
  const double t0 = truth->front().time_s;
  SvgPlot::Options o;
  o.title = "Position error after SE2 alignment, against " +
            std::string(reference == "position" ? "GPS" : "the ground truth");
  o.x_label = "time since start [s]";
  o.y_label = "position error [m]";
  o.legend_outside = true;
  o.height = 420;
  std::vector<std::pair<Estimate, std::vector<Eigen::Vector2d>>> lines;
  double largest = 0.0;  // Of the estimators other than dead reckoning.
  for (const auto& e : Estimates(kind)) {
    auto estimate = ReadTumFile(dir + "/" + e.file);
    if (!estimate.ok()) return estimate.status();
    auto errors = PositionErrorOverTime(Positions(*estimate),
                                        Positions(*truth),
                                        AlignMode::kSe2,
                                        PairingOptions());  // The pairing of every ATE.
    if (!errors.ok()) continue;  // No estimate close in time to the truth.
    std::vector<Eigen::Vector2d> points;
    points.reserve(errors->size());
    for (const auto& x : *errors) {
      points.emplace_back(x.time_s - t0, x.error);
      if (!e.odometry) largest = std::max(largest, x.error);
    }
    lines.emplace_back(e, std::move(points));
  }
  // Dead reckoning drifts far beyond the estimators; the plot is scaled to
  // them and it leaves the top (its ATE is in the table).
  double odometry_max = 0.0;
  for (const auto& [e, points] : lines) {
    if (!e.odometry) continue;
    for (const auto& p : points) odometry_max = std::max(odometry_max, p.y());
  }
  if (largest > 0 && odometry_max > 3 * largest) {
    o.y_max = 1.5 * largest;
    o.title += " (odometry only leaves the top)";
  }
  SvgPlot plot(o);
  for (const auto& [e, points] : lines) {
    plot.AddLine(e.label, points, e.color, kind == RunFolderKind::kRun ? 1.3 : 1.5);
  }
  return std::optional<SvgPlot>(std::move(plot));
}

// Trajectories and map, the legend beside the data. The graph goes under
// everything, wide and half transparent, so that the EKF and the truth
// (dashed, on top) stay visible where they coincide with it.
Result<SvgPlot> MapPlot(const std::string& dir,
                        const std::string& name,
                        RunFolderKind kind,
                        const std::string& reference) {
  SvgPlot::Options o;
  o.title = "Trajectories and map: " + name;
  o.x_label = "x [m]";
  o.y_label = "y [m]";
  o.equal_aspect = true;
  o.legend_outside = true;
  SvgPlot plot(o);
  const bool run = kind == RunFolderKind::kRun;
  std::vector<Estimate> estimates = Estimates(kind);
  if (run) std::swap(estimates[1], estimates[2]);  // Graph, odometry, EKF.
  for (const auto& e : estimates) {
    auto t = ReadTumFile(dir + "/" + e.file);
    if (!t.ok()) return t.status();
    const double width = e.graph ? 3.5 : run ? 1.2 : 1.8;
    plot.AddLine(e.label, Xy(*t), e.color, width, false, e.graph ? 0.45 : 1.0);
  }
  if (Exists(dir + "/truth.tum")) {
    auto truth = ReadTumFile(dir + "/truth.tum");
    if (!truth.ok()) return truth.status();
    if (reference == "position") {
      plot.AddPoints("GPS", Xy(*truth), kTruthColor, 1.2);
    } else {
      plot.AddLine("ground truth", Xy(*truth), kTruthColor, 1.2, true);
    }
  }
  // Landmarks: the graph's under the EKF's under the truth, so all show.
  if (run) {
    if (Status s =
            AddMap(dir + "/graph_map.txt", "graph landmarks", kGraphColor, false, true, 3.5, &plot);
        !s.ok()) {
      return s;
    }
    if (Status s = AddMap(dir + "/ekf_map.txt", "EKF landmarks", kEkfColor, true, true, 2.2, &plot);
        !s.ok()) {
      return s;
    }
  } else if (Status s =
                 AddMap(dir + "/map.txt", "EKF landmarks", "#d62728", true, true, 2.5, &plot);
             !s.ok()) {
    return s;
  }
  if (Exists(dir + "/truth_landmarks.txt")) {
    if (Status s = AddMap(
            dir + "/truth_landmarks.txt", "true landmarks", kTruthColor, false, false, 1.6, &plot);
        !s.ok()) {
      return s;
    }
  }
  return plot;
}

// One run's EKF pose NEES over time with its 95% band; none without series.csv rows.
std::optional<SvgPlot> RunNeesPlot(const std::string& dir) {
  std::vector<Eigen::Vector2d> nees;
  for (const auto& r : ReadCsv(dir + "/series.csv")) {
    if (r.size() >= 2) nees.emplace_back(r[0], r[1]);
  }
  if (nees.empty()) return std::nullopt;
  SvgPlot::Options n;
  n.title = "EKF robot pose NEES (3 dof) with its 95% bounds";
  n.x_label = "time [s]";
  n.y_label = "NEES";
  SvgPlot plot(n);
  const auto [low, high] = ChiSquareBounds(3, 1, 0.95);
  plot.AddBand("95% chi-square bounds", low, high, "#2ca02c");
  plot.AddLine("NEES", nees, kEkfColor, 1.2);
  return plot;
}

// Per-solve time against the graph's size.
SvgPlot SolveTimePlot(const std::string& dir) {
  std::vector<Eigen::Vector2d> total, ceres;
  for (const auto& r : ReadCsv(dir + "/solves.csv")) {
    if (r.size() < 8) continue;
    total.emplace_back(r[2], r[7]);
    ceres.emplace_back(r[2], r[6]);
  }
  SvgPlot::Options t;
  t.title = "Time per periodic solve against the number of poses";
  t.x_label = "poses in the graph";
  t.y_label = "time per solve [s]";
  SvgPlot plot(t);
  plot.AddLine("whole solve", total, kGraphColor, 1.5);
  plot.AddPoints("of which in ceres::Solve", ceres, kEkfColor, 2.0);
  return plot;
}

// The campaign's average pose NEES of both estimators with the band.
SvgPlot CampaignNeesPlot(const std::string& dir, int runs) {
  std::vector<Eigen::Vector2d> ekf, graph;
  double low = 0, high = 0;
  for (const auto& r : ReadCsv(dir + "/nees.csv")) {
    if (r.size() < 5) continue;
    ekf.emplace_back(r[0], r[1]);
    graph.emplace_back(r[0], r[2]);
    low = r[3];
    high = r[4];
  }
  SvgPlot::Options n;
  n.title = "Average pose NEES over " + std::to_string(runs) + " runs (3 dof) with its 95% bounds";
  n.x_label = "time [s]";
  n.y_label = "average NEES";
  SvgPlot plot(n);
  plot.AddBand("95% chi-square bounds", low, high, "#2ca02c");
  plot.AddLine("EKF", ekf, kEkfColor, 1.5);
  plot.AddLine("graph (marginal covariance)", graph, "#d62728", 1.5);
  return plot;
}

// What the table's figures are, under it.
std::string Note(const Json& j, RunFolderKind kind) {
  char text[600];
  if (kind == RunFolderKind::kConsistency) {
    std::snprintf(text,
                  sizeof text,
                  "Pose NEES: the average over %d runs and every sample step (3 when "
                  "consistent; 95%% bounds of one step's average [%s, %s]). Landmark NEES (2 dof, "
                  "%s landmarks): EKF %s, graph %s, bounds [%s, %s].",
                  j.value("runs", 0),
                  FormatFigure(Number(j, {"pose_nees", "ekf", "lower"})).c_str(),
                  FormatFigure(Number(j, {"pose_nees", "ekf", "upper"})).c_str(),
                  FormatFigure(Number(j, {"landmark_nees", "count"})).c_str(),
                  FormatFigure(Number(j, {"landmark_nees", "ekf"})).c_str(),
                  FormatFigure(Number(j, {"landmark_nees", "graph"})).c_str(),
                  FormatFigure(Number(j, {"landmark_nees", "lower"})).c_str(),
                  FormatFigure(Number(j, {"landmark_nees", "upper"})).c_str());
    return text;
  }
  const std::string reference = j.value("ate_reference", "");
  std::snprintf(text,
                sizeof text,
                "ATE against %s after SE2 alignment%s. Map error per identity: one landmark per "
                "true landmark; every landmark: each mapped landmark against its nearest true "
                "one, copies counted (after the %s alignment). Pose NEES: the EKF's mean robot "
                "pose NEES at the truth times (3 when consistent).",
                reference.empty() ? "nothing" : reference.c_str(),
                kind == RunFolderKind::kRun ? ", all three at the graph's pose times" : "",
                j.value("map_alignment", "trajectory").c_str());
  return text;
}

// The settings: the "config" object, or (ekf, consistency) the keys that are settings.
std::vector<std::pair<std::string, std::string>> Configuration(const Json& j) {
  Json config = j.contains("config") ? j["config"] : Json::object();
  if (!j.contains("config")) {
    for (const char* key :
         {"log", "association", "fej", "world", "runs", "seed", "steps", "solve_every"}) {
      if (j.contains(key)) config[key] = j[key];
    }
  }
  std::vector<std::pair<std::string, std::string>> rows;
  Flatten(config, "", &rows);
  return rows;
}

Status WriteSvg(const SvgPlot& plot,
                const std::string& dir,
                const std::string& file,
                const std::string& heading,
                HtmlReport* report,
                PlotOutputs* outputs) {
  if (Status s = plot.WriteFile(dir + "/" + file); !s.ok()) return s;
  outputs->written.push_back(dir + "/" + file);
  report->figures.push_back({heading, plot.ToSvg()});
  return Status::Ok();
}

// The plots of a run or ekf folder, into `report` and onto disk.
Status PlotEstimates(const std::string& dir,
                     RunFolderKind kind,
                     const std::string& reference,
                     HtmlReport* report,
                     PlotOutputs* outputs) {
  auto error_plot = PositionErrorPlot(dir, kind, reference);
  if (!error_plot.ok()) return error_plot.status();
  const std::string name = dir.substr(dir.find_last_of('/') + 1);
  auto map_plot = MapPlot(dir, name.empty() ? dir : name, kind, reference);
  if (!map_plot.ok()) return map_plot.status();
  if (Status s =
          WriteSvg(*map_plot, dir, "trajectory.svg", "Trajectories and map", report, outputs);
      !s.ok()) {
    return s;
  }
  if (*error_plot) {
    if (Status s = WriteSvg(
            **error_plot, dir, "position_error.svg", "Position error over time", report, outputs);
        !s.ok()) {
      return s;
    }
    // Read first, after the table.
    std::rotate(report->figures.begin(), report->figures.end() - 1, report->figures.end());
  }
  if (auto nees = RunNeesPlot(dir)) {
    if (Status s = WriteSvg(*nees, dir, "nees.svg", "Consistency", report, outputs); !s.ok()) {
      return s;
    }
  }
  if (kind == RunFolderKind::kRun) {
    return WriteSvg(SolveTimePlot(dir), dir, "solve_time.svg", "Back-end solves", report, outputs);
  }
  return Status::Ok();
}

// A grid of the laser log's scans at one trajectory's poses, ready to write.
struct FolderMap {
  std::string prefix;  // DIR/map or DIR/map_truth.
  OccupancyGrid grid;
  std::vector<Pose2> trajectory;
  std::string note;
};

std::vector<Pose2> Poses2d(const std::vector<TimedPose>& poses) {
  std::vector<Pose2> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back(PlanarPose(p));
  return out;
}

Result<FolderMap> BuildFolderMap(const SensorLog& log,
                                 const std::vector<TimedPose>& trajectory,
                                 const std::string& dir,
                                 const std::string& file,
                                 const std::string& prefix,
                                 const PlotOptions& options) {
  auto placed = PlaceLaserScans(log, trajectory, options.pairing);
  if (!placed.ok()) {
    return Status(placed.status().code(), dir + "/" + file + ": " + placed.status().message());
  }
  if (placed->scans.empty()) {
    return Status::InvalidArgument(
        "no LASER scan of '" + options.laser_log + "' (" + std::to_string(placed->laser_scans) +
        " scans) lies within " + FormatDouble(options.pairing.max_dt_s) + " s of a pose of " + dir +
        "/" + file + " or between two poses at most " + FormatDouble(options.pairing.max_gap_s) +
        " s apart: is it the log of this run?");
  }
  const auto start = std::chrono::steady_clock::now();
  auto grid = BuildOccupancyGrid(placed->scans, options.grid);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!grid.ok()) return grid.status();
  FolderMap map;
  map.prefix = dir + "/" + prefix;
  map.trajectory = Poses2d(trajectory);
  char note[400];
  std::snprintf(note,
                sizeof note,
                "%s.png: %d x %d cells of %s m from %zu of %zu LASER scans at the poses of %s "
                "(%zu occupied, %zu free), built in %.3f s",
                prefix.c_str(),
                grid->width,
                grid->height,
                FormatDouble(grid->resolution_m).c_str(),
                placed->scans.size(),
                placed->laser_scans,
                file.c_str(),
                grid->Count(CellState::kOccupied),
                grid->Count(CellState::kFree),
                seconds);
  map.note = note;
  map.grid = *std::move(grid);
  return map;
}

// A position reference (GPS) has no headings: summary.json's ate_reference
// says so, or (no summary) every rotation is exactly the identity.
bool PositionsOnly(const std::string& reference, const std::vector<TimedPose>& poses) {
  if (!reference.empty()) return reference == "position";
  return std::all_of(poses.begin(), poses.end(), [](const TimedPose& p) {
    return p.rotation.coeffs() == Eigen::Quaterniond::Identity().coeffs();
  });
}

// With options.laser_log: the estimate's map and the truth's, built before
// anything is written, then written.
Status WriteFolderMaps(const std::string& dir,
                       RunFolderKind kind,
                       const std::string& reference,
                       const PlotOptions& options,
                       PlotOutputs* outputs) {
  if (kind == RunFolderKind::kConsistency) {
    return Status::InvalidArgument("--laser-log: " + dir +
                                   " is a consistency folder; it has no trajectory to map");
  }
  auto log = ReadSensorLogFile(options.laser_log);
  if (!log.ok()) return log.status();
  if (log->NumLaserScans() == 0) {
    return Status::InvalidArgument("'" + options.laser_log +
                                   "' has no LASER records: no occupancy grid (a log from "
                                   "`fullslam extract` keeps none; give the log it read)");
  }
  const std::string file = kind == RunFolderKind::kRun ? "graph_trajectory.tum" : "trajectory.tum";
  auto estimate = ReadTumFile(dir + "/" + file);
  if (!estimate.ok()) return estimate.status();
  std::vector<FolderMap> maps;
  auto map = BuildFolderMap(*log, *estimate, dir, file, "map", options);
  if (!map.ok()) return map.status();
  maps.push_back(*std::move(map));
  if (Exists(dir + "/truth.tum")) {
    auto truth = ReadTumFile(dir + "/truth.tum");
    if (!truth.ok()) return truth.status();
    if (PositionsOnly(reference, *truth)) {
      outputs->notes.emplace_back("truth.tum has positions only (no headings): no map_truth.png");
    } else if (auto t = BuildFolderMap(*log, *truth, dir, "truth.tum", "map_truth", options);
               t.ok()) {
      maps.push_back(*std::move(t));
    } else {
      return t.status();
    }
  }
  for (const FolderMap& m : maps) {
    if (Status s = WriteOccupancyMaps(m.grid, m.trajectory, m.prefix); !s.ok()) return s;
    for (const char* ext : {".pgm", ".yaml", ".png"}) outputs->written.push_back(m.prefix + ext);
    outputs->notes.push_back(m.note);
  }
  return Status::Ok();
}

// The folder's map previews, whoever wrote them, into the report.
void AddMapImages(const std::string& dir, RunFolderKind kind, HtmlReport* report) {
  const std::string estimate = kind == RunFolderKind::kRun ? "graph" : "EKF";
  const std::pair<const char*, std::string> previews[] = {
      {"map", "Occupancy grid at the " + estimate + "'s poses"},
      {"map_truth", "Occupancy grid at the true poses"}};
  for (const auto& [name, heading] : previews) {
    const std::string path = dir + "/" + name + ".png";
    if (!Exists(path)) continue;
    report->images.push_back({heading,
                              Slurp(path),
                              std::string(name) +
                                  ".png: free white, occupied black, unknown grey, the trajectory "
                                  "in red; " +
                                  name + ".pgm and " + name +
                                  ".yaml beside it are the same grid for ROS map_server."});
  }
}

}  // namespace

Result<PlotOutputs> PlotRunFolder(const std::string& dir, const PlotOptions& options) {
  auto kind = DetectRunFolder(dir);
  if (!kind.ok()) return kind.status();
  const std::string summary_path =
      dir + (*kind == RunFolderKind::kConsistency ? "/consistency.json" : "/summary.json");
  Json summary = Json::object();
  const bool has_summary = Exists(summary_path);
  if (has_summary) {
    auto j = ReadJson(summary_path);
    if (!j.ok()) return j.status();
    if (!j->is_object()) return Status::ParseError(summary_path + ": expected a JSON object");
    summary = *j;
  } else if (*kind == RunFolderKind::kConsistency) {
    return Status::IoError("cannot open '" + summary_path + "' for reading");
  }
  PlotOutputs outputs;
  if (!options.laser_log.empty()) {
    if (Status s =
            WriteFolderMaps(dir, *kind, summary.value("ate_reference", ""), options, &outputs);
        !s.ok()) {
      return s;
    }
  }
  HtmlReport report;
  report.title = summary.contains("log") && summary["log"].is_string()
                     ? summary["log"].get<std::string>()
                     : dir;
  if (*kind == RunFolderKind::kConsistency) {
    const SvgPlot plot = CampaignNeesPlot(dir, summary.value("runs", 0));
    if (Status s = WriteSvg(plot, dir, "nees.svg", "Consistency", &report, &outputs); !s.ok()) {
      return s;
    }
  } else if (Status s =
                 PlotEstimates(dir, *kind, summary.value("ate_reference", ""), &report, &outputs);
             !s.ok()) {
    return s;
  }
  AddMapImages(dir, *kind, &report);
  if (!has_summary) {
    outputs.notes.push_back("no summary.json in " + dir + ": no report written");
    return outputs;
  }
  report.summary_json = summary.dump();
  auto rows = ComparisonRows(report.summary_json);
  if (!rows.ok()) return rows.status();
  report.comparison = *rows;
  report.note = Note(summary, *kind);
  report.configuration = Configuration(summary);
  AtomicFile file;
  if (Status s = file.Open(dir + "/report.html"); !s.ok()) return s;
  file.stream() << report.ToHtml();
  if (Status s = file.Commit(); !s.ok()) return s;
  outputs.written.push_back(dir + "/report.html");
  return outputs;
}

}  // namespace fullslam
