// fullslam/report/html_report.h
//
// The plots and the HTML report of an output folder of `fullslam ekf`, `run`
// or `consistency` (told apart by the files in it). The report reads at a
// glance: first a table comparing the estimators (graph, EKF, dead
// reckoning: ATE, map error, landmarks, NEES), then each estimator's
// position error over time, then the trajectories and map, the NEES and
// solve-time plots, the occupancy-grid maps where the folder has them
// (map.png, map_truth.png), the configuration, and every key of the summary
// folded away below. One self-contained file: the SVGs are inline, the PNGs
// embedded as data: URIs.
// Thread-safety: stateless functions; PlotRunFolder is safe to call
// concurrently on different folders (it writes in its folder, each file
// through a per-process temporary: atomic_file.h).
#ifndef FULLSLAM_REPORT_HTML_REPORT_H_
#define FULLSLAM_REPORT_HTML_REPORT_H_

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/report/occupancy_grid.h"

namespace fullslam {

enum class RunFolderKind { kEkf, kRun, kConsistency };
// kRun: graph_trajectory.tum; kConsistency: consistency.json; kEkf:
// trajectory.tum. An error for a folder with none of them.
Result<RunFolderKind> DetectRunFolder(const std::string& dir);

// One estimator's row of the comparison table; a figure the folder does not
// have is empty.
struct ComparisonRow {
  std::string estimator;  // "graph", "EKF", "odometry (dead reckoning)".
  std::optional<double> ate_rmse, ate_median, ate_max;  // [m]
  std::optional<double> map_error;                      // RMSE by identity [m].
  std::optional<double> map_error_all;                  // RMSE over every mapped landmark [m].
  std::optional<double> landmarks;
  std::optional<double> nees;  // Mean pose NEES (3 dof; 3 when consistent).

  // {"estimator", "ate_rmse", "ate_median", "ate_max", "map_error",
  //  "map_error_all", "landmarks", "nees"} (null where empty).
  std::string ToJson() const;
};

// The rows of a summary.json (`run`: graph, EKF, odometry; `ekf`: EKF) or
// a consistency.json (EKF, graph: NEES only), from its text.
Result<std::vector<ComparisonRow>> ComparisonRows(const std::string& summary_json);

// A number to 4 significant digits ("n/a" when empty).
std::string FormatFigure(const std::optional<double>& value);

struct HtmlReport {
  struct Figure {
    std::string heading;
    std::string svg;  // An SVG document (anything before "<svg" is dropped).
  };
  std::string title;
  std::vector<ComparisonRow> comparison;
  std::string note;  // Under the table (e.g. the NEES bounds).
  std::vector<Figure> figures;
  struct Image {
    std::string heading;
    std::string png;      // The PNG file's bytes.
    std::string caption;  // Under the image.
  };
  std::vector<Image> images;  // After the figures, each as <img src="data:image/png;base64,…">.
  std::vector<std::pair<std::string, std::string>> configuration;
  std::string summary_json;  // Every key, flattened, in a folded <details>.

  // The page: table id "comparison", key dump table id "summary".
  std::string ToHtml() const;
};

// What PlotRunFolder wrote ("DIR/trajectory.svg", ...) in order, and notes.
struct PlotOutputs {
  std::vector<std::string> written;
  std::vector<std::string> notes;
};

struct PlotOptions {
  // A sensor log with LASER records (the log the run's scans came from,
  // before `fullslam extract`): with one, PlotRunFolder first builds an
  // occupancy grid from its scans at the estimate's poses (a run's
  // graph_trajectory.tum, an ekf folder's trajectory.tum) and writes
  // map.pgm, map.yaml, map.png; where truth.tum has headings (TRUTH
  // records, not positions only), map_truth.* from the scans at those poses
  // too. Scans are paired with poses by `pairing` (PlaceLaserScans).
  std::string laser_log;
  OccupancyGridOptions grid;
  PairingOptions pairing;
};

// Writes the folder's SVG plots and report.html (each atomically), and with
// options.laser_log the maps before anything else: an unreadable log, one
// without LASER records, no scan near a pose, a grid too large or a
// consistency folder (no trajectory) is an error with nothing written.
// The report shows map.png and map_truth.png when the folder has them,
// whoever wrote them.
Result<PlotOutputs> PlotRunFolder(const std::string& dir, const PlotOptions& options = {});

}  // namespace fullslam

#endif  // FULLSLAM_REPORT_HTML_REPORT_H_
