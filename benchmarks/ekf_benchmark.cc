// EKF-SLAM correction cost against the state size.
//
// BM_EkfUpdate/N: one range–bearing correction on a state of N landmarks
// (the O(n²) step: W = P Hᵀ, then the symmetric rank-2 downdate of P).
// BM_StreamingFloor/N: the memory-bound floor for the same update — one
// plain pass that reads and writes every element of the same n×n block of P
// once (P ← P − a bᵀ with two precomputed vectors, vectorised by Eigen).
// The ratio of the two is how far the filter is from the memory bandwidth.
// The filter stores only the block lower triangle of P (ekf_slam.h), so it
// streams half the bytes the floor does; its GBps counter still counts the
// whole matrix (the rate of an equivalent full-matrix update).
#include <benchmark/benchmark.h>

#include <cmath>

#include "fullslam/ekf/ekf_slam.h"
#include "fullslam/geometry/range_bearing.h"

namespace {

using fullslam::EkfSlam;
using fullslam::Pose2;

EkfSlam MakeFilter(int landmarks) {
  EkfSlam ekf(Pose2(), 1e-4 * Eigen::Matrix3d::Identity(), EkfSlam::Options());
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  for (int i = 0; i < landmarks; ++i) {
    const double a = 2 * fullslam::kPi * i / landmarks;
    ekf.AddLandmark(Eigen::Vector2d(5.0 + (i % 7), a), R);
  }
  return ekf;
}

void BM_EkfUpdate(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  EkfSlam ekf = MakeFilter(n);
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  int landmark = 0;
  for (auto _ : state) {
    const Eigen::Vector2d z = fullslam::ObserveRangeBearing(ekf.pose(), ekf.landmark(landmark));
    ekf.Update(landmark, z + Eigen::Vector2d(1e-3, -1e-4), R);
    landmark = (landmark + 7) % n;
    benchmark::ClobberMemory();
  }
  const double dim = 3 + 2.0 * n;
  state.counters["dim"] = dim;
  state.counters["P_MiB"] = dim * dim * 8 / (1 << 20);
  state.counters["GBps"] =
      benchmark::Counter(2 * dim * dim * 8 * static_cast<double>(state.iterations()),
                         benchmark::Counter::kIsRate,
                         benchmark::Counter::kIs1000);
}

void BM_StreamingFloor(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Eigen::Index dim = 3 + 2 * n;
  Eigen::MatrixXd P = Eigen::MatrixXd::Identity(dim, dim);
  const Eigen::VectorXd a = Eigen::VectorXd::Constant(dim, 1e-9);
  const Eigen::VectorXd b = Eigen::VectorXd::Constant(dim, 1e-9);
  for (auto _ : state) {
    for (Eigen::Index j = 0; j < dim; ++j) P.col(j) -= a * b[j];
    benchmark::DoNotOptimize(P.data());
    benchmark::ClobberMemory();
  }
  state.counters["dim"] = static_cast<double>(dim);
  state.counters["GBps"] = benchmark::Counter(
      2.0 * static_cast<double>(dim * dim) * 8 * static_cast<double>(state.iterations()),
      benchmark::Counter::kIsRate,
      benchmark::Counter::kIs1000);
}

void Sizes(benchmark::internal::Benchmark* b) {
  for (int n : {50, 100, 200, 400, 800, 1600}) b->Arg(n);
  b->Unit(benchmark::kMicrosecond);
}
BENCHMARK(BM_EkfUpdate)->Apply(Sizes);
BENCHMARK(BM_StreamingFloor)->Apply(Sizes);

}  // namespace

BENCHMARK_MAIN();
