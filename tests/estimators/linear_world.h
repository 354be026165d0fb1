// A linear-Gaussian SLAM world for the estimators' exactness tests: robot
// positions x_{k+1} = x_k + u_k + w (the heading a random walk nothing
// observes), observations z = l − x + v (LinearModel in
// estimators/slam_model.h), a Gaussian prior on x_0. The graph over the
// positions (Point2 variables, BetweenPoint2 factors) is the exact
// full-SLAM posterior, so every exact filter's final robot position and
// landmarks must match its mean and joint marginal.
#ifndef FULLSLAM_TESTS_ESTIMATORS_LINEAR_WORLD_H_
#define FULLSLAM_TESTS_ESTIMATORS_LINEAR_WORLD_H_

#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "fullslam/estimators/online_estimator.h"
#include "fullslam/geometry/pose2.h"

namespace fullslam::testing {

struct LinearStep {
  Pose2 odometry;                  // Measured increment (θ: the random walk's).
  std::vector<int> seen;           // True landmark ids observed after it.
  std::vector<Eigen::Vector2d> z;  // Their observations.
};

struct LinearWorld {
  Eigen::Matrix3d Q, P0;
  Eigen::Matrix2d R;
  Eigen::Vector3d start;
  int num_landmarks = 0;
  std::vector<LinearStep> steps;
};

inline LinearWorld MakeLinearWorld(int steps, int num_landmarks, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  LinearWorld w;
  w.Q << 0.04, 0.01, 0, 0.01, 0.02, 0, 0, 0, 0.001;
  w.R << 0.09, -0.02, -0.02, 0.05;
  w.P0 = 0.01 * Eigen::Matrix3d::Identity();
  w.start = Eigen::Vector3d(0.1, -0.2, 0.0);
  w.num_landmarks = num_landmarks;
  std::vector<Eigen::Vector2d> l(static_cast<std::size_t>(num_landmarks));
  for (auto& p : l) p = Eigen::Vector2d(10 * n01(rng), 10 * n01(rng));
  const Eigen::Matrix3d LQ = w.Q.llt().matrixL();
  const Eigen::Matrix2d LR = w.R.llt().matrixL();
  Eigen::Vector2d x(0, 0);
  for (int k = 1; k <= steps; ++k) {
    const Eigen::Vector2d u(0.5 + 0.1 * n01(rng), 0.3 * n01(rng));
    x += u;
    const Eigen::Vector3d noise = LQ * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    LinearStep s;
    s.odometry = Pose2(u.x() + noise.x(), u.y() + noise.y(), 0.01 + noise.z());
    for (int j = 0; j < num_landmarks; ++j) {
      if ((k + j) % 3 != 0) continue;
      s.seen.push_back(j);
      s.z.push_back(l[static_cast<std::size_t>(j)] - x + LR * Eigen::Vector2d(n01(rng), n01(rng)));
    }
    w.steps.push_back(s);
  }
  return w;
}

// Drives an estimator through the world with known correspondences: a
// landmark enters on its first sighting, the others correct in one batch.
// Returns the estimator's index of each true landmark (−1: never seen).
inline std::vector<int> RunLinearWorld(const LinearWorld& w, OnlineEstimator* f) {
  std::vector<int> index(static_cast<std::size_t>(w.num_landmarks), -1);
  for (const LinearStep& s : w.steps) {
    f->PredictOdometry(s.odometry, w.Q);
    f->BeginScan();
    std::vector<int> landmarks;
    std::vector<Eigen::Vector2d> zs;
    std::vector<Eigen::Matrix2d> Rs;
    for (std::size_t a = 0; a < s.seen.size(); ++a) {
      const int i = index[static_cast<std::size_t>(s.seen[a])];
      if (i < 0) continue;
      landmarks.push_back(i);
      zs.push_back(s.z[a]);
      Rs.push_back(w.R);
    }
    f->UpdateBatch(landmarks, zs, Rs);
    for (std::size_t a = 0; a < s.seen.size(); ++a) {
      int& i = index[static_cast<std::size_t>(s.seen[a])];
      if (i < 0) i = f->AddLandmark(s.z[a], w.R);
    }
  }
  return index;
}

// A short run on the range–bearing models with known correspondences, an
// insertion and a removal: where two filters that linearise at the same
// points must agree.
inline void DriveRangeBearing(OnlineEstimator* f) {
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  const Eigen::Matrix3d Q = Eigen::Vector3d(1e-3, 5e-4, 1e-4).asDiagonal();
  f->AddLandmark(Eigen::Vector2d(5, 0.3), R);
  f->AddLandmark(Eigen::Vector2d(7, -0.5), R);
  f->AddLandmark(Eigen::Vector2d(4, 1.2), R);
  for (int step = 0; step < 20; ++step) {
    f->PredictOdometry(Pose2(0.3, 0.02, 0.05), Q);
    f->BeginScan();
    f->UpdateBatch({0, 2},
                   {Eigen::Vector2d(5 - 0.1 * step, 0.3 - 0.04 * step),
                    Eigen::Vector2d(4 - 0.1 * step, 1.2 - 0.05 * step)},
                   {R, R});
    if (step == 10) f->AddLandmark(Eigen::Vector2d(3, -1.0), R);
    if (step == 15) f->RemoveLandmark(1);
  }
}

}  // namespace fullslam::testing

#endif  // FULLSLAM_TESTS_ESTIMATORS_LINEAR_WORLD_H_
