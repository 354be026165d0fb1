#include "fullslam/report/occupancy_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "fullslam/common/check.h"
#include "fullslam/geometry/angle.h"
#include "fullslam/io/graph_io.h"
#include "report/grid_traversal.h"

namespace fullslam {
namespace {

bool Finite(const Pose2& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.theta());
}

Status FieldError(const char* field, double value, const std::string& rule) {
  return Status::InvalidArgument(std::string("occupancy grid option ") + field + " = " +
                                 FormatDouble(value) + ": " + rule);
}

// How far beam k of `scan` is traced, and whether it ends in a hit.
struct Beam {
  double length = 0.0;
  bool hit = false;
};

Beam TracedBeam(const LaserScanRecord& scan, std::size_t k, const OccupancyGridOptions& o) {
  const double r = scan.ranges[k];
  if (!LaserScanRecord::IsReturn(r)) return {std::min(o.max_free_range_m, scan.max_range), false};
  if (r <= o.max_range_m) return {r, true};
  return {o.max_range_m, false};
}

Eigen::Vector2d BeamEnd(const Pose2& pose, double bearing_rad, double length) {
  const double a = pose.theta() + bearing_rad;
  return pose.translation() + length * Eigen::Vector2d(std::cos(a), std::sin(a));
}

std::string ScanName(std::size_t i, const PosedScan& s) {
  return "scan " + std::to_string(i) +
         (s.scan ? " (t = " + FormatDouble(s.scan->time_s) + " s)" : std::string());
}

Status CheckScans(const std::vector<PosedScan>& scans) {
  if (scans.empty()) return Status::InvalidArgument("occupancy grid: no scans");
  for (std::size_t i = 0; i < scans.size(); ++i) {
    const PosedScan& s = scans[i];
    if (s.scan == nullptr) {
      return Status::InvalidArgument("occupancy grid: scan " + std::to_string(i) + " is null");
    }
    if (!Finite(s.pose)) {
      return Status::InvalidArgument("occupancy grid: the pose of " + ScanName(i, s) + " (" +
                                     FormatDouble(s.pose.x()) + ", " + FormatDouble(s.pose.y()) +
                                     ", " + FormatDouble(s.pose.theta()) + ") is not finite");
    }
    if (Status v = ValidateRecord(*s.scan); !v.ok()) {
      return Status::InvalidArgument("occupancy grid: " + ScanName(i, s) + ": " + v.message());
    }
  }
  return Status::Ok();
}

// The grid's frame: origin, width and height around every pose and traced
// beam end, or an error for a grid beyond options.max_cells.
Result<OccupancyGrid> EmptyGrid(const std::vector<PosedScan>& scans,
                                const OccupancyGridOptions& o) {
  Eigen::Vector2d lo = scans.front().pose.translation(), hi = lo;
  for (const PosedScan& s : scans) {
    lo = lo.cwiseMin(s.pose.translation());
    hi = hi.cwiseMax(s.pose.translation());
    for (std::size_t k = 0; k < s.scan->ranges.size(); ++k) {
      const Beam beam = TracedBeam(*s.scan, k, o);
      const Eigen::Vector2d end = BeamEnd(s.pose, s.scan->Bearing(k), beam.length);
      lo = lo.cwiseMin(end);
      hi = hi.cwiseMax(end);
    }
  }
  OccupancyGrid grid;
  grid.resolution_m = o.resolution_m;
  const Eigen::Vector2d low = lo.array() - o.margin_m;
  // On a multiple of the resolution, rounded to 1 nm so that map.yaml reads
  // -20.9 rather than -20.900000000000002 (the data stay inside the margin;
  // beyond 1000 km a double has no nanometres to round).
  grid.origin = (low / o.resolution_m).array().floor() * o.resolution_m;
  for (int k = 0; k < 2; ++k) {
    if (std::abs(grid.origin[k]) < 1e6) grid.origin[k] = std::round(grid.origin[k] * 1e9) / 1e9;
  }
  // In double first: the extent may be far beyond any integer.
  const Eigen::Vector2d cells =
      ((hi.array() + o.margin_m - grid.origin.array()) / o.resolution_m).floor() + 1.0;
  const double total = cells.x() * cells.y();
  if (!std::isfinite(total) || total > static_cast<double>(o.max_cells) ||
      cells.maxCoeff() > static_cast<double>(std::numeric_limits<int>::max())) {
    return Status::InvalidArgument(
        "occupancy grid: the data span " + FormatDouble(hi.x() - lo.x()) + " m × " +
        FormatDouble(hi.y() - lo.y()) + " m, " + FormatDouble(cells.x()) + " × " +
        FormatDouble(cells.y()) + " cells at " + FormatDouble(o.resolution_m) +
        " m: more than the limit of " + std::to_string(o.max_cells) +
        " cells (a coarser resolution, a shorter max range or a larger max_cells would do)");
  }
  grid.width = static_cast<int>(cells.x());
  grid.height = static_cast<int>(cells.y());
  grid.log_odds.assign(static_cast<std::size_t>(grid.width) * static_cast<std::size_t>(grid.height),
                       0.0f);
  return grid;
}

// Marks of one scan: 1 crossed, 2 a beam ends in it.
constexpr std::uint8_t kCrossed = 1;
constexpr std::uint8_t kHit = 2;

// Traces every beam of `s` into `marks`, listing each cell marked first in
// `touched`.
void TraceScan(const PosedScan& s,
               const OccupancyGridOptions& o,
               const OccupancyGrid& grid,
               std::vector<std::uint8_t>* marks,
               std::vector<std::size_t>* touched) {
  const auto width = static_cast<std::int64_t>(grid.width);
  const auto height = static_cast<std::int64_t>(grid.height);
  auto mark = [&](std::int64_t i, std::int64_t j, std::uint8_t what) {
    if (i < 0 || j < 0 || i >= width || j >= height) return;  // Rounding at the margin.
    const auto c = static_cast<std::size_t>(j * width + i);
    std::uint8_t& m = (*marks)[c];
    if (m == 0) touched->push_back(c);
    m = std::max(m, what);
  };
  const Eigen::Vector2d start = (s.pose.translation() - grid.origin) / o.resolution_m;
  for (std::size_t k = 0; k < s.scan->ranges.size(); ++k) {
    const Beam beam = TracedBeam(*s.scan, k, o);
    if (beam.length <= 0.0 && !beam.hit) continue;
    const Eigen::Vector2d end =
        (BeamEnd(s.pose, s.scan->Bearing(k), beam.length) - grid.origin) / o.resolution_m;
    const auto end_i = static_cast<std::int64_t>(std::floor(end.x()));
    const auto end_j = static_cast<std::int64_t>(std::floor(end.y()));
    internal::TraverseCells(start, end, [&](std::int64_t i, std::int64_t j) {
      mark(i, j, beam.hit && i == end_i && j == end_j ? kHit : kCrossed);
    });
  }
}

}  // namespace

Status OccupancyGridOptions::Validate() const {
  const std::pair<const char*, double> finite[] = {{"resolution_m", resolution_m},
                                                   {"l_occ", l_occ},
                                                   {"l_free", l_free},
                                                   {"l_min", l_min},
                                                   {"l_max", l_max},
                                                   {"max_range_m", max_range_m},
                                                   {"max_free_range_m", max_free_range_m},
                                                   {"margin_m", margin_m}};
  for (const auto& [field, value] : finite) {
    if (!std::isfinite(value)) return FieldError(field, value, "must be finite");
  }
  if (resolution_m <= 0) return FieldError("resolution_m", resolution_m, "must be > 0");
  if (l_occ <= 0) return FieldError("l_occ", l_occ, "must be > 0 (a hit raises occupancy)");
  if (l_free >= 0) return FieldError("l_free", l_free, "must be < 0 (a miss lowers occupancy)");
  // Beyond the map's thresholds, or no cell could ever be free or occupied.
  const double free_logit = std::log(kMapFreeThreshold / (1 - kMapFreeThreshold));
  const double occupied_logit = std::log(kMapOccupiedThreshold / (1 - kMapOccupiedThreshold));
  if (!(l_min < free_logit)) {
    return FieldError("l_min",
                      l_min,
                      "must be < " + FormatDouble(free_logit) +
                          " (p = 0.196, free_thresh), or no cell is ever free");
  }
  if (!(l_max > occupied_logit)) {
    return FieldError("l_max",
                      l_max,
                      "must be > " + FormatDouble(occupied_logit) +
                          " (p = 0.65, occupied_thresh), or no cell is ever occupied");
  }
  if (max_range_m <= 0) return FieldError("max_range_m", max_range_m, "must be > 0");
  if (max_free_range_m < 0) {
    return FieldError("max_free_range_m", max_free_range_m, "must be >= 0");
  }
  if (margin_m < 0) return FieldError("margin_m", margin_m, "must be >= 0");
  if (max_cells < 1) return Status::InvalidArgument("occupancy grid option max_cells = 0: >= 1");
  return Status::Ok();
}

float OccupancyGrid::LogOdds(int ix, int iy) const {
  FULLSLAM_CHECK(ix >= 0 && iy >= 0 && ix < width && iy < height)
      << "cell (" << ix << ", " << iy << ") outside a " << width << " × " << height << " grid";
  return log_odds[static_cast<std::size_t>(iy) * static_cast<std::size_t>(width) +
                  static_cast<std::size_t>(ix)];
}

double OccupancyGrid::Probability(int ix, int iy) const {
  return 1.0 - 1.0 / (1.0 + std::exp(static_cast<double>(LogOdds(ix, iy))));
}

CellState OccupancyGrid::State(int ix, int iy) const {
  const double p = Probability(ix, iy);
  if (p > kMapOccupiedThreshold) return CellState::kOccupied;
  if (p < kMapFreeThreshold) return CellState::kFree;
  return CellState::kUnknown;
}

Eigen::Vector2d OccupancyGrid::CellCentre(int ix, int iy) const {
  return origin + resolution_m * Eigen::Vector2d(ix + 0.5, iy + 0.5);
}

std::optional<std::array<int, 2>> OccupancyGrid::CellAt(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d u = ((p - origin) / resolution_m).array().floor();
  if (!u.allFinite() || u.x() < 0 || u.y() < 0 || u.x() >= width || u.y() >= height) {
    return std::nullopt;
  }
  return std::array<int, 2>{static_cast<int>(u.x()), static_cast<int>(u.y())};
}

std::size_t OccupancyGrid::Count(CellState state) const {
  std::size_t n = 0;
  for (int iy = 0; iy < height; ++iy) {
    for (int ix = 0; ix < width; ++ix) n += State(ix, iy) == state ? 1 : 0;
  }
  return n;
}

Status OccupancyGrid::Validate() const {
  if (width < 1 || height < 1) {
    return Status::InvalidArgument("occupancy grid of " + std::to_string(width) + " × " +
                                   std::to_string(height) + " cells: needs at least one");
  }
  if (log_odds.size() != static_cast<std::size_t>(width) * static_cast<std::size_t>(height)) {
    return Status::InvalidArgument("occupancy grid of " + std::to_string(width) + " × " +
                                   std::to_string(height) + " cells has " +
                                   std::to_string(log_odds.size()) + " values");
  }
  if (!std::isfinite(resolution_m) || resolution_m <= 0) {
    return Status::InvalidArgument("occupancy grid resolution " + FormatDouble(resolution_m) +
                                   " m: must be finite and > 0");
  }
  if (!origin.allFinite()) return Status::InvalidArgument("occupancy grid origin is not finite");
  return Status::Ok();
}

Result<OccupancyGrid> BuildOccupancyGrid(const std::vector<PosedScan>& scans,
                                         const OccupancyGridOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (Status s = CheckScans(scans); !s.ok()) return s;
  auto grid = EmptyGrid(scans, options);
  if (!grid.ok()) return grid.status();
  std::vector<std::uint8_t> marks(grid->log_odds.size(), 0);
  std::vector<std::size_t> touched;
  const auto l_occ = static_cast<float>(options.l_occ);
  const auto l_free = static_cast<float>(options.l_free);
  const auto l_min = static_cast<float>(options.l_min);
  const auto l_max = static_cast<float>(options.l_max);
  for (const PosedScan& s : scans) {
    touched.clear();
    TraceScan(s, options, *grid, &marks, &touched);
    for (const std::size_t c : touched) {
      float& l = grid->log_odds[c];
      l = std::clamp(l + (marks[c] == kHit ? l_occ : l_free), l_min, l_max);
      marks[c] = 0;
    }
  }
  return grid;
}

Pose2 PlanarPose(const TimedPose& pose) {
  const Eigen::Quaterniond& q = pose.rotation;
  const double yaw = std::atan2(2.0 * (q.w() * q.z() + q.x() * q.y()),
                                1.0 - 2.0 * (q.y() * q.y() + q.z() * q.z()));
  return Pose2(pose.translation.x(), pose.translation.y(), yaw);
}

Result<ScansAtPoses> PlaceLaserScans(const SensorLog& log,
                                     const std::vector<TimedPose>& trajectory,
                                     const PairingOptions& pairing) {
  std::vector<const LaserScanRecord*> lasers;
  std::vector<double> laser_times, pose_times;
  for (const LogRecord& r : log.records) {
    if (const auto* laser = std::get_if<LaserScanRecord>(&r)) {
      lasers.push_back(laser);
      laser_times.push_back(laser->time_s);
    }
  }
  std::vector<Pose2> poses;
  poses.reserve(trajectory.size());
  for (std::size_t i = 0; i < trajectory.size(); ++i) {
    const TimedPose& p = trajectory[i];
    const Pose2 pose = PlanarPose(p);
    if (!Finite(pose) || !p.rotation.coeffs().allFinite()) {
      return Status::InvalidArgument("trajectory pose " + std::to_string(i) +
                                     " (t = " + FormatDouble(p.time_s) + " s) is not finite");
    }
    poses.push_back(pose);
    pose_times.push_back(p.time_s);
  }
  auto pairs = PairByTime(pose_times, laser_times, pairing);
  if (!pairs.ok()) return pairs.status();
  ScansAtPoses out;
  out.laser_scans = lasers.size();
  out.unpaired = lasers.size() - pairs->size();
  out.scans.reserve(pairs->size());
  for (const TimePair& p : *pairs) {
    const Pose2& a = poses[p.before];
    const Pose2& b = poses[p.after];
    const Eigen::Vector2d t = a.translation() + p.weight * (b.translation() - a.translation());
    const double theta = a.theta() + p.weight * WrapAngle(b.theta() - a.theta());
    out.scans.push_back({Pose2(t.x(), t.y(), theta), lasers[p.reference]});
  }
  return out;
}

}  // namespace fullslam
