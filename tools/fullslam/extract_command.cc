// fullslam extract LOG --method spike|trees|lines -o OBS.log: landmark
// extraction from the raw LASER scans of a sensor log. The output is the
// same log with each LASER record replaced by the SCAN of its extracted
// landmarks (each with its own covariance), ready for `fullslam ekf` and
// `fullslam run`.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "fullslam/commands.h"
#include "fullslam/frontend/extraction.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam::tools {
namespace {

struct ExtractArgs {
  std::string log;
  std::string output;
  std::string method = "trees";
  double label_gate = 1.0;
  double cluster_jump = -1;  // < 0: the method's default.
  ExtractorOptions options;
};

int Fail(const std::string& message) {
  std::fprintf(stderr, "fullslam extract: error: %s\n", message.c_str());
  return 1;
}

int RunExtract(ExtractArgs args) {
  auto method = ExtractionMethodFromString(args.method);
  if (!method.ok()) return Fail(method.status().message());
  args.options.method = *method;
  if (args.cluster_jump >= 0) {
    args.options.spike.cluster_jump = args.cluster_jump;
    args.options.trees.cluster_jump = args.cluster_jump;
  }
  auto log = ReadSensorLogFile(args.log);
  if (!log.ok()) return Fail(log.status().message());
  if (log->NumLaserScans() == 0) {
    return Fail(args.log + ": no LASER records to extract landmarks from");
  }
  // Labels for evaluation need the true landmarks and the true pose at each scan.
  const bool label = args.label_gate > 0 && !log->landmarks.empty();
  std::optional<TruthRecord> truth;
  std::size_t scans = 0, landmarks = 0, labelled = 0, unlabelled_scans = 0;
  double extract_s = 0.0;
  double first_time = 0.0, last_time = 0.0;
  std::vector<int> per_scan;
  for (LogRecord& record : log->records) {
    if (const auto* t = std::get_if<TruthRecord>(&record)) truth = *t;
    const auto* laser = std::get_if<LaserScanRecord>(&record);
    if (!laser) continue;
    const auto start = std::chrono::steady_clock::now();
    ScanRecord scan = ExtractObservations(*laser, args.options);
    extract_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (scans == 0) first_time = laser->time_s;
    last_time = laser->time_s;
    ++scans;
    landmarks += scan.observations.size();
    per_scan.push_back(static_cast<int>(scan.observations.size()));
    if (label) {
      if (truth && truth->time_s == laser->time_s) {
        LabelWithTruth(truth->pose, log->landmarks, args.label_gate, &scan);
        for (const auto& o : scan.observations) labelled += o.true_id >= 0 ? 1 : 0;
      } else {
        ++unlabelled_scans;
      }
    }
    record = std::move(scan);
  }
  if (Status s = WriteSensorLogFile(*log, args.output); !s.ok()) return Fail(s.message());
  std::sort(per_scan.begin(), per_scan.end());
  const double period = scans > 1 ? (last_time - first_time) / static_cast<double>(scans - 1) : 0;
  const double per_scan_s = extract_s / static_cast<double>(scans);
  std::printf(
      "extract (%s): %zu scans, %zu landmarks (%.2f per scan, median %d, max %d); "
      "%.3f ms per scan",
      args.method.c_str(),
      scans,
      landmarks,
      static_cast<double>(landmarks) / static_cast<double>(scans),
      per_scan[per_scan.size() / 2],
      per_scan.back(),
      1e3 * per_scan_s);
  if (period > 0) std::printf(" (scan period %.3f s: %.0fx faster)", period, period / per_scan_s);
  if (label) {
    std::printf("; %zu of %zu within %.2f m of a true landmark (precision %.3f)",
                labelled,
                landmarks,
                args.label_gate,
                landmarks ? static_cast<double>(labelled) / static_cast<double>(landmarks) : 0.0);
    if (unlabelled_scans > 0) std::printf(", %zu scans without a true pose", unlabelled_scans);
  }
  std::printf(" -> %s\n", args.output.c_str());
  return 0;
}

}  // namespace

void AddExtractCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<ExtractArgs>();
  ExtractorOptions& o = args->options;
  CLI::App* cmd =
      app->add_subcommand("extract", "Extract landmarks from the raw laser scans of a sensor log");
  cmd->add_option("log", args->log, "Sensor log with LASER records")->required();
  cmd->add_option("-o,--output", args->output, "Output sensor log (written atomically)")
      ->required();
  cmd->add_option("--method", args->method, "spike, trees (default) or lines (corners)");
  cmd->add_option("--label-gate",
                  args->label_gate,
                  "Where the log has true landmarks and poses: label each extraction with the "
                  "true landmark within this distance [m] (for evaluation and known "
                  "association; 0: no labels)");
  cmd->add_option("--cluster-jump",
                  args->cluster_jump,
                  "spike/trees: a range jump between neighbouring beams that splits clusters [m]");
  cmd->add_option("--min-jump", o.spike.min_jump, "spike: how far a spike stands out [m]");
  cmd->add_option("--max-width", o.spike.max_width, "spike: widest spike [m]");
  cmd->add_option("--min-points", o.trees.min_points, "trees: beams on a trunk");
  cmd->add_option("--min-diameter", o.trees.min_diameter, "trees: [m]");
  cmd->add_option("--max-diameter", o.trees.max_diameter, "trees: [m]");
  cmd->add_option(
      "--inlier-threshold", o.lines.inlier_threshold, "lines: point-to-line distance [m]");
  cmd->add_option("--min-line-points", o.lines.min_points, "lines: points on a segment");
  cmd->add_option("--min-length", o.lines.min_length, "lines: shortest segment [m]");
  cmd->add_option("--max-gap", o.lines.max_gap, "lines: gap that splits a segment [m]");
  cmd->add_option(
      "--min-corner-angle", o.lines.min_corner_angle, "lines: angle between walls [rad]");
  cmd->add_option("--corner-gap", o.lines.corner_gap, "lines: corner to segment end [m]");
  cmd->callback([run, args] { *run = [args] { return RunExtract(*args); }; });
}

}  // namespace fullslam::tools
