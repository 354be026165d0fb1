// Scan-matching time per match (milliseconds) and, on the real Intel log,
// accuracy against its corrected poses.
//
// BM_BuildReference/<case>: a MatchReference (grid and normals) from one
//   361-beam scan, a local map of 10 such scans, or one Intel scan.
// BM_Icp/<case>: MatchPointToLine of a 361-beam scan (0.5° over 180°, σ 2 cm)
//   against the scan 0.4 m and 6° before it, or against a local map of the 10
//   scans before it, from an initial guess 10 cm / 3° off.
// BM_Correlative/room: MatchCorrelative with a 3 m / 30° window, from an
//   initial guess 2 m / 25° off, refinement included.
// BM_Intel/<matcher>: consecutive scans of the Intel log (180 beams over
//   180°), initial guess the odometry increment between them; the ICP
//   cycles over every pair, the correlative (3 m / 30° window) over every
//   tenth. Counters: the errors of the matched increments against the
//   corrected poses' (trans_* cm, rot_* deg; mean and median over all
//   pairs, failures counted apart), the odometry's errors for comparison,
//   and `period_ratio`: the scan period over the time per match (Google
//   Benchmark prints it as a rate, read the number before `/s`).
// The Intel log comes from $FULLSLAM_INTEL_LOG (a sensor log written by
// `fullslam import carmen …intel-corrected.log.gz -o intel.log`, read with
// ReadSensorLogFile) or else is imported from ../shared/datasets (or
// $FULLSLAM_DATASETS); without either, BM_Intel is skipped with a message.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "fullslam/frontend/scan_matching.h"
#include "fullslam/io/dataset_import.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/sim/raycast.h"
#include "testing/datasets.h"

namespace {

using namespace fullslam;

using Points = std::vector<Eigen::Vector2d>;

void Polygon(const std::vector<Eigen::Vector2d>& corners, World2d* world) {
  for (std::size_t k = 0; k < corners.size(); ++k) {
    world->walls.push_back({corners[k], corners[(k + 1) % corners.size()], -1, -1});
  }
}

// A 14 m × 9 m hall with three square pillars.
World2d Hall() {
  World2d world;
  Polygon({{0, 0}, {14, 0}, {14, 9}, {0, 9}}, &world);
  Polygon({{4, 3}, {4.5, 3}, {4.5, 3.5}, {4, 3.5}}, &world);
  Polygon({{9, 6}, {9.6, 6}, {9.6, 6.6}, {9, 6.6}}, &world);
  Polygon({{11, 2}, {11.4, 2}, {11.4, 2.4}, {11, 2.4}}, &world);
  return world;
}

Points Scan361(const World2d& world, const Pose2& pose, std::mt19937_64* rng) {
  LaserOptions laser;
  laser.angle_min_rad = -kPi / 2;
  laser.beams = 361;
  laser.max_range = 30;
  LaserScanRecord scan = CastScan(world, pose, laser, 0.0);
  std::normal_distribution<double> noise(0.0, 0.02);
  for (double& r : scan.ranges) {
    if (LaserScanRecord::IsReturn(r)) r += noise(*rng);
  }
  return ScanToPoints(scan);
}

// Eleven poses along the hall, 0.4 m and 6° apart; scans from each.
struct RoomCase {
  std::vector<Pose2> poses;
  std::vector<Points> scans;
  Pose2 Truth(std::size_t from, std::size_t to) const { return poses[from].Between(poses[to]); }
};

const RoomCase& Room() {
  static const RoomCase room = [] {
    RoomCase r;
    std::mt19937_64 rng(7);
    const World2d hall = Hall();
    for (int k = 0; k <= 10; ++k) {
      r.poses.emplace_back(2.0 + 0.4 * k, 4.5 + 0.1 * std::sin(k), -0.3 + 0.1 * k);
      r.scans.push_back(Scan361(hall, r.poses.back(), &rng));
    }
    return r;
  }();
  return room;
}

IcpOptions Icp() {
  IcpOptions options;
  options.point_sigma = 0.02;
  return options;
}

// The `scans` scans before the last, in the frame of the one before it.
struct MapInputs {
  std::vector<Pose2> poses;
  std::vector<Points> points;
};

MapInputs LocalMap(const RoomCase& room, int scans) {
  MapInputs map;
  for (int k = 0; k < scans; ++k) {
    map.poses.push_back(room.Truth(9, static_cast<std::size_t>(9 - k)));
    map.points.push_back(room.scans[static_cast<std::size_t>(9 - k)]);
  }
  return map;
}

void BM_BuildReference(benchmark::State& state, int scans) {
  const MapInputs map = LocalMap(Room(), scans);
  for (auto _ : state) {
    const MatchReference reference = MatchReference::FromScans(map.poses, map.points);
    benchmark::DoNotOptimize(reference.num_normals());
  }
}

void BM_Icp(benchmark::State& state, int scans) {
  const RoomCase& room = Room();
  const MapInputs map = LocalMap(room, scans);
  const MatchReference reference = MatchReference::FromScans(map.poses, map.points);
  const Pose2 truth = room.Truth(9, 10);
  const Pose2 initial = truth.Plus(Eigen::Vector3d(0.08, -0.06, 0.05));
  ScanMatch match;
  for (auto _ : state) {
    match = MatchPointToLine(reference, room.scans[10], initial, Icp());
    benchmark::DoNotOptimize(match.relative);
  }
  const Eigen::Vector3d e = match.relative.Minus(truth);
  state.counters["ok"] = match.ok;
  state.counters["err_mm"] = 1e3 * e.head<2>().norm();
  state.counters["iterations"] = match.iterations;
  state.counters["reference_points"] = static_cast<double>(reference.size());
}

void BM_Correlative(benchmark::State& state) {
  const RoomCase& room = Room();
  const MatchReference reference(room.scans[9]);
  const Pose2 truth = room.Truth(9, 10);
  const Pose2 initial = truth.Plus(Eigen::Vector3d(1.6, -1.2, 25 * kPi / 180));
  CorrelativeOptions options;
  options.search_xy = 3.0;
  options.search_theta = 30 * kPi / 180;
  options.icp = Icp();
  ScanMatch match;
  for (auto _ : state) {
    match = MatchCorrelative(reference, room.scans[10], initial, options);
    benchmark::DoNotOptimize(match.relative);
  }
  const Eigen::Vector3d e = match.relative.Minus(truth);
  state.counters["ok"] = match.ok;
  state.counters["err_mm"] = 1e3 * e.head<2>().norm();
  state.counters["candidates"] = static_cast<double>(match.candidates);
}

BENCHMARK_CAPTURE(BM_BuildReference, scan361, 1)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BuildReference, localmap10, 10)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Icp, scan361, 1)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Icp, localmap10, 10)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Correlative)->Unit(benchmark::kMillisecond);

// ---------------------------------------------------------------------------
// The Intel log.

struct Pair {
  std::size_t from = 0, to = 0;  // Scan indices.
  Pose2 odometry;                // Increment between the two scans.
  Pose2 truth;                   // From the corrected poses.
};

struct IntelCase {
  std::string error;  // Why there is no data.
  std::vector<Points> scans;
  std::vector<MatchReference> references;
  std::vector<Pair> pairs;
  double period_s = 0.0;
};

// Pose increments composed between scans; the corrected pose of each scan.
void CollectPairs(const SensorLog& log, IntelCase* out) {
  Pose2 odometry, truth;
  std::vector<Pose2> truths;
  std::vector<double> times;
  for (const LogRecord& record : log.records) {
    if (const auto* o = std::get_if<OdometryRecord>(&record)) {
      odometry = odometry * o->increment;
    } else if (const auto* v = std::get_if<VelocityRecord>(&record)) {
      odometry = odometry * UnicycleIncrement(v->v, v->omega, v->dt_s);
    } else if (const auto* t = std::get_if<TruthRecord>(&record)) {
      truth = t->pose;
    } else if (const auto* s = std::get_if<LaserScanRecord>(&record)) {
      out->scans.push_back(ScanToPoints(*s));
      truths.push_back(truth);
      times.push_back(s->time_s);
      if (out->scans.size() > 1) {
        const std::size_t to = out->scans.size() - 1;
        out->pairs.push_back({to - 1, to, odometry, truths[to - 1].Between(truth)});
      }
      odometry = Pose2();
    }
  }
  if (times.size() > 1) {
    out->period_s = (times.back() - times.front()) / static_cast<double>(times.size() - 1);
  }
}

const IntelCase& Intel() {
  static const IntelCase intel = [] {
    IntelCase c;
    Result<SensorLog> log = Status::IoError("");
    if (const char* path = std::getenv("FULLSLAM_INTEL_LOG"); path != nullptr && *path != '\0') {
      log = ReadSensorLogFile(path);
    } else if (const std::string dir = testing::DatasetsDir(); !dir.empty()) {
      log = ImportCarmen(dir + "/laser2d/intel-corrected.log.gz", CarmenOptions(), nullptr);
    } else {
      c.error =
          "Intel log not found (set FULLSLAM_INTEL_LOG or FULLSLAM_DATASETS, or place the "
          "datasets at ../shared/datasets); skipping";
      return c;
    }
    if (!log.ok()) {
      c.error = "Intel log: " + log.status().ToString();
      return c;
    }
    CollectPairs(*log, &c);
    for (const Points& scan : c.scans) c.references.emplace_back(scan);
    if (c.pairs.empty()) c.error = "Intel log has fewer than two LASER records";
    return c;
  }();
  return intel;
}

struct Errors {
  std::vector<double> trans_cm, rot_deg;
  int failures = 0;
  void Add(const Pose2& estimate, const Pose2& truth) {
    const Eigen::Vector3d e = estimate.Minus(truth);
    trans_cm.push_back(100 * e.head<2>().norm());
    rot_deg.push_back(std::abs(e.z()) * 180 / kPi);
  }
  static double Mean(const std::vector<double>& v) {
    double sum = 0;
    for (double x : v) sum += x;
    return v.empty() ? 0.0 : sum / static_cast<double>(v.size());
  }
  static double Median(std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    return v[v.size() / 2];
  }
  void Report(benchmark::State& state, const std::string& prefix) const {
    state.counters[prefix + "trans_mean_cm"] = Mean(trans_cm);
    state.counters[prefix + "trans_median_cm"] = Median(trans_cm);
    state.counters[prefix + "rot_mean_deg"] = Mean(rot_deg);
    state.counters[prefix + "rot_median_deg"] = Median(rot_deg);
  }
};

CorrelativeOptions IntelCorrelative() {
  CorrelativeOptions options;
  options.search_xy = 3.0;
  options.search_theta = 30 * kPi / 180;
  return options;
}

ScanMatch MatchPair(const IntelCase& intel, const Pair& pair, bool correlative) {
  const MatchReference& reference = intel.references[pair.from];
  const Points& current = intel.scans[pair.to];
  return correlative ? MatchCorrelative(reference, current, pair.odometry, IntelCorrelative())
                     : MatchPointToLine(reference, current, pair.odometry, IcpOptions());
}

void BM_Intel(benchmark::State& state, bool correlative) {
  const IntelCase& intel = Intel();
  if (!intel.error.empty()) {
    state.SkipWithError(intel.error.c_str());
    return;
  }
  const std::size_t step = correlative ? 10 : 1;
  Errors matched, odometry;
  for (std::size_t k = 0; k < intel.pairs.size(); k += step) {
    const Pair& pair = intel.pairs[k];
    const ScanMatch match = MatchPair(intel, pair, correlative);
    odometry.Add(pair.odometry, pair.truth);
    if (match.ok) {
      matched.Add(match.relative, pair.truth);
    } else {
      ++matched.failures;
    }
  }
  std::size_t k = 0;
  for (auto _ : state) {
    const ScanMatch match = MatchPair(intel, intel.pairs[k], correlative);
    benchmark::DoNotOptimize(match.relative);
    k = (k + step) % intel.pairs.size();
  }
  matched.Report(state, "");
  odometry.Report(state, "odom_");
  state.counters["pairs"] = static_cast<double>(odometry.trans_cm.size());
  state.counters["failures"] = matched.failures;
  state.counters["period_ratio"] = benchmark::Counter(
      intel.period_s * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

BENCHMARK_CAPTURE(BM_Intel, icp, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Intel, correlative, true)->Unit(benchmark::kMillisecond);

void BM_BuildIntelReference(benchmark::State& state) {
  const IntelCase& intel = Intel();
  if (!intel.error.empty()) {
    state.SkipWithError(intel.error.c_str());
    return;
  }
  std::size_t k = 0;
  for (auto _ : state) {
    const MatchReference reference(intel.scans[k]);
    benchmark::DoNotOptimize(reference.num_normals());
    k = (k + 1) % intel.scans.size();
  }
}
BENCHMARK(BM_BuildIntelReference)->Unit(benchmark::kMillisecond);

}  // namespace
