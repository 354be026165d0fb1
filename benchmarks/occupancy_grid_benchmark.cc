// Occupancy grids of the real CARMEN logs at their corrected poses.
//
// BM_OccupancyGrid/<log>: BuildOccupancyGrid over every LASER scan of the
// Intel (910 scans of 180 beams) or CSAIL (406 of 361) corrected log at the
// TRUTH pose logged with it, 5 cm cells, the default options; counters: the
// scans, the grid's cells and the time per scan. BM_OccupancyMapPng/<log>:
// the PNG preview of that grid with the trajectory (deflate included).
// Both skip when ../shared/datasets (or $FULLSLAM_DATASETS) is absent.
#include <benchmark/benchmark.h>

#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "fullslam/io/dataset_import.h"
#include "fullslam/report/occupancy_grid.h"
#include "testing/datasets.h"

namespace {

using namespace fullslam;

struct CorrectedLog {
  SensorLog log;
  std::vector<PosedScan> scans;  // Into `log`.
  std::vector<Pose2> trajectory;
};

// The log's LASER scans at its TRUTH poses (logged at the same times).
std::unique_ptr<CorrectedLog> Load(const std::string& name) {
  const std::string dir = testing::DatasetsDir();
  if (dir.empty()) return nullptr;
  auto log = ImportCarmen(dir + "/laser2d/" + name, CarmenOptions(), nullptr);
  if (!log.ok()) return nullptr;
  auto out = std::make_unique<CorrectedLog>(CorrectedLog{*std::move(log), {}, {}});
  std::vector<TimedPose> truth;
  for (const auto& r : out->log.records) {
    if (const auto* t = std::get_if<TruthRecord>(&r)) {
      truth.push_back(TimedPose2d(t->time_s, t->pose.x(), t->pose.y(), t->pose.theta()));
      out->trajectory.push_back(t->pose);
    }
  }
  auto placed = PlaceLaserScans(out->log, truth);
  if (!placed.ok()) return nullptr;
  out->scans = placed->scans;
  return out;
}

const CorrectedLog* Data(bool intel) {
  static const std::unique_ptr<CorrectedLog> kIntel = Load("intel-corrected.log.gz");
  static const std::unique_ptr<CorrectedLog> kCsail = Load("csail-corrected.log.gz");
  return intel ? kIntel.get() : kCsail.get();
}

void BM_OccupancyGrid(benchmark::State& state, bool intel) {
  const CorrectedLog* data = Data(intel);
  if (data == nullptr || data->scans.empty()) {
    state.SkipWithError("no scans (datasets not found?)");
    return;
  }
  std::size_t cells = 0;
  for (auto _ : state) {
    auto grid = BuildOccupancyGrid(data->scans, OccupancyGridOptions());
    if (!grid.ok()) {
      state.SkipWithError(grid.status().message().c_str());
      return;
    }
    cells = grid->log_odds.size();
    benchmark::DoNotOptimize(grid->log_odds.data());
  }
  const auto scans = static_cast<double>(data->scans.size());
  state.counters["scans"] = scans;
  state.counters["cells"] = static_cast<double>(cells);
  state.counters["per_scan"] =
      benchmark::Counter(scans * static_cast<double>(state.iterations()),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

void BM_OccupancyMapPng(benchmark::State& state, bool intel) {
  const CorrectedLog* data = Data(intel);
  if (data == nullptr || data->scans.empty()) {
    state.SkipWithError("no scans (datasets not found?)");
    return;
  }
  auto grid = BuildOccupancyGrid(data->scans, OccupancyGridOptions());
  if (!grid.ok()) {
    state.SkipWithError(grid.status().message().c_str());
    return;
  }
  std::size_t bytes = 0;
  for (auto _ : state) {
    std::ostringstream out;
    if (!WriteMapPng(*grid, data->trajectory, out).ok()) {
      state.SkipWithError("WriteMapPng failed");
      return;
    }
    bytes = out.str().size();
  }
  state.counters["png_bytes"] = static_cast<double>(bytes);
}

BENCHMARK_CAPTURE(BM_OccupancyGrid, intel, true)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_OccupancyGrid, csail, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_OccupancyMapPng, intel, true)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_OccupancyMapPng, csail, false)->Unit(benchmark::kMillisecond);

}  // namespace
