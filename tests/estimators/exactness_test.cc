// The exactness tests of the online estimators (docs/estimators.md): on a
// linear-Gaussian world the Kalman filter (EkfSlam on LinearModel), the EIF
// and the UKF reproduce the full-SLAM posterior — the graph's mean and joint
// marginal — to 1e-9; on the nonlinear models the EIF is the EKF.
#include <memory>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Dense>

#include "estimators/linear_world.h"
#include "fullslam/backend/mapper.h"
#include "fullslam/ekf/ekf_slam.h"
#include "fullslam/estimators/eif_slam.h"
#include "fullslam/estimators/ukf_slam.h"
#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

constexpr Key kLandmarkBase = 1000;

// The full-SLAM posterior of the world: the final position and every seen
// landmark (in true-id order), mean and joint marginal.
struct Posterior {
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
};

Posterior GraphPosterior(const testing::LinearWorld& w) {
  Mapper mapper;
  EXPECT_TRUE(mapper.AddPoint2(0, w.start.head<2>()).ok());
  const Eigen::Matrix2d Q_inv = w.Q.topLeftCorner<2, 2>().inverse();
  EXPECT_TRUE(mapper
                  .AddFactor(Factor::PriorPoint2(
                      0, w.start.head<2>(), w.P0.topLeftCorner<2, 2>().inverse()))
                  .ok());
  std::vector<bool> seen(static_cast<std::size_t>(w.num_landmarks), false);
  for (std::size_t k = 1; k <= w.steps.size(); ++k) {
    const auto key = static_cast<Key>(k);
    const testing::LinearStep& s = w.steps[k - 1];
    const Eigen::Vector2d u = s.odometry.translation();
    EXPECT_TRUE(mapper.AddPoint2(key, mapper.Point2Estimate(key - 1).value() + u).ok());
    EXPECT_TRUE(mapper.AddFactor(Factor::BetweenPoint2(key - 1, key, u, Q_inv)).ok());
    for (std::size_t a = 0; a < s.seen.size(); ++a) {
      const auto j = static_cast<std::size_t>(s.seen[a]);
      const Key l = kLandmarkBase + static_cast<Key>(j);
      if (!seen[j]) {
        EXPECT_TRUE(mapper.AddPoint2(l, mapper.Point2Estimate(key).value() + s.z[a]).ok());
        seen[j] = true;
      }
      EXPECT_TRUE(mapper.AddFactor(Factor::BetweenPoint2(key, l, s.z[a], w.R.inverse())).ok());
    }
  }
  Mapper::Options options;
  options.solver.function_tolerance = 1e-15;
  Mapper solved = Mapper::FromGraph(mapper.graph(), options).value();
  EXPECT_TRUE(solved.Solve().ok());
  std::vector<Key> keys{static_cast<Key>(w.steps.size())};
  for (int j = 0; j < w.num_landmarks; ++j) {
    if (seen[static_cast<std::size_t>(j)]) keys.push_back(kLandmarkBase + static_cast<Key>(j));
  }
  Posterior p;
  p.mean.resize(2 * static_cast<Eigen::Index>(keys.size()));
  for (std::size_t k = 0; k < keys.size(); ++k) {
    p.mean.segment<2>(2 * static_cast<Eigen::Index>(k)) = solved.Point2Estimate(keys[k]).value();
  }
  p.covariance = solved.JointMarginal(keys).value();
  return p;
}

// The same quantities from an estimator: position, landmarks, and the joint
// covariance of position and landmarks (the cross blocks from the
// estimator's landmark joint and its pose marginal only where the
// interface offers them: position block, landmark joint).
Posterior FilterPosterior(const OnlineEstimator& f, const std::vector<int>& index) {
  std::vector<int> order;
  for (int i : index) {
    if (i >= 0) order.push_back(i);
  }
  const auto n = static_cast<Eigen::Index>(order.size());
  Posterior p;
  p.mean.resize(2 + 2 * n);
  p.mean.head<2>() = f.pose().translation();
  for (Eigen::Index k = 0; k < n; ++k) {
    p.mean.segment<2>(2 + 2 * k) = f.landmark(order[static_cast<std::size_t>(k)]);
  }
  p.covariance = Eigen::MatrixXd::Zero(2 + 2 * n, 2 + 2 * n);
  p.covariance.topLeftCorner<2, 2>() = f.pose_covariance().topLeftCorner<2, 2>();
  p.covariance.bottomRightCorner(2 * n, 2 * n) = f.JointLandmarkCovariance(order);
  return p;
}

void ExpectMatchesGraph(const Posterior& filter, const Posterior& graph, const char* name) {
  ASSERT_EQ(filter.mean.size(), graph.mean.size()) << name;
  const double mean_scale = graph.mean.cwiseAbs().maxCoeff();
  EXPECT_LT((filter.mean - graph.mean).cwiseAbs().maxCoeff(), 1e-9 * mean_scale) << name;
  // The interface gives no robot–landmark cross blocks; compare the rest.
  Eigen::MatrixXd graph_cov = graph.covariance;
  const auto n = graph_cov.rows() - 2;
  graph_cov.topRightCorner(2, n).setZero();
  graph_cov.bottomLeftCorner(n, 2).setZero();
  const double cov_scale = graph_cov.cwiseAbs().maxCoeff();
  EXPECT_LT((filter.covariance - graph_cov).cwiseAbs().maxCoeff(), 1e-9 * cov_scale)
      << name << "\nfilter\n"
      << filter.covariance << "\ngraph\n"
      << graph_cov;
}

TEST(Exactness, KalmanEifAndUkfAgreeWithTheFullSlamMarginalOnALinearWorld) {
  const testing::LinearWorld w = testing::MakeLinearWorld(30, 5, 3);
  const Posterior graph = GraphPosterior(w);
  const Pose2 start = Pose2::FromVector(w.start);
  EkfSlam::Options ekf_options;
  ekf_options.model = LinearModel();
  ekf_options.fej = false;
  UkfSlam::Options ukf_options;
  ukf_options.model = LinearModel();
  EifSlam::Options eif_options;
  eif_options.model = LinearModel();
  std::vector<std::unique_ptr<OnlineEstimator>> filters;
  filters.push_back(std::make_unique<EkfSlam>(start, w.P0, ekf_options));
  filters.push_back(std::make_unique<UkfSlam>(start, w.P0, ukf_options));
  filters.push_back(std::make_unique<EifSlam>(start, w.P0, eif_options));
  for (const auto& f : filters) {
    const std::vector<int> index = testing::RunLinearWorld(w, f.get());
    ExpectMatchesGraph(FilterPosterior(*f, index), graph, f->name());
  }
}

// On the nonlinear models the EIF linearises where the EKF (without first
// estimates) does, so the two are one filter in two forms.
TEST(Exactness, EifIsTheEkfOnTheRangeBearingModels) {
  EkfSlam::Options ekf_options;
  ekf_options.fej = false;
  const Eigen::Matrix3d P0 = Eigen::Vector3d(0.01, 0.02, 0.003).asDiagonal();
  EkfSlam ekf(Pose2(1, 2, 0.3), P0, ekf_options);
  EifSlam eif(Pose2(1, 2, 0.3), P0, EifSlam::Options());
  for (OnlineEstimator* f : std::vector<OnlineEstimator*>{&ekf, &eif}) {
    testing::DriveRangeBearing(f);
  }
  ASSERT_EQ(ekf.num_landmarks(), eif.num_landmarks());
  EXPECT_LT((ekf.pose().ToVector() - eif.pose().ToVector()).norm(), 1e-8);
  EXPECT_TRUE(testing::MatricesNear(eif.pose_covariance(), ekf.pose_covariance(), 1e-7));
  std::vector<int> all(static_cast<std::size_t>(ekf.num_landmarks()));
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  EXPECT_TRUE(testing::MatricesNear(
      eif.JointLandmarkCovariance(all), ekf.JointLandmarkCovariance(all), 1e-7));
  for (int i : all) EXPECT_LT((ekf.landmark(i) - eif.landmark(i)).norm(), 1e-8);
}

// The UKF on the nonlinear models: close to the EKF where the models are
// nearly linear over the uncertainty (a small P), not equal.
TEST(Exactness, UkfIsCloseToTheEkfWhereTheModelsAreNearlyLinear) {
  EkfSlam::Options ekf_options;
  ekf_options.fej = false;
  const Eigen::Matrix3d P0 = 1e-6 * Eigen::Matrix3d::Identity();
  EkfSlam ekf(Pose2(), P0, ekf_options);
  UkfSlam ukf(Pose2(), P0, UkfSlam::Options());
  const Eigen::Matrix2d R = Eigen::Vector2d(1e-4, 1e-6).asDiagonal();
  const Eigen::Matrix3d Q = Eigen::Vector3d(1e-5, 1e-5, 1e-6).asDiagonal();
  for (OnlineEstimator* f : std::vector<OnlineEstimator*>{&ekf, &ukf}) {
    f->AddLandmark(Eigen::Vector2d(5, 0.3), R);
    f->AddLandmark(Eigen::Vector2d(7, -0.5), R);
    for (int step = 0; step < 10; ++step) {
      f->PredictOdometry(Pose2(0.2, 0.0, 0.02), Q);
      f->UpdateBatch({0, 1},
                     {Eigen::Vector2d(5 - 0.19 * step, 0.3 - 0.03 * step),
                      Eigen::Vector2d(7 - 0.2 * step, -0.5 - 0.025 * step)},
                     {R, R});
    }
  }
  EXPECT_LT((ekf.pose().ToVector() - ukf.pose().ToVector()).norm(), 1e-4);
  EXPECT_TRUE(testing::MatricesNear(ukf.pose_covariance(), ekf.pose_covariance(), 1e-7));
  const Eigen::Matrix3d relative =
      ekf.pose_covariance().inverse() * ukf.pose_covariance() - Eigen::Matrix3d::Identity();
  EXPECT_LT(relative.cwiseAbs().maxCoeff(), 0.05);
}

}  // namespace
}  // namespace fullslam
