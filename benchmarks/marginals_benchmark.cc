// Marginal covariances on M3500 (3500 poses, 5453 edges) at its optimum:
// every pose's marginal from one selected inverse (Optimizer::Marginals,
// the path Mapper shares), one pose's, and — for the order of magnitude —
// one Gauss–Newton iteration (build, Jacobians, one CHOLMOD factorisation).
// Each skips with a message when the shared datasets are not there.
//
//   build/benchmarks/fullslam_benchmarks --benchmark_filter=Marginals
#include <benchmark/benchmark.h>

#include <optional>
#include <string>
#include <vector>

#include "fullslam/backend/mapper.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/io/graph_io.h"
#include "testing/datasets.h"

namespace {

using namespace fullslam;

// M3500 solved once, shared by the benchmarks below.
const Graph* SolvedM3500() {
  static const std::optional<Graph> graph = []() -> std::optional<Graph> {
    const std::string dir = testing::DatasetsDir();
    if (dir.empty()) return std::nullopt;
    auto doc = ReadGraphFile(dir + "/pose2d/carlone_via_cpl-slam/M3500.g2o");
    if (!doc.ok()) return std::nullopt;
    Graph g = doc->graph;
    if (!Optimizer().Optimize(&g).ok()) return std::nullopt;
    return g;
  }();
  return graph ? &*graph : nullptr;
}

// Skips with a message when M3500 is not available.
bool HaveM3500(benchmark::State& state) {
  if (SolvedM3500() != nullptr) return true;
  state.SkipWithError("M3500 not found (set FULLSLAM_DATASETS or place ../shared/datasets)");
  return false;
}

std::vector<Key> AllIds(const Graph& g) {
  std::vector<Key> ids;
  for (const auto& v : g.variables()) ids.push_back(v.id);
  return ids;
}

void BM_MarginalsAllPoses(benchmark::State& state) {
  if (!HaveM3500(state)) return;
  const Graph& g = *SolvedM3500();
  const std::vector<Key> ids = AllIds(g);
  const Optimizer optimizer;
  for (auto _ : state) {
    auto marginals = optimizer.Marginals(g, ids);
    if (!marginals.ok()) state.SkipWithError(marginals.status().message().c_str());
    benchmark::DoNotOptimize(marginals);
  }
  state.counters["poses"] = static_cast<double>(ids.size());
}

void BM_MarginalsMapperAllPoses(benchmark::State& state) {
  if (!HaveM3500(state)) return;
  auto mapper = Mapper::FromGraph(*SolvedM3500(), Mapper::Options());
  if (!mapper.ok()) {
    state.SkipWithError(mapper.status().message().c_str());
    return;
  }
  const std::vector<Key> ids = AllIds(mapper->graph());
  for (auto _ : state) {
    auto marginals = mapper->Marginals(ids);
    if (!marginals.ok()) state.SkipWithError(marginals.status().message().c_str());
    benchmark::DoNotOptimize(marginals);
  }
}

void BM_MarginalsOnePose(benchmark::State& state) {
  if (!HaveM3500(state)) return;
  const Graph& g = *SolvedM3500();
  const Optimizer optimizer;
  for (auto _ : state) {
    auto marginal = optimizer.Marginals(g, {1750});
    benchmark::DoNotOptimize(marginal);
  }
}

void BM_MarginalsOneGaussNewtonIteration(benchmark::State& state) {
  if (!HaveM3500(state)) return;
  Optimizer::Options options;
  options.max_iterations = 1;
  options.function_tolerance = 0.0;
  options.gradient_tolerance = 0.0;
  const Optimizer optimizer(options);
  for (auto _ : state) {
    state.PauseTiming();
    Graph g = *SolvedM3500();
    state.ResumeTiming();
    benchmark::DoNotOptimize(optimizer.Optimize(&g));
  }
}

BENCHMARK(BM_MarginalsAllPoses)->Name("BM_MarginalsAllPoses/M3500")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MarginalsMapperAllPoses)
    ->Name("BM_MarginalsMapperAllPoses/M3500")
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MarginalsOnePose)->Name("BM_MarginalsOnePose/M3500")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MarginalsOneGaussNewtonIteration)
    ->Name("BM_MarginalsOneGaussNewtonIteration/M3500")
    ->Unit(benchmark::kMillisecond);

}  // namespace
