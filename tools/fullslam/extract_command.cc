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
#include <utility>

#include <CLI/CLI.hpp>

#include "fullslam/cli.h"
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
  bool quiet = false;
  ExtractorOptions options;
};

// What the extraction found, for the result line.
struct ExtractTotals {
  std::size_t scans = 0, landmarks = 0, labelled = 0, unlabelled_scans = 0;
  double extract_s = 0.0, first_time = 0.0, last_time = 0.0;
  std::vector<int> per_scan;  // Landmarks per scan, sorted at the end.
};

// Replaces each LASER record of `log` by the SCAN of its landmarks,
// labelled with the true landmarks when `label`.
ExtractTotals ExtractAll(const ExtractArgs& args, bool label, SensorLog* log) {
  ExtractTotals t;
  std::optional<TruthRecord> truth;
  for (LogRecord& record : log->records) {
    if (const auto* r = std::get_if<TruthRecord>(&record)) truth = *r;
    const auto* laser = std::get_if<LaserScanRecord>(&record);
    if (!laser) continue;
    const auto start = std::chrono::steady_clock::now();
    ScanRecord scan = ExtractObservations(*laser, args.options);
    t.extract_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (t.scans == 0) t.first_time = laser->time_s;
    t.last_time = laser->time_s;
    ++t.scans;
    t.landmarks += scan.observations.size();
    t.per_scan.push_back(static_cast<int>(scan.observations.size()));
    if (label) {
      if (truth && truth->time_s == laser->time_s) {
        LabelWithTruth(truth->pose, log->landmarks, args.label_gate, &scan);
        for (const auto& o : scan.observations) t.labelled += o.true_id >= 0 ? 1 : 0;
      } else {
        ++t.unlabelled_scans;
      }
    }
    record = std::move(scan);
  }
  std::sort(t.per_scan.begin(), t.per_scan.end());
  return t;
}

std::string Format(const char* format, double a, double b = 0) {
  char text[160];
  std::snprintf(text, sizeof(text), format, a, b);
  return text;
}

int RunExtract(ExtractArgs args) {
  const Console console("extract", args.quiet);
  auto method = ExtractionMethodFromString(args.method);
  if (!method.ok()) return console.UsageError(method.status());
  args.options.method = *method;
  if (args.cluster_jump >= 0) {
    args.options.spike.cluster_jump = args.cluster_jump;
    args.options.trees.cluster_jump = args.cluster_jump;
  }
  if (Status s = args.options.Validate(); !s.ok()) {
    // The library names its fields; say which flag sets each.
    std::string message = s.message();
    for (const auto& [field, flag] : {std::pair{"spike.cluster_jump", "--cluster-jump"},
                                      {"spike.min_jump", "--min-jump"},
                                      {"spike.max_width", "--max-width"},
                                      {"trees.cluster_jump", "--cluster-jump"},
                                      {"trees.min_points", "--min-points"},
                                      {"trees.min_diameter", "--min-diameter"},
                                      {"trees.max_diameter", "--max-diameter"},
                                      {"lines.inlier_threshold", "--inlier-threshold"},
                                      {"lines.min_points", "--min-line-points"},
                                      {"lines.min_length", "--min-length"},
                                      {"lines.max_gap", "--max-gap"},
                                      {"lines.min_corner_angle", "--min-corner-angle"},
                                      {"lines.corner_gap", "--corner-gap"}}) {
      if (message.rfind(field, 0) == 0) message = std::string(flag) + " (" + message + ")";
    }
    return console.UsageError(message);
  }
  AtomicFile output;
  if (Status s = OpenOutputs({{args.log, "the input"}}, {{&output, args.output, "-o"}}); !s.ok()) {
    return console.ErrorOrUsage(s);
  }
  auto log = ReadSensorLogFile(args.log);
  if (!log.ok()) return console.Error(log.status());
  if (log->NumLaserScans() == 0) {
    return console.Error(args.log + ": no LASER records to extract landmarks from");
  }
  // Labels for evaluation need the true landmarks and the true pose at each scan.
  const bool label = args.label_gate > 0 && !log->landmarks.empty();
  const ExtractTotals t = ExtractAll(args, label, &*log);
  if (Status s = WriteSensorLog(*log, output.stream()); !s.ok()) return console.Error(s);
  if (Status s = output.Commit(); !s.ok()) return console.Error(s);
  const auto scans = static_cast<double>(t.scans), landmarks = static_cast<double>(t.landmarks);
  const double period = t.scans > 1 ? (t.last_time - t.first_time) / (scans - 1) : 0;
  const double per_scan_s = t.extract_s / scans;
  std::string line =
      "extract (" + args.method + "): " + std::to_string(t.scans) + " scans, " +
      std::to_string(t.landmarks) + " landmarks (" + Format("%.2f", landmarks / scans) +
      " per scan, median " + std::to_string(t.per_scan[t.per_scan.size() / 2]) + ", max " +
      std::to_string(t.per_scan.back()) + "); " + Format("%.3f ms per scan", 1e3 * per_scan_s);
  if (period > 0)
    line += Format(" (scan period %.3f s: %.0fx faster)", period, period / per_scan_s);
  if (label) {
    line += "; " + std::to_string(t.labelled) + " of " + std::to_string(t.landmarks) +
            Format(" within %.2f m of a true landmark (precision %.3f)",
                   args.label_gate,
                   t.landmarks ? static_cast<double>(t.labelled) / landmarks : 0.0);
    if (t.unlabelled_scans > 0) {
      line += ", " + std::to_string(t.unlabelled_scans) + " scans without a true pose";
    }
  }
  console.Result("%s -> %s", line.c_str(), args.output.c_str());
  return kExitOk;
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
  cmd->add_option("--method", args->method, "Extractor (lines: corners between walls)")
      ->check(OneOf({"spike", "trees", "lines"}))
      ->capture_default_str();
  cmd->add_option("--label-gate",
                  args->label_gate,
                  "Where the log has true landmarks and poses: label each extraction with the "
                  "true landmark within this distance [m] (for evaluation and known "
                  "association; 0: no labels)")
      ->check(AtLeast(0))
      ->capture_default_str();
  cmd->add_option("--cluster-jump",
                  args->cluster_jump,
                  "spike/trees: a range jump between neighbouring beams that splits clusters [m] "
                  "(default: the method's)")
      ->check(Above(0));
  cmd->add_option("--min-jump", o.spike.min_jump, "spike: how far a spike stands out [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option("--max-width", o.spike.max_width, "spike: widest spike [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option("--min-points", o.trees.min_points, "trees: beams on a trunk")
      ->check(Integer(3, 100000))
      ->capture_default_str();
  cmd->add_option("--min-diameter", o.trees.min_diameter, "trees: [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option("--max-diameter", o.trees.max_diameter, "trees: [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option(
         "--inlier-threshold", o.lines.inlier_threshold, "lines: point-to-line distance [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option("--min-line-points", o.lines.min_points, "lines: points on a segment")
      ->check(Integer(2, 100000))
      ->capture_default_str();
  cmd->add_option("--min-length", o.lines.min_length, "lines: shortest segment [m]")
      ->check(AtLeast(0))
      ->capture_default_str();
  cmd->add_option("--max-gap", o.lines.max_gap, "lines: gap that splits a segment [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option(
         "--min-corner-angle", o.lines.min_corner_angle, "lines: angle between walls [rad]")
      ->check(InRange(1e-6, 1.5707963267948966))
      ->capture_default_str();
  cmd->add_option("--corner-gap", o.lines.corner_gap, "lines: corner to segment end [m]")
      ->check(AtLeast(0))
      ->capture_default_str();
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunExtract(*args); }; });
}

}  // namespace fullslam::tools
