#include "fullslam/report/occupancy_grid.h"

#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fullslam/eval/trajectory_file.h"
#include "fullslam/geometry/angle.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/report/html_report.h"
#include "report/grid_traversal.h"

namespace fullslam {
namespace {

using ::testing::HasSubstr;

constexpr double kInf = std::numeric_limits<double>::infinity();

// A rectangular room, its walls off the cell edges of any 5 cm grid.
struct Room {
  double x0 = 0.52, x1 = 4.37, y0 = 0.31, y1 = 3.14;
  bool Inside(const Eigen::Vector2d& p) const {
    return p.x() > x0 && p.x() < x1 && p.y() > y0 && p.y() < y1;
  }
  // Distance from p to the nearest wall (inside or outside).
  double WallDistance(const Eigen::Vector2d& p) const {
    const double dx = std::max({x0 - p.x(), 0.0, p.x() - x1});
    const double dy = std::max({y0 - p.y(), 0.0, p.y() - y1});
    if (!Inside(p)) return std::hypot(dx, dy);
    return std::min({p.x() - x0, x1 - p.x(), p.y() - y0, y1 - p.y()});
  }
};

// A 360° scan of `room` from `pose` with exact ranges: n beams.
LaserScanRecord RoomScan(const Room& room, const Pose2& pose, int n, double time_s = 0.0) {
  LaserScanRecord scan;
  scan.time_s = time_s;
  scan.angle_min_rad = -kPi;
  scan.angle_increment_rad = 2 * kPi / n;
  scan.max_range = 20.0;
  scan.var_range = 1e-4;
  for (int k = 0; k < n; ++k) {
    const double a = pose.theta() + scan.Bearing(static_cast<std::size_t>(k));
    const double c = std::cos(a), s = std::sin(a);
    double r = kInf;
    if (c > 0) r = std::min(r, (room.x1 - pose.x()) / c);
    if (c < 0) r = std::min(r, (room.x0 - pose.x()) / c);
    if (s > 0) r = std::min(r, (room.y1 - pose.y()) / s);
    if (s < 0) r = std::min(r, (room.y0 - pose.y()) / s);
    scan.ranges.push_back(r);
  }
  return scan;
}

std::vector<Pose2> RoomPoses() {
  return {Pose2(1.2, 1.0, 0.3),
          Pose2(3.1, 2.2, 2.0),
          Pose2(2.0, 1.6, -1.0),
          Pose2(1.0, 2.5, -2.5),
          Pose2(3.8, 0.9, 1.2)};
}

struct RoomData {
  Room room;
  std::vector<Pose2> poses = RoomPoses();
  std::vector<LaserScanRecord> scans;
  std::vector<PosedScan> Posed() const {
    std::vector<PosedScan> out;
    for (std::size_t i = 0; i < scans.size(); ++i) out.push_back({poses[i], &scans[i]});
    return out;
  }
};

RoomData MakeRoom() {
  RoomData d;
  for (std::size_t i = 0; i < d.poses.size(); ++i) {
    d.scans.push_back(RoomScan(d.room, d.poses[i], 3600, static_cast<double>(i)));
  }
  return d;
}

OccupancyGrid RoomGrid(const RoomData& d) {
  auto grid = BuildOccupancyGrid(d.Posed(), OccupancyGridOptions());
  EXPECT_TRUE(grid.ok()) << grid.status().ToString();
  return *grid;
}

TEST(GridTraversal, VisitsEveryCellTheSegmentCrossesOnceInOrder) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-20.0, 20.0);
  for (int trial = 0; trial < 2000; ++trial) {
    Eigen::Vector2d a(u(rng), u(rng)), b(u(rng), u(rng));
    if (trial % 5 == 0) b.y() = a.y();          // Axis-aligned.
    if (trial % 7 == 0) a = a.array().round();  // From a cell corner.
    std::vector<std::array<std::int64_t, 2>> cells;
    internal::TraverseCells(a, b, [&](std::int64_t i, std::int64_t j) { cells.push_back({i, j}); });
    const auto i0 = static_cast<std::int64_t>(std::floor(a.x())),
               j0 = static_cast<std::int64_t>(std::floor(a.y()));
    const auto i1 = static_cast<std::int64_t>(std::floor(b.x())),
               j1 = static_cast<std::int64_t>(std::floor(b.y()));
    ASSERT_EQ(cells.size(), static_cast<std::size_t>(std::abs(i1 - i0) + std::abs(j1 - j0) + 1));
    EXPECT_EQ(cells.front(), (std::array<std::int64_t, 2>{i0, j0}));
    EXPECT_EQ(cells.back(), (std::array<std::int64_t, 2>{i1, j1}));
    for (std::size_t k = 0; k < cells.size(); ++k) {
      if (k > 0) {
        EXPECT_EQ(std::abs(cells[k][0] - cells[k - 1][0]) + std::abs(cells[k][1] - cells[k - 1][1]),
                  1);
      }
      // The segment meets the cell (grown by 1e-9 for the rounding at a corner).
      const double lo_x = static_cast<double>(cells[k][0]) - 1e-9, hi_x = lo_x + 1 + 2e-9;
      const double lo_y = static_cast<double>(cells[k][1]) - 1e-9, hi_y = lo_y + 1 + 2e-9;
      double t0 = 0, t1 = 1;
      const Eigen::Vector2d d = b - a;
      for (const auto& [p, q] : {std::pair{-d.x(), a.x() - lo_x},
                                 {d.x(), hi_x - a.x()},
                                 {-d.y(), a.y() - lo_y},
                                 {d.y(), hi_y - a.y()}}) {
        if (p == 0) {
          if (q < 0) t0 = 2;
        } else if (p < 0) {
          t0 = std::max(t0, q / p);
        } else {
          t1 = std::min(t1, q / p);
        }
      }
      EXPECT_LE(t0, t1) << "cell " << cells[k][0] << " " << cells[k][1] << " of trial " << trial;
    }
  }
}

TEST(OccupancyGrid, WallsAreOccupiedTheInsideFreeTheOutsideUnknown) {
  const RoomData d = MakeRoom();
  const OccupancyGrid grid = RoomGrid(d);
  const double res = grid.resolution_m;
  EXPECT_EQ(res, 0.05);
  // The extent: the data and the 1 m margin, the origin on the 5 cm lattice.
  EXPECT_LE(grid.origin.x(), d.room.x0 - 1.0);
  EXPECT_GT(grid.origin.x(), d.room.x0 - 1.0 - res);
  EXPECT_NEAR(std::remainder(grid.origin.y(), res), 0.0, 1e-9);
  EXPECT_GE(grid.origin.y() + grid.height * res, d.room.y1 + 1.0);
  std::size_t occupied = 0, free = 0, unknown = 0;
  for (int iy = 0; iy < grid.height; ++iy) {
    for (int ix = 0; ix < grid.width; ++ix) {
      const Eigen::Vector2d c = grid.CellCentre(ix, iy);
      const double wall = d.room.WallDistance(c);
      const CellState state = grid.State(ix, iy);
      if (state == CellState::kOccupied) {
        ++occupied;
        EXPECT_LE(wall, 1.5 * res) << "occupied cell " << ix << " " << iy << " off the walls";
      }
      if (wall <= 1.5 * res) continue;  // The boundary: within one cell of a wall.
      if (d.room.Inside(c)) {
        ++free;
        EXPECT_EQ(state, CellState::kFree) << ix << " " << iy;
      } else {
        ++unknown;
        EXPECT_EQ(grid.LogOdds(ix, iy), 0.0f) << "outside cell " << ix << " " << iy << " touched";
        EXPECT_EQ(state, CellState::kUnknown);
      }
    }
  }
  EXPECT_GT(free, 3500U);     // (3.85 − 0.15) · (2.83 − 0.15) / 0.05² ≈ 3960.
  EXPECT_GT(unknown, 6000U);  // A 1 m margin: 5.85 · 4.83 / 0.05² ≈ 11300 cells in all.
  // Every wall point, every 1 cm, has an occupied cell within one cell.
  std::vector<Eigen::Vector2d> wall_points;
  for (double x = d.room.x0; x <= d.room.x1; x += 0.01) {
    wall_points.emplace_back(x, d.room.y0);
    wall_points.emplace_back(x, d.room.y1);
  }
  for (double y = d.room.y0; y <= d.room.y1; y += 0.01) {
    wall_points.emplace_back(d.room.x0, y);
    wall_points.emplace_back(d.room.x1, y);
  }
  for (const Eigen::Vector2d& p : wall_points) {
    const auto cell = grid.CellAt(p);
    ASSERT_TRUE(cell.has_value());
    bool found = false;
    for (int dy = -1; dy <= 1 && !found; ++dy) {
      for (int dx = -1; dx <= 1 && !found; ++dx) {
        found = grid.State((*cell)[0] + dx, (*cell)[1] + dy) == CellState::kOccupied;
      }
    }
    EXPECT_TRUE(found) << "no occupied cell near the wall at " << p.transpose();
  }
  EXPECT_EQ(grid.Count(CellState::kOccupied), occupied);
  // The walls' length over the cell side, about once each (some doubled).
  EXPECT_GT(occupied, 2 * (3.85 + 2.83) / res * 0.9);
}

TEST(OccupancyGrid, BeamsWithoutAReturnClearButMarkNothing) {
  LaserScanRecord scan;
  scan.angle_min_rad = -kPi;
  scan.angle_increment_rad = 2 * kPi / 720;
  scan.max_range = 8.0;
  scan.var_range = 1e-4;
  scan.ranges.assign(720, kInf);
  for (std::size_t k = 0; k < 720; k += 2) scan.ranges[k] = 7.5;  // Beyond max_range_m.
  OccupancyGridOptions o;
  o.max_free_range_m = 2.0;
  o.max_range_m = 3.0;
  const Pose2 pose(10.0, -4.0, 0.7);
  auto grid = BuildOccupancyGrid({{pose, &scan}}, o);
  ASSERT_TRUE(grid.ok()) << grid.status().ToString();
  EXPECT_EQ(grid->Count(CellState::kOccupied), 0U);
  std::size_t cleared = 0;
  for (int iy = 0; iy < grid->height; ++iy) {
    for (int ix = 0; ix < grid->width; ++ix) {
      const double r = (grid->CellCentre(ix, iy) - pose.translation()).norm();
      const float l = grid->LogOdds(ix, iy);
      EXPECT_LE(l, 0.0f);
      if (r < 1.5) {
        EXPECT_EQ(l, static_cast<float>(o.l_free)) << "once per scan, near or far";
        ++cleared;
      }
      if (r > 3.0 + o.resolution_m) {
        EXPECT_EQ(l, 0.0f) << "cleared beyond max_range_m";
      }
    }
  }
  EXPECT_GT(cleared, 2500U);  // π · 1.5² / 0.05² ≈ 2827.
  // The scan's own max range bounds the clearing of a beam with no return.
  scan.ranges.assign(720, kInf);
  scan.max_range = 0.5;
  grid = BuildOccupancyGrid({{pose, &scan}}, o);
  ASSERT_TRUE(grid.ok());
  for (int iy = 0; iy < grid->height; ++iy) {
    for (int ix = 0; ix < grid->width; ++ix) {
      if ((grid->CellCentre(ix, iy) - pose.translation()).norm() > 0.5 + o.resolution_m) {
        EXPECT_EQ(grid->LogOdds(ix, iy), 0.0f);
      }
    }
  }
  // A free range of 0 clears nothing.
  o.max_free_range_m = 0.0;
  grid = BuildOccupancyGrid({{pose, &scan}}, o);
  ASSERT_TRUE(grid.ok());
  EXPECT_TRUE(
      std::all_of(grid->log_odds.begin(), grid->log_odds.end(), [](float l) { return l == 0.0f; }));
}

TEST(OccupancyGrid, LogOddsAreClampedAndAHitWinsWithinAScan) {
  // The same scan 20 times: the walls reach l_max, the inside l_min.
  const RoomData d = MakeRoom();
  std::vector<PosedScan> scans(20, {d.poses[0], &d.scans[0]});
  const OccupancyGridOptions o;
  auto grid = BuildOccupancyGrid(scans, o);
  ASSERT_TRUE(grid.ok());
  const auto [lo, hi] = std::minmax_element(grid->log_odds.begin(), grid->log_odds.end());
  EXPECT_EQ(*lo, static_cast<float>(o.l_min));
  EXPECT_EQ(*hi, static_cast<float>(o.l_max));
  // Every cell a beam of the scan ends in is occupied, whatever crossed it.
  for (std::size_t k = 0; k < d.scans[0].ranges.size(); ++k) {
    const double a = d.poses[0].theta() + d.scans[0].Bearing(k);
    const Eigen::Vector2d end =
        d.poses[0].translation() + d.scans[0].ranges[k] * Eigen::Vector2d(std::cos(a), std::sin(a));
    const auto cell = grid->CellAt(end);
    ASSERT_TRUE(cell.has_value());
    EXPECT_EQ(grid->LogOdds((*cell)[0], (*cell)[1]), static_cast<float>(o.l_max));
  }
}

TEST(OccupancyGrid, HostileInputIsAClearError) {
  const RoomData d = MakeRoom();
  const OccupancyGridOptions o;
  auto r = BuildOccupancyGrid({}, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("no scans"));
  std::vector<PosedScan> scans = d.Posed();
  scans[1].pose = Pose2(std::nan(""), 0, 0);
  r = BuildOccupancyGrid(scans, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("scan 1 (t = 1 s)"));
  EXPECT_THAT(r.status().message(), HasSubstr("not finite"));
  scans = d.Posed();
  scans[2].scan = nullptr;
  r = BuildOccupancyGrid(scans, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("scan 2 is null"));
  LaserScanRecord bad = d.scans[0];
  bad.ranges[3] = -1.0;
  r = BuildOccupancyGrid({{d.poses[0], &bad}}, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("scan 0"));
  // Too many cells: refused before anything is allocated.
  OccupancyGridOptions fine = o;
  fine.resolution_m = 1e-4;
  r = BuildOccupancyGrid(d.Posed(), fine);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("more than the limit of 100000000 cells"));
  const Pose2 far(1e300, -1e300, 0);
  r = BuildOccupancyGrid({{d.poses[0], &d.scans[0]}, {far, &d.scans[1]}}, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("more than the limit"));
  // Options, each named.
  const std::vector<std::pair<double OccupancyGridOptions::*, double>> cases = {
      {&OccupancyGridOptions::resolution_m, 0.0},
      {&OccupancyGridOptions::resolution_m, std::nan("")},
      {&OccupancyGridOptions::l_occ, -1.0},
      {&OccupancyGridOptions::l_free, 0.5},
      {&OccupancyGridOptions::l_min, 0.0},
      {&OccupancyGridOptions::l_min, -1.0},  // Never below free_thresh.
      {&OccupancyGridOptions::l_max, 0.5},   // Never above occupied_thresh.
      {&OccupancyGridOptions::l_max, kInf},
      {&OccupancyGridOptions::max_range_m, 0.0},
      {&OccupancyGridOptions::max_free_range_m, -1.0},
      {&OccupancyGridOptions::margin_m, -0.1}};
  for (const auto& [field, value] : cases) {
    OccupancyGridOptions bad_options;
    bad_options.*field = value;
    const Status s = bad_options.Validate();
    EXPECT_FALSE(s.ok()) << value;
    EXPECT_THAT(s.message(), HasSubstr("occupancy grid option"));
    EXPECT_FALSE(BuildOccupancyGrid(d.Posed(), bad_options).ok());
  }
}

TEST(PlaceLaserScans, PairsScansWithPosesByTimeAndInterpolatesTheShorterArc) {
  SensorLog log;
  for (const double t : {0.0, 0.5, 1.0, 5.0}) {
    LaserScanRecord scan = RoomScan(Room(), Pose2(1, 1, 0), 8, t);
    log.records.emplace_back(scan);
    log.records.emplace_back(TruthRecord{t, Pose2()});
  }
  const std::vector<TimedPose> trajectory = {TimedPose2d(0.0, 0, 0, 3.0),
                                             TimedPose2d(1.0, 2, 4, -3.0)};
  auto placed = PlaceLaserScans(log, trajectory);
  ASSERT_TRUE(placed.ok()) << placed.status().ToString();
  EXPECT_EQ(placed->laser_scans, 4U);
  EXPECT_EQ(placed->unpaired, 1U);  // t = 5: after the trajectory ends.
  ASSERT_EQ(placed->scans.size(), 3U);
  EXPECT_EQ(placed->scans[0].scan, &std::get<LaserScanRecord>(log.records[0]));
  EXPECT_NEAR(placed->scans[0].pose.theta(), 3.0, 1e-12);
  EXPECT_NEAR(placed->scans[1].pose.x(), 1.0, 1e-12);
  EXPECT_NEAR(placed->scans[1].pose.y(), 2.0, 1e-12);
  EXPECT_NEAR(std::abs(placed->scans[1].pose.theta()), kPi, 1e-12);  // Through ±π, not 0.
  EXPECT_NEAR(placed->scans[2].pose.theta(), -3.0, 1e-12);
  const std::vector<TimedPose> nan = {TimedPose2d(0.0, std::nan(""), 0, 0)};
  EXPECT_FALSE(PlaceLaserScans(log, nan).ok());
}

// ---- Files ----

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string FreshDir(const std::string& name) {
  const std::string dir =
      ::testing::TempDir() + "/occupancy_" + name + "_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

std::size_t FileCount(const std::string& dir) {
  return static_cast<std::size_t>(std::distance(std::filesystem::directory_iterator(dir),
                                                std::filesystem::directory_iterator()));
}

// A PGM's header fields and pixels, as a reader sees them.
struct Pgm {
  std::string magic;
  int width = 0, height = 0, maxval = 0;
  std::string pixels;
  std::vector<std::string> comments;
};

Pgm ReadPgm(const std::string& bytes) {
  Pgm p;
  std::size_t at = 0;
  std::vector<std::string> fields;
  while (fields.size() < 4 && at < bytes.size()) {
    if (std::isspace(static_cast<unsigned char>(bytes[at]))) {
      ++at;
    } else if (bytes[at] == '#') {
      const std::size_t end = bytes.find('\n', at);
      p.comments.push_back(bytes.substr(at, end - at));
      at = end;
    } else {
      std::size_t end = at;
      while (end < bytes.size() && !std::isspace(static_cast<unsigned char>(bytes[end]))) ++end;
      fields.push_back(bytes.substr(at, end - at));
      at = end;
    }
  }
  p.magic = fields.at(0);
  p.width = std::stoi(fields.at(1));
  p.height = std::stoi(fields.at(2));
  p.maxval = std::stoi(fields.at(3));
  p.pixels = bytes.substr(at + 1);  // One whitespace byte after maxval.
  return p;
}

std::map<std::string, std::string> ReadYaml(const std::string& text) {
  std::map<std::string, std::string> fields;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    const std::size_t colon = line.find(": ");
    if (colon != std::string::npos) fields[line.substr(0, colon)] = line.substr(colon + 2);
  }
  return fields;
}

TEST(MapFiles, PgmAndYamlReadBackAsMapServerReadsThem) {
  const RoomData d = MakeRoom();
  const OccupancyGrid grid = RoomGrid(d);
  const std::string dir = FreshDir("pgm");
  ASSERT_TRUE(WriteOccupancyMaps(grid, d.poses, dir + "/room").ok());
  const Pgm pgm = ReadPgm(ReadAll(dir + "/room.pgm"));
  EXPECT_EQ(pgm.magic, "P5");
  EXPECT_EQ(pgm.width, grid.width);
  EXPECT_EQ(pgm.height, grid.height);
  EXPECT_EQ(pgm.maxval, 255);
  ASSERT_EQ(pgm.pixels.size(), static_cast<std::size_t>(grid.width * grid.height));
  const auto yaml = ReadYaml(ReadAll(dir + "/room.yaml"));
  EXPECT_EQ(yaml.at("image"), "room.pgm");
  EXPECT_EQ(std::stod(yaml.at("resolution")), grid.resolution_m);
  EXPECT_EQ(yaml.at("negate"), "0");
  const double occupied_thresh = std::stod(yaml.at("occupied_thresh"));
  const double free_thresh = std::stod(yaml.at("free_thresh"));
  EXPECT_EQ(occupied_thresh, 0.65);
  EXPECT_EQ(free_thresh, 0.196);
  // origin: [x, y, yaw] of the lower-left pixel, exactly the grid's.
  double ox = 0, oy = 0, yaw = 1;
  char open = 0, c1 = 0, c2 = 0, close = 0;
  std::istringstream(yaml.at("origin")) >> open >> ox >> c1 >> oy >> c2 >> yaw >> close;
  EXPECT_EQ(open, '[');
  EXPECT_EQ(close, ']');
  EXPECT_EQ(ox, grid.origin.x());
  EXPECT_EQ(oy, grid.origin.y());
  EXPECT_EQ(yaw, 0.0);
  // Rows from the top; map_server's trinary reading, p = (255 − v) / 255,
  // gives back each cell's state.
  std::map<int, int> values;
  for (int row = 0; row < pgm.height; ++row) {
    for (int ix = 0; ix < pgm.width; ++ix) {
      const auto v = static_cast<unsigned char>(
          pgm.pixels[static_cast<std::size_t>(row) * static_cast<std::size_t>(pgm.width) +
                     static_cast<std::size_t>(ix)]);
      ++values[v];
      const double p = (255.0 - v) / 255.0;
      const CellState read = p > occupied_thresh ? CellState::kOccupied
                             : p < free_thresh   ? CellState::kFree
                                                 : CellState::kUnknown;
      ASSERT_EQ(read, grid.State(ix, grid.height - 1 - row)) << ix << " " << row;
    }
  }
  EXPECT_EQ(values.size(), 3U);
  EXPECT_GT(values[0], 0);
  EXPECT_GT(values[254], 0);
  EXPECT_GT(values[205], 0);
  // The lower-left pixel is the last row's first byte: the grid's cell (0, 0).
  const auto corner = grid.CellAt(grid.origin + Eigen::Vector2d(1e-6, 1e-6));
  ASSERT_TRUE(corner.has_value());
  EXPECT_EQ((*corner)[0], 0);
  EXPECT_EQ((*corner)[1], 0);
}

std::uint32_t U32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  for (std::size_t k = 0; k < 4; ++k) v = (v << 8) | static_cast<unsigned char>(b[at + k]);
  return v;
}

TEST(MapFiles, PngIsAValidRgbImageWithTheTrajectoryInRed) {
  const RoomData d = MakeRoom();
  const OccupancyGrid grid = RoomGrid(d);
  std::ostringstream out;
  ASSERT_TRUE(WriteMapPng(grid, d.poses, out).ok());
  const std::string png = out.str();
  ASSERT_GT(png.size(), 8U);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  std::vector<std::string> types;
  std::string idat, ihdr;
  for (std::size_t at = 8; at < png.size();) {
    ASSERT_LE(at + 12, png.size());
    const std::uint32_t length = U32(png, at);
    const std::string type = png.substr(at + 4, 4);
    ASSERT_LE(at + 12 + length, png.size());
    const std::string data = png.substr(at + 8, length);
    const auto* typed = reinterpret_cast<const Bytef*>(png.data() + at + 4);
    EXPECT_EQ(U32(png, at + 8 + length), crc32(0L, typed, length + 4)) << type << " CRC";
    types.push_back(type);
    if (type == "IHDR") ihdr = data;
    if (type == "IDAT") idat += data;
    at += 12 + length;
  }
  ASSERT_GE(types.size(), 3U);
  EXPECT_EQ(types.front(), "IHDR");
  EXPECT_EQ(types.back(), "IEND");
  ASSERT_EQ(ihdr.size(), 13U);
  EXPECT_EQ(U32(ihdr, 0), static_cast<std::uint32_t>(grid.width));
  EXPECT_EQ(U32(ihdr, 4), static_cast<std::uint32_t>(grid.height));
  EXPECT_EQ(ihdr.substr(8), std::string("\x08\x02\x00\x00\x00", 5));  // 8-bit RGB.
  const std::size_t stride = 3 * static_cast<std::size_t>(grid.width) + 1;
  std::string raw(stride * static_cast<std::size_t>(grid.height) + 1, '\0');
  uLongf raw_size = static_cast<uLongf>(raw.size());
  ASSERT_EQ(uncompress(reinterpret_cast<Bytef*>(raw.data()),
                       &raw_size,
                       reinterpret_cast<const Bytef*>(idat.data()),
                       static_cast<uLong>(idat.size())),
            Z_OK);
  ASSERT_EQ(raw_size, stride * static_cast<std::size_t>(grid.height));  // width·height·3 + height.
  auto pixel = [&](int ix, int iy) {
    const std::size_t at = static_cast<std::size_t>(grid.height - 1 - iy) * stride + 1 +
                           3 * static_cast<std::size_t>(ix);
    return std::array<int, 3>{static_cast<unsigned char>(raw[at]),
                              static_cast<unsigned char>(raw[at + 1]),
                              static_cast<unsigned char>(raw[at + 2])};
  };
  std::size_t red = 0;
  for (int iy = 0; iy < grid.height; ++iy) {
    EXPECT_EQ(raw[static_cast<std::size_t>(iy) * stride], '\0') << "filter of row " << iy;
    for (int ix = 0; ix < grid.width; ++ix) {
      const auto p = pixel(ix, iy);
      if (p == std::array<int, 3>{0xd6, 0x27, 0x28}) {
        ++red;
        continue;
      }
      const int v = grid.State(ix, iy) == CellState::kFree       ? 254
                    : grid.State(ix, iy) == CellState::kOccupied ? 0
                                                                 : 205;
      EXPECT_EQ(p, (std::array<int, 3>{v, v, v})) << ix << " " << iy;
    }
  }
  for (const Pose2& pose : d.poses) {
    const auto cell = grid.CellAt(pose.translation());
    ASSERT_TRUE(cell.has_value());
    EXPECT_EQ(pixel((*cell)[0], (*cell)[1]), (std::array<int, 3>{0xd6, 0x27, 0x28}));
  }
  // The path between the poses, one pixel wide: about its length in cells.
  double length = 0;
  for (std::size_t k = 1; k < d.poses.size(); ++k) {
    length += (d.poses[k].translation() - d.poses[k - 1].translation()).lpNorm<1>();
  }
  EXPECT_NEAR(static_cast<double>(red), length / grid.resolution_m, 0.1 * length / 0.05);
  // A trajectory far outside is clipped, not traversed to infinity.
  std::ostringstream clipped;
  EXPECT_TRUE(WriteMapPng(grid, {Pose2(-1e12, 1, 0), Pose2(1e12, 1.5, 0)}, clipped).ok());
}

TEST(MapFiles, NothingIsWrittenOnABadGridTrajectoryOrPath) {
  const RoomData d = MakeRoom();
  const OccupancyGrid grid = RoomGrid(d);
  const std::string dir = FreshDir("bad");
  OccupancyGrid empty;
  Status s = WriteOccupancyMaps(empty, d.poses, dir + "/map");
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(s.message(), HasSubstr("needs at least one"));
  OccupancyGrid short_grid = grid;
  short_grid.log_odds.pop_back();
  EXPECT_FALSE(WriteOccupancyMaps(short_grid, d.poses, dir + "/map").ok());
  s = WriteOccupancyMaps(grid, {Pose2(0, std::nan(""), 0)}, dir + "/map");
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(s.message(), HasSubstr("pose 0 is not finite"));
  EXPECT_FALSE(WriteOccupancyMaps(grid, d.poses, dir + "/missing/map").ok());
  EXPECT_EQ(FileCount(dir), 0U);
  // An input of the process is never written, under any of the three names.
  { std::ofstream(dir + "/map.png") << "input"; }
  ProtectInputFile(dir + "/map.png");
  EXPECT_FALSE(WriteOccupancyMaps(grid, d.poses, dir + "/map").ok());
  ForgetProtectedInputFiles();
  EXPECT_EQ(FileCount(dir), 1U);
  EXPECT_EQ(ReadAll(dir + "/map.png"), "input");
  // And a name that needs quoting in YAML is quoted.
  ASSERT_TRUE(WriteOccupancyMaps(grid, d.poses, dir + "/a map: \"x\"").ok());
  EXPECT_THAT(ReadAll(dir + "/a map: \"x\".yaml"), HasSubstr("image: \"a map: \\\"x\\\".pgm\"\n"));
}

// ---- The report of a run folder ----

// A run folder of the room (graph trajectory, truth) and its laser log.
std::string RoomRunFolder(const RoomData& d, const std::string& name, std::string* log_path) {
  const std::string dir = FreshDir(name);
  std::filesystem::create_directories(dir + "/run");
  SensorLog log;
  std::vector<TimedPose> truth, graph;
  for (std::size_t i = 0; i < d.scans.size(); ++i) {
    log.records.emplace_back(TruthRecord{d.scans[i].time_s, d.poses[i]});
    log.records.emplace_back(d.scans[i]);
    truth.push_back(
        TimedPose2d(d.scans[i].time_s, d.poses[i].x(), d.poses[i].y(), d.poses[i].theta()));
    graph.push_back(
        TimedPose2d(d.scans[i].time_s, d.poses[i].x() + 0.02, d.poses[i].y(), d.poses[i].theta()));
  }
  *log_path = dir + "/room.log";
  EXPECT_TRUE(WriteSensorLogFile(log, *log_path).ok());
  std::ofstream(dir + "/run/graph_trajectory.tum") << [&] {
    std::ostringstream s;
    WriteTum(graph, s);
    return s.str();
  }();
  std::ofstream(dir + "/run/truth.tum") << [&] {
    std::ostringstream s;
    WriteTum(truth, s);
    return s.str();
  }();
  for (const char* f : {"ekf_trajectory.tum", "odometry.tum"}) {
    std::filesystem::copy_file(dir + "/run/graph_trajectory.tum", dir + "/run/" + f);
  }
  for (const char* f : {"graph_map.txt", "ekf_map.txt"}) std::ofstream(dir + "/run/" + f) << "";
  std::ofstream(dir + "/run/summary.json") << R"({"log": "room.log", "ate_reference": "truth"})";
  return dir + "/run";
}

TEST(PlotRunFolder, WritesTheMapsOfTheLaserLogAndShowsThemInTheReport) {
  const RoomData d = MakeRoom();
  std::string log_path;
  const std::string run = RoomRunFolder(d, "plot", &log_path);
  PlotOptions options;
  options.laser_log = log_path;
  auto outputs = PlotRunFolder(run, options);
  ASSERT_TRUE(outputs.ok()) << outputs.status().ToString();
  for (const char* f :
       {"map.pgm", "map.yaml", "map.png", "map_truth.pgm", "map_truth.yaml", "map_truth.png"}) {
    EXPECT_TRUE(std::filesystem::exists(run + "/" + f)) << f;
  }
  ASSERT_GE(outputs->notes.size(), 2U);
  EXPECT_THAT(outputs->notes[0],
              HasSubstr("from 5 of 5 LASER scans at the poses of "
                        "graph_trajectory.tum"));
  const std::string html = ReadAll(run + "/report.html");
  EXPECT_THAT(html, HasSubstr("<h2>Occupancy grid at the graph's poses</h2>"));
  EXPECT_THAT(html, HasSubstr("<h2>Occupancy grid at the true poses</h2>"));
  // The PNG's first bytes, base64: "\x89PNG\r\n\x1a\n" is iVBORw0KGgo.
  EXPECT_THAT(html, HasSubstr("src=\"data:image/png;base64,iVBORw0KGgo"));
  // Without --laser-log the maps already there are shown, none rebuilt.
  std::filesystem::remove(run + "/map_truth.png");
  outputs = PlotRunFolder(run);
  ASSERT_TRUE(outputs.ok());
  const std::string again = ReadAll(run + "/report.html");
  EXPECT_THAT(again, HasSubstr("Occupancy grid at the graph's poses"));
  EXPECT_THAT(again, ::testing::Not(HasSubstr("Occupancy grid at the true poses")));
}

TEST(PlotRunFolder, ALaserLogItCannotMapIsAnErrorWithNothingWritten) {
  const RoomData d = MakeRoom();
  std::string log_path;
  const std::string run = RoomRunFolder(d, "plot_bad", &log_path);
  const std::size_t files = FileCount(run);
  PlotOptions options;
  // No LASER records.
  options.laser_log = log_path + ".nolaser";
  {
    SensorLog log;
    log.records.emplace_back(TruthRecord{0.0, Pose2()});
    ASSERT_TRUE(WriteSensorLogFile(log, options.laser_log).ok());
  }
  auto r = PlotRunFolder(run, options);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("has no LASER records"));
  // Scans at other times than the run's poses.
  options.laser_log = log_path + ".late";
  {
    SensorLog log;
    LaserScanRecord late = d.scans[0];
    late.time_s = 100.0;
    log.records.emplace_back(late);
    ASSERT_TRUE(WriteSensorLogFile(log, options.laser_log).ok());
  }
  r = PlotRunFolder(run, options);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("is it the log of this run?"));
  // A grid too large.
  options.laser_log = log_path;
  options.grid.resolution_m = 1e-5;
  r = PlotRunFolder(run, options);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("more than the limit"));
  // A missing log.
  options.laser_log = log_path + ".missing";
  EXPECT_FALSE(PlotRunFolder(run, options).ok());
  EXPECT_EQ(FileCount(run), files);
  // A consistency folder has no trajectory to map.
  const std::string campaign = FreshDir("plot_consistency");
  std::ofstream(campaign + "/consistency.json") << R"({"runs": 1})";
  options.laser_log = log_path;
  options.grid = OccupancyGridOptions();
  r = PlotRunFolder(campaign, options);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("no trajectory to map"));
  EXPECT_EQ(FileCount(campaign), 1U);
}

}  // namespace
}  // namespace fullslam
