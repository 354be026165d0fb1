// fullslam/report/occupancy_grid.h
//
// Occupancy grids from raw laser scans at known poses, and the map files
// people look at: map.pgm + map.yaml as ROS map_server reads them, and a
// PNG preview with the trajectory drawn on it.
//
// The grid is the log-odds occupancy grid of Thrun, Burgard & Fox
// (Probabilistic Robotics, ch. 9), the sensor at the robot's origin (as in
// LaserScanRecord). Each beam is traced from the sensor through the grid by
// exact grid traversal (Amanatides & Woo, 1987): every cell the beam's
// segment passes through, none skipped, none doubled. For one scan, the
// inverse sensor model gives a cell
//   l_occ   if some beam of the scan ends in it (a return within max_range_m),
//   l_free  else, if some beam crosses it,
//   nothing else (outside the scan's perceptual field),
// so a cell is updated at most once per scan, as in Thrun's algorithm, and a
// grazing beam of the same scan never erases a wall another beam hit. The
// cell's log-odds l += that value, clamped to [l_min, l_max] (the prior is
// p = 0.5, l = 0). A return beyond max_range_m clears up to max_range_m and
// marks nothing; a beam with no return clears up to max_free_range_m (never
// beyond the scan's max_range) and marks nothing. The defaults are
// OctoMap's sensor model (Hornung et al., 2013): p = 0.7 for a hit, 0.4 for
// a miss, clamped to [0.12, 0.97]. Beams are rays, not cones: far from the
// sensor, where beams are more than a cell apart, cells between them may
// stay unknown. The poses are taken as they are (no scan matching).
//
// Cells are read as map_server reads the written image: occupied when
// p > 0.65 (occupied_thresh), free when p < 0.196 (free_thresh), unknown in
// between; a cell never observed has p = 0.5 and is unknown. The grid's
// extent is the data's: every pose and every traced beam's end, a margin
// around them, its origin on a multiple of the resolution (rounded to 1 nm,
// so that map.yaml reads -20.9 rather than -20.900000000000002).
//
// Memory: 5 bytes per cell while building (4 for the log-odds, 1 of
// scratch), 4 in the result. A grid of more than max_cells cells (10⁸ by
// default: 500 MB) is refused before anything is allocated.
//
// Thread-safety: plain data and stateless functions; safe to call
// concurrently (the writers on different paths: atomic_file.h).
#ifndef FULLSLAM_REPORT_OCCUPANCY_GRID_H_
#define FULLSLAM_REPORT_OCCUPANCY_GRID_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/geometry/pose2.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

// map.yaml's thresholds on the occupancy probability (map_server's
// defaults, which map_saver writes).
inline constexpr double kMapOccupiedThreshold = 0.65;
inline constexpr double kMapFreeThreshold = 0.196;
// map.pgm's values (map_saver's): 254 free, 0 occupied, 205 unknown; read
// back with negate 0 as p = (255 − value) / 255, they fall on the same side
// of the thresholds.
inline constexpr std::uint8_t kPgmFree = 254;
inline constexpr std::uint8_t kPgmOccupied = 0;
inline constexpr std::uint8_t kPgmUnknown = 205;

struct OccupancyGridOptions {
  double resolution_m = 0.05;  // Cell side [m].
  // Log-odds ln(p / (1 − p)) per scan: a hit, a miss, and the clamp.
  double l_occ = 0.8472978603872034;    // p = 0.7.
  double l_free = -0.4054651081081643;  // p = 0.4.
  double l_min = -1.9924301646902063;   // p = 0.12.
  double l_max = 3.4760986898352724;    // p = 0.97.
  double max_range_m = 30.0;            // Returns farther away clear up to here, mark nothing.
  double max_free_range_m = 10.0;       // A beam with no return clears this far (0: not at all).
  double margin_m = 1.0;                // Unknown border around the data.
  std::size_t max_cells = 100'000'000;
  // Finite numbers; resolution and max_range > 0; l_occ > 0 > l_free;
  // l_min below the free threshold's log-odds (−1.411) and l_max above the
  // occupied one's (0.619), or no cell could ever be free or occupied;
  // max_free_range and margin ≥ 0; max_cells ≥ 1. The error names the field
  // and the value.
  Status Validate() const;
};

enum class CellState { kUnknown, kFree, kOccupied };

// Plain data: the cells row by row from the bottom (y = origin.y) up.
struct OccupancyGrid {
  double resolution_m = 0.05;
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();  // Lower-left corner of cell (0, 0) [m].
  int width = 0;                                     // Cells along x.
  int height = 0;                                    // Cells along y.
  std::vector<float> log_odds;  // width · height; cell (ix, iy) at iy · width + ix.

  // Preconditions (FULLSLAM_CHECK): 0 ≤ ix < width, 0 ≤ iy < height.
  float LogOdds(int ix, int iy) const;
  double Probability(int ix, int iy) const;  // 1 − 1 / (1 + exp(l)).
  CellState State(int ix, int iy) const;     // By kMapOccupiedThreshold, kMapFreeThreshold.
  Eigen::Vector2d CellCentre(int ix, int iy) const;
  // The cell that contains `p` (a point on a cell's lower or left edge is
  // in it), or none outside the grid.
  std::optional<std::array<int, 2>> CellAt(const Eigen::Vector2d& p) const;
  std::size_t Count(CellState state) const;
  // A consistent grid: width, height ≥ 1, log_odds of their product, a
  // finite positive resolution, a finite origin. What the writers check.
  Status Validate() const;
};

// One scan and the robot pose it was taken at (the sensor at the robot's
// origin). `scan` is not owned; it must outlive the call that reads it.
struct PosedScan {
  Pose2 pose;
  const LaserScanRecord* scan = nullptr;
};

// The grid of `scans` (see the top of this file). Errors (InvalidArgument,
// nothing allocated): invalid options, no scans, a null scan, a pose that is
// not finite or a scan that ValidateRecord refuses (both named by their
// index and time), a grid of more than options.max_cells cells (its size
// and what would shrink it).
Result<OccupancyGrid> BuildOccupancyGrid(const std::vector<PosedScan>& scans,
                                         const OccupancyGridOptions& options);

// A TUM pose as a 2D pose: its x, y and the yaw of its rotation (about z).
Pose2 PlanarPose(const TimedPose& pose);

// The LASER records of `log` at the poses of `trajectory` (e.g. a
// graph_trajectory.tum) at their times: the rule every ATE pairs by
// (PairByTime: the pose nearest in time within max_dt_s, else interpolated
// between the poses on either side if they are at most max_gap_s apart;
// position linearly, heading along the shorter arc). Headings are the
// rotations' yaw (about z); a TUM trajectory of a 2D run has no other. The
// scans point into `log`, which must outlive them.
struct ScansAtPoses {
  std::vector<PosedScan> scans;  // In the log's order.
  std::size_t laser_scans = 0;   // LASER records in the log.
  std::size_t unpaired = 0;      // Of them, left out: no pose near their time.
};
// Errors: invalid pairing options, a non-finite pose, times that go back.
Result<ScansAtPoses> PlaceLaserScans(const SensorLog& log,
                                     const std::vector<TimedPose>& trajectory,
                                     const PairingOptions& pairing = PairingOptions());

// map.pgm: binary PGM (P5, maxval 255), a comment line naming the
// resolution, then the rows from the top (the grid's highest y first) as
// map_server reads them, one byte per cell: kPgmFree, kPgmOccupied or
// kPgmUnknown by State().
Status WriteMapPgm(const OccupancyGrid& grid, std::ostream& out);
// map.yaml in map_server's format: image (`image_name`, relative to the
// YAML's folder; quoted unless it is plain letters, digits, '.', '_', '-'),
// resolution, origin [x, y, 0.0] (the lower-left pixel's corner), negate 0,
// occupied_thresh 0.65, free_thresh 0.196. Numbers in their shortest
// round-trip form.
Status WriteMapYaml(const OccupancyGrid& grid, const std::string& image_name, std::ostream& out);
// A preview: 8-bit RGB PNG, one pixel per cell, rows from the top like
// map.pgm (free white, occupied black, unknown grey: the PGM's values in
// every channel), `trajectory`'s positions joined by a red (#d62728) line
// one pixel wide, clipped to the image. Written here with zlib's deflate
// and crc32 (no PNG library is a dependency of the project): the signature,
// IHDR, IDAT chunks of at most 1 MiB, IEND; each row filter 0 (none).
// Errors: an invalid grid, a trajectory pose that is not finite.
Status WriteMapPng(const OccupancyGrid& grid,
                   const std::vector<Pose2>& trajectory,
                   std::ostream& out);

// The one call a pipeline makes: PREFIX.pgm, PREFIX.yaml (naming
// PREFIX.pgm by its file name) and PREFIX.png, e.g. prefix "run/map" gives
// run/map.pgm, run/map.yaml, run/map.png. Each through AtomicFile: all
// three are opened and written before the first is renamed into place, so
// an invalid grid or trajectory, a missing folder or a protected input
// leaves nothing behind, and no file ever appears half written.
Status WriteOccupancyMaps(const OccupancyGrid& grid,
                          const std::vector<Pose2>& trajectory,
                          const std::string& prefix);

}  // namespace fullslam

#endif  // FULLSLAM_REPORT_OCCUPANCY_GRID_H_
