// Per-step cost of each online estimator against the number of landmarks.
//
// BM_Step/<estimator>/N: one step on a map of N landmarks — a motion
// prediction, then one scan correcting two landmarks (known association) —
// so the figure is what a filter pays per step once its map has grown.
// The growth exponent is the slope of log(time) over log(N); docs/
// estimators.md fits it from --benchmark_format=json. The EIF stops at 400
// landmarks: its exact recovery is O(n³) per scan (seconds at 1600).
#include <benchmark/benchmark.h>

#include <cmath>
#include <memory>

#include "fullslam/estimators/estimator_factory.h"
#include "fullslam/geometry/range_bearing.h"

namespace {

using fullslam::EstimatorKind;
using fullslam::Pose2;

std::unique_ptr<fullslam::OnlineEstimator> MakeMap(EstimatorKind kind, int landmarks) {
  fullslam::EstimatorOptions o;
  o.kind = kind;
  o.fastslam2.particles = 100;
  auto f = fullslam::MakeEstimator(o, Pose2(), 1e-4 * Eigen::Matrix3d::Identity());
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  for (int i = 0; i < landmarks; ++i) {
    const double a = 2 * fullslam::kPi * i / landmarks;
    f->BeginScan();
    f->AddLandmark(Eigen::Vector2d(5.0 + (i % 7), a), R);
  }
  return f;
}

void BM_Step(benchmark::State& state, EstimatorKind kind) {
  const int n = static_cast<int>(state.range(0));
  auto f = MakeMap(kind, n);
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  const Eigen::Matrix3d Q = Eigen::Vector3d(1e-6, 1e-6, 1e-7).asDiagonal();
  int landmark = 0;
  for (auto _ : state) {
    f->PredictOdometry(Pose2(0.0, 0.0, 0.0), Q);
    f->BeginScan();
    const int a = landmark, b = (landmark + 1) % n;
    const Eigen::Vector2d za = fullslam::ObserveRangeBearing(f->pose(), f->landmark(a));
    const Eigen::Vector2d zb = fullslam::ObserveRangeBearing(f->pose(), f->landmark(b));
    f->UpdateBatch({a, b}, {za + Eigen::Vector2d(1e-3, -1e-4), zb}, {R, R});
    landmark = (landmark + 7) % n;
    benchmark::ClobberMemory();
  }
  state.counters["landmarks"] = n;
}

void Sizes(benchmark::internal::Benchmark* b, int largest) {
  for (int n : {50, 100, 200, 400, 800, 1600}) {
    if (n <= largest) b->Arg(n);
  }
  b->Unit(benchmark::kMicrosecond);
}

BENCHMARK_CAPTURE(BM_Step, ekf, EstimatorKind::kEkf)->Apply([](auto* b) { Sizes(b, 1600); });
BENCHMARK_CAPTURE(BM_Step, ukf, EstimatorKind::kUkf)->Apply([](auto* b) { Sizes(b, 1600); });
BENCHMARK_CAPTURE(BM_Step, eif, EstimatorKind::kEif)->Apply([](auto* b) { Sizes(b, 400); });
BENCHMARK_CAPTURE(BM_Step, seif, EstimatorKind::kSeif)->Apply([](auto* b) { Sizes(b, 1600); });
BENCHMARK_CAPTURE(BM_Step, fastslam2, EstimatorKind::kFastSlam2)->Apply([](auto* b) {
  Sizes(b, 1600);
});

}  // namespace
