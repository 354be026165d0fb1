// Landmark extraction time per scan, against the scan period.
//
// BM_Extract/<method>/<source>: one extractor over every scan of a run,
// cycling; reports the time per scan and, as the counter `period_ratio`, the
// scan period divided by it (how many times faster than the laser the
// extractor keeps up). Sources: simulated scans of the worlds each extractor
// is made for (0.5° beams over the full circle, 15–20 m; a scan every 0.5 s),
// and the real Intel and CSAIL CARMEN logs (180 and 361 beams over 180°)
// when ../shared/datasets (or $FULLSLAM_DATASETS) is there — their scan
// period is the logs' own (a corrected log keeps one scan per graph node; a
// SICK LMS scans at 75 Hz, 13 ms, reported as `lms_ratio`).
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "fullslam/frontend/extraction.h"
#include "fullslam/io/dataset_import.h"
#include "fullslam/sim/simulator.h"
#include "testing/datasets.h"

namespace {

using namespace fullslam;

using testing::DatasetsDir;

struct Scans {
  std::vector<LaserScanRecord> scans;
  double period_s = 0.0;
};

Scans FromLog(const SensorLog& log) {
  Scans out;
  for (const auto& r : log.records) {
    if (const auto* s = std::get_if<LaserScanRecord>(&r)) out.scans.push_back(*s);
  }
  if (out.scans.size() > 1) {
    out.period_s = (out.scans.back().time_s - out.scans.front().time_s) /
                   static_cast<double>(out.scans.size() - 1);
  }
  return out;
}

Scans Simulated(WorldType world) {
  Simulator::Options o;
  o.world = world;
  o.steps = 200;
  o.seed = 3;
  o.scans = true;
  o.max_range = world == WorldType::kVictoria ? 20 : 15;
  auto log = Simulator(o).Run();
  return log.ok() ? FromLog(*log) : Scans{};
}

Scans Carmen(const std::string& name) {
  const std::string dir = DatasetsDir();
  if (dir.empty()) return {};
  auto log = ImportCarmen(dir + "/laser2d/" + name, CarmenOptions(), nullptr);
  return log.ok() ? FromLog(*log) : Scans{};
}

void Run(benchmark::State& state, ExtractionMethod method, const Scans& data) {
  if (data.scans.empty()) {
    state.SkipWithError("no scans (datasets not found?)");
    return;
  }
  ExtractorOptions options;
  options.method = method;
  std::size_t i = 0, found = 0;
  for (auto _ : state) {
    const ScanRecord scan = ExtractObservations(data.scans[i], options);
    found += scan.observations.size();
    benchmark::DoNotOptimize(scan.observations.data());
    i = (i + 1) % data.scans.size();
  }
  const double iterations = static_cast<double>(state.iterations());
  state.counters["landmarks_per_scan"] = static_cast<double>(found) / iterations;
  // Scans per second of the laser over scans per second extracted.
  state.counters["period_ratio"] =
      benchmark::Counter(data.period_s * iterations, benchmark::Counter::kIsRate);
  state.counters["lms_ratio"] =
      benchmark::Counter(0.01333 * iterations, benchmark::Counter::kIsRate);
}

void BM_ExtractSimulated(benchmark::State& state, ExtractionMethod method, WorldType world) {
  static const Scans uniform = Simulated(WorldType::kUniform);
  static const Scans victoria = Simulated(WorldType::kVictoria);
  static const Scans manhattan = Simulated(WorldType::kManhattan);
  Run(state,
      method,
      world == WorldType::kUniform    ? uniform
      : world == WorldType::kVictoria ? victoria
                                      : manhattan);
}

void BM_ExtractCarmen(benchmark::State& state, ExtractionMethod method, bool intel) {
  static const Scans intel_scans = Carmen("intel-corrected.log.gz");
  static const Scans csail_scans = Carmen("csail-corrected.log.gz");
  Run(state, method, intel ? intel_scans : csail_scans);
}

BENCHMARK_CAPTURE(BM_ExtractSimulated,
                  spike / uniform,
                  ExtractionMethod::kSpike,
                  WorldType::kUniform);
BENCHMARK_CAPTURE(BM_ExtractSimulated,
                  trees / victoria,
                  ExtractionMethod::kTrees,
                  WorldType::kVictoria);
BENCHMARK_CAPTURE(BM_ExtractSimulated,
                  lines / manhattan,
                  ExtractionMethod::kLines,
                  WorldType::kManhattan);
BENCHMARK_CAPTURE(BM_ExtractCarmen, spike / intel, ExtractionMethod::kSpike, true);
BENCHMARK_CAPTURE(BM_ExtractCarmen, trees / intel, ExtractionMethod::kTrees, true);
BENCHMARK_CAPTURE(BM_ExtractCarmen, lines / intel, ExtractionMethod::kLines, true);
BENCHMARK_CAPTURE(BM_ExtractCarmen, lines / csail, ExtractionMethod::kLines, false);

}  // namespace
