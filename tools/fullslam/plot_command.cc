// fullslam plot OUTDIR: SVG plots of an `ekf` output folder.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>

#include <CLI/CLI.hpp>

#include "fullslam/commands.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/report/svg_plot.h"

namespace fullslam::tools {
namespace {

struct MapEntry {
  Eigen::Vector2d position;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  bool confirmed = true;
};

// map.txt ("id x y cxx cxy cyy confirmed true_id") or truth_landmarks.txt ("id x y").
Result<std::vector<MapEntry>> ReadMap(const std::string& path, bool with_covariance) {
  std::ifstream in(path);
  if (!in) return Status::IoError("cannot open '" + path + "' for reading");
  std::vector<MapEntry> out;
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    int id = 0, confirmed = 1;
    MapEntry e;
    double cxx = 0, cxy = 0, cyy = 0;
    fields >> id >> e.position.x() >> e.position.y();
    if (with_covariance) fields >> cxx >> cxy >> cyy >> confirmed;
    if (!fields) {
      return Status::ParseError(
          path + ":" + std::to_string(n) + ": expected " +
          (with_covariance ? "'id x y cxx cxy cyy confirmed true_id'" : "'id x y'"));
    }
    e.covariance << cxx, cxy, cxy, cyy;
    e.confirmed = confirmed != 0;
    out.push_back(e);
  }
  return out;
}

bool Exists(const std::string& path) { return static_cast<bool>(std::ifstream(path)); }

int RunPlot(const std::string& dir) {
  auto fail = [](const std::string& m) {
    std::fprintf(stderr, "fullslam plot: error: %s\n", m.c_str());
    return 1;
  };
  auto estimate = ReadTumFile(dir + "/trajectory.tum");
  if (!estimate.ok()) return fail(estimate.status().message());
  SvgPlot::Options o;
  const std::string name = dir.substr(dir.find_last_of('/') + 1);
  o.title = "Trajectories and map: " + (name.empty() ? dir : name);
  o.x_label = "x [m]";
  o.y_label = "y [m]";
  o.equal_aspect = true;
  SvgPlot map_plot(o);
  auto xy = [](const std::vector<TimedPose>& p) {
    std::vector<Eigen::Vector2d> out;
    out.reserve(p.size());
    for (const auto& x : p) out.emplace_back(x.translation.head<2>());
    return out;
  };
  if (Exists(dir + "/truth.tum")) {
    auto truth = ReadTumFile(dir + "/truth.tum");
    if (!truth.ok()) return fail(truth.status().message());
    map_plot.AddLine("ground truth", xy(*truth), "#222222", 1.5, true);
  }
  map_plot.AddLine("EKF estimate", xy(*estimate), "#1f77b4", 1.8);
  if (Exists(dir + "/truth_landmarks.txt")) {
    auto truth_map = ReadMap(dir + "/truth_landmarks.txt", false);
    if (!truth_map.ok()) return fail(truth_map.status().message());
    std::vector<Eigen::Vector2d> p;
    for (const auto& e : *truth_map) p.push_back(e.position);
    map_plot.AddPoints("true landmarks", p, "#222222", 2.0);
  }
  auto map = ReadMap(dir + "/map.txt", true);
  if (!map.ok()) return fail(map.status().message());
  std::vector<Eigen::Vector2d> centres;
  std::vector<Eigen::Matrix2d> covariances;
  for (const auto& e : *map) {
    if (!e.confirmed) continue;
    centres.push_back(e.position);
    covariances.push_back(e.covariance);
  }
  map_plot.AddPoints("EKF landmarks", centres, "#d62728", 2.5);
  map_plot.AddEllipses("95% covariance ellipses", centres, covariances, "#d62728");
  if (Status s = map_plot.WriteFile(dir + "/trajectory.svg"); !s.ok()) return fail(s.message());
  std::printf("wrote %s/trajectory.svg\n", dir.c_str());
  // NEES over time with its two-sided 95% band (one run, 3 dof).
  std::ifstream series(dir + "/series.csv");
  std::vector<Eigen::Vector2d> nees;
  std::string line;
  std::getline(series, line);  // Header.
  while (std::getline(series, line)) {
    double t = 0, v = 0;
    if (std::sscanf(line.c_str(), "%lf,%lf", &t, &v) == 2) nees.emplace_back(t, v);
  }
  if (!nees.empty()) {
    SvgPlot::Options n;
    n.title = "Robot pose NEES (3 dof) with its 95% bounds";
    n.x_label = "time [s]";
    n.y_label = "NEES";
    SvgPlot nees_plot(n);
    const auto [low, high] = ChiSquareBounds(3, 1, 0.95);
    nees_plot.AddBand("95% chi-square bounds", low, high, "#2ca02c");
    nees_plot.AddLine("NEES", nees, "#1f77b4", 1.2);
    if (Status s = nees_plot.WriteFile(dir + "/nees.svg"); !s.ok()) return fail(s.message());
    std::printf("wrote %s/nees.svg\n", dir.c_str());
  }
  return 0;
}

}  // namespace

void AddPlotCommand(CLI::App* app, std::function<int()>* run) {
  auto dir = std::make_shared<std::string>();
  CLI::App* cmd = app->add_subcommand("plot", "SVG plots of an ekf output folder");
  cmd->add_option("dir", *dir, "Output folder of fullslam ekf")->required();
  cmd->callback([run, dir] { *run = [dir] { return RunPlot(*dir); }; });
}

}  // namespace fullslam::tools
