#include "fullslam/ekf/ekf_slam.h"

#include <cmath>
#include <vector>

#include <Eigen/Eigenvalues>

#include <gtest/gtest.h>

#include "fullslam/geometry/range_bearing.h"
#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

const Eigen::Matrix2d kR = Eigen::Vector2d(0.01, 1e-4).asDiagonal();

EkfSlam TwoLandmarkFilter(bool fej) {
  EkfSlam::Options o;
  o.fej = fej;
  EkfSlam ekf(Pose2(), 1e-6 * Eigen::Matrix3d::Identity(), o);
  ekf.AddLandmark(Eigen::Vector2d(5, 0.3), kR);
  ekf.AddLandmark(Eigen::Vector2d(7, -0.5), kR);
  ekf.AddLandmark(Eigen::Vector2d(4, 1.2), kR);
  return ekf;
}

TEST(EkfSlam, PredictionTouchesOnlyTheRobotBlocks) {
  EkfSlam ekf = TwoLandmarkFilter(false);
  const Eigen::MatrixXd before = ekf.covariance();
  ekf.PredictOdometry(Pose2(1, 0.1, 0.05), 0.01 * Eigen::Matrix3d::Identity());
  const Eigen::MatrixXd after = ekf.covariance();
  EXPECT_TRUE(after.bottomRightCorner(6, 6) == before.bottomRightCorner(6, 6));
  EXPECT_FALSE(after.topLeftCorner(3, 3) == before.topLeftCorner(3, 3));
}

TEST(EkfSlam, InsertionCovarianceIsTheInverseModelsPropagation) {
  EkfSlam::Options o;
  Eigen::Matrix3d P0;
  P0 << 0.04, 0.01, 0.002, 0.01, 0.09, -0.003, 0.002, -0.003, 0.01;
  EkfSlam ekf(Pose2(1, 2, 0.5), P0, o);
  const Eigen::Vector2d z(6, -0.4);
  const int i = ekf.AddLandmark(z, kR);
  Eigen::Matrix<double, 2, 3> G_x;
  Eigen::Matrix2d G_z;
  const Eigen::Vector2d l = InverseRangeBearing(Pose2(1, 2, 0.5), z, &G_x, &G_z);
  EXPECT_TRUE(ekf.landmark(i).isApprox(l, 1e-14));
  EXPECT_TRUE(ekf.landmark_covariance(i).isApprox(
      G_x * P0 * G_x.transpose() + G_z * kR * G_z.transpose(), 1e-12));
  EXPECT_TRUE(ekf.covariance().block(3, 0, 2, 3).isApprox(G_x * P0, 1e-12));
}

TEST(EkfSlam, CovarianceStaysExactlySymmetric) {
  EkfSlam ekf = TwoLandmarkFilter(false);
  for (int step = 0; step < 200; ++step) {
    ekf.PredictOdometry(Pose2(0.1, 0.0, 0.01), Eigen::Vector3d(1e-4, 1e-4, 1e-5).asDiagonal());
    ekf.BeginScan();
    for (int l = 0; l < 3; ++l) {
      const Eigen::Vector2d z =
          ObserveRangeBearing(ekf.pose(), ekf.landmark(l)) + Eigen::Vector2d(0.01, -0.001);
      if (step % 2 == 0) {
        ekf.Update(l, z, kR);
      } else {
        ekf.UpdateBatch({l}, {z}, {kR});
      }
    }
  }
  EXPECT_EQ(ekf.Asymmetry(), 0.0);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(ekf.covariance());
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
}

TEST(EkfSlam, BatchesOfEveryWidthKeepTheCovarianceExactlySymmetric) {
  // Five landmarks, batches of 1 to 5: the downdate's passes of four, two
  // and one columns of U (k = 2 … 10), and every split between them.
  EkfSlam ekf = TwoLandmarkFilter(false);
  ekf.AddLandmark(Eigen::Vector2d(6, 2.0), kR);
  ekf.AddLandmark(Eigen::Vector2d(3, -1.5), kR);
  for (int step = 0; step < 100; ++step) {
    ekf.PredictOdometry(Pose2(0.05, 0.0, 0.01), Eigen::Vector3d(1e-4, 1e-4, 1e-5).asDiagonal());
    ekf.BeginScan();
    const int width = 1 + step % 5;
    std::vector<int> landmarks;
    std::vector<Eigen::Vector2d> z;
    for (int k = 0; k < width; ++k) {
      const int l = (step + k) % 5;
      landmarks.push_back(l);
      z.push_back(ObserveRangeBearing(ekf.pose(), ekf.landmark(l)) + Eigen::Vector2d(0.01, -0.002));
    }
    ekf.UpdateBatch(landmarks, z, std::vector<Eigen::Matrix2d>(landmarks.size(), kR));
    ASSERT_EQ(ekf.Asymmetry(), 0.0) << "step " << step << ", " << width << " landmarks";
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(ekf.covariance());
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
}

TEST(EkfSlam, WithFirstEstimatesSequentialAndBatchUpdatesAgree) {
  // FEJ fixes the linearisation points, so one joint update and m single
  // updates give the same covariance; the means differ only by the second-
  // order terms of h between the sequential estimates.
  EkfSlam a = TwoLandmarkFilter(true), b = TwoLandmarkFilter(true);
  for (EkfSlam* f : {&a, &b}) {
    f->PredictOdometry(Pose2(0.5, 0.1, 0.1), Eigen::Vector3d(0.01, 0.01, 0.001).asDiagonal());
    f->BeginScan();
  }
  const std::vector<Eigen::Vector2d> z = {{5.1, 0.25}, {6.6, -0.55}, {3.8, 1.1}};
  for (int l = 0; l < 3; ++l) a.Update(l, z[static_cast<std::size_t>(l)], kR);
  b.UpdateBatch({0, 1, 2}, z, {kR, kR, kR});
  EXPECT_TRUE(testing::MatricesNear(a.covariance(), b.covariance(), 1e-12));
  EXPECT_TRUE(testing::MatricesNear(a.state(), b.state(), 1e-3));
}

TEST(EkfSlam, LandmarkUncertaintyShrinksMonotonicallyAndLandmarksBecomeCorrelated) {
  // Dissanayake et al. (2001): the determinant of any landmark-covariance
  // sub-matrix never grows as observations are made, and in the limit the
  // landmarks are fully correlated (their relative map is known exactly).
  EkfSlam::Options o;
  EkfSlam ekf(Pose2(), Eigen::Vector3d(1e-2, 1e-2, 1e-5).asDiagonal(), o);
  ekf.AddLandmark(Eigen::Vector2d(5, 0.3), kR);
  ekf.AddLandmark(Eigen::Vector2d(6, -0.4), kR);
  auto dets = [&] {
    const Eigen::MatrixXd P = ekf.covariance();
    return std::array<double, 3>{P.block(3, 3, 2, 2).determinant(),
                                 P.block(5, 5, 2, 2).determinant(),
                                 P.block(3, 3, 4, 4).determinant()};
  };
  auto correlation = [&] {
    const Eigen::MatrixXd P = ekf.covariance();
    return std::min(P(3, 5) / std::sqrt(P(3, 3) * P(5, 5)), P(4, 6) / std::sqrt(P(4, 4) * P(6, 6)));
  };
  auto previous = dets();
  double early_correlation = 0;
  for (int step = 0; step < 500; ++step) {
    if (step == 50) early_correlation = correlation();
    ekf.PredictOdometry(Pose2(0, 0, 0), Eigen::Vector3d(1e-3, 1e-3, 1e-6).asDiagonal());
    ekf.BeginScan();
    for (int l = 0; l < 2; ++l) ekf.Update(l, ObserveRangeBearing(ekf.pose(), ekf.landmark(l)), kR);
    const auto now = dets();
    for (int k = 0; k < 3; ++k) {
      EXPECT_LE(now[static_cast<std::size_t>(k)],
                previous[static_cast<std::size_t>(k)] * (1 + 1e-9))
          << "step " << step << " block " << k;
    }
    previous = now;
  }
  // The correlation climbs towards 1 (the limit is reached as 1/n).
  EXPECT_GT(correlation(), early_correlation);
  EXPECT_GT(correlation(), 0.95);
}

TEST(EkfSlam, RemoveLandmarkDropsItsRowsAndColumns) {
  EkfSlam ekf = TwoLandmarkFilter(false);
  ekf.PredictOdometry(Pose2(0.5, 0, 0.1), 0.01 * Eigen::Matrix3d::Identity());
  const Eigen::MatrixXd P = ekf.covariance();
  const Eigen::VectorXd x = ekf.state();
  ekf.RemoveLandmark(1);
  ASSERT_EQ(ekf.num_landmarks(), 2);
  std::vector<int> keep = {0, 1, 2, 3, 4, 7, 8};
  for (std::size_t i = 0; i < keep.size(); ++i) {
    EXPECT_EQ(ekf.state()[static_cast<Eigen::Index>(i)], x[keep[i]]);
    for (std::size_t j = 0; j < keep.size(); ++j) {
      EXPECT_EQ(ekf.covariance()(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)),
                P(keep[i], keep[j]));
    }
  }
}

// The textbook EKF on the full state with dense matrices: P ← F P Fᵀ + G Q Gᵀ,
// K = P Hᵀ S⁻¹, P ← (I − K H) P. The filter stores half of P and never forms
// H; it must agree with this to rounding.
struct DenseEkf {
  Eigen::VectorXd x;
  Eigen::MatrixXd P;
  void Predict(const Pose2& u, const Eigen::Matrix3d& Q) {
    Pose2::Jacobian F_R, G_u;
    const Pose2 next = Pose2(x[0], x[1], x[2]).Compose(u, &F_R, &G_u);
    const auto n = x.size();
    Eigen::MatrixXd F = Eigen::MatrixXd::Identity(n, n), G = Eigen::MatrixXd::Zero(n, 3);
    F.topLeftCorner<3, 3>() = F_R;
    G.topRows<3>() = G_u;
    x.head<3>() = next.ToVector();
    P = F * P * F.transpose() + G * Q * G.transpose();
  }
  void Update(int landmark, const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
    const int l = 3 + 2 * landmark;
    Eigen::Matrix<double, 2, 3> H_R;
    Eigen::Matrix2d H_L;
    const Pose2 robot(x[0], x[1], x[2]);
    const Eigen::Vector2d h = ObserveRangeBearing(robot, x.segment<2>(l), &H_R, &H_L);
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2, x.size());
    H.leftCols<3>() = H_R;
    H.middleCols<2>(l) = H_L;
    const Eigen::Matrix2d S = H * P * H.transpose() + R;
    const Eigen::MatrixXd K = P * H.transpose() * S.inverse();
    x += K * Eigen::Vector2d(z.x() - h.x(), WrapAngle(z.y() - h.y()));
    x[2] = WrapAngle(x[2]);
    P = (Eigen::MatrixXd::Identity(x.size(), x.size()) - K * H) * P;
  }
};

TEST(EkfSlam, HalfStoredCovarianceEqualsTheDenseTextbookFilter) {
  EkfSlam ekf = TwoLandmarkFilter(false);
  DenseEkf dense{ekf.state(), ekf.covariance()};
  const Eigen::Matrix3d Q = Eigen::Vector3d(0.01, 0.02, 0.003).asDiagonal();
  for (int step = 0; step < 20; ++step) {
    const Pose2 u(0.3, 0.05 * std::sin(step), 0.1);
    ekf.PredictOdometry(u, Q);
    dense.Predict(u, Q);
    ekf.BeginScan();
    // Landmarks observed in varying order, so blocks above and below the
    // diagonal are both read.
    for (int l : {(step + 2) % 3, step % 3}) {
      const Eigen::Vector2d z =
          ObserveRangeBearing(ekf.pose(), ekf.landmark(l)) + Eigen::Vector2d(0.02, -0.01);
      ekf.Update(l, z, kR);
      dense.Update(l, z, kR);
    }
    ASSERT_TRUE(testing::MatricesNear(ekf.covariance(), dense.P, 1e-12)) << "step " << step;
    ASSERT_TRUE(testing::MatricesNear(ekf.state(), dense.x, 1e-12)) << "step " << step;
  }
  EXPECT_TRUE(ekf.covariance().isApprox(ekf.covariance().transpose(), 0.0));
}

TEST(EkfSlam, GrowsPastItsInitialCapacity) {
  EkfSlam ekf(Pose2(), 1e-6 * Eigen::Matrix3d::Identity(), EkfSlam::Options());
  for (int i = 0; i < 300; ++i) ekf.AddLandmark(Eigen::Vector2d(5 + 0.01 * i, 0.001 * i), kR);
  EXPECT_EQ(ekf.num_landmarks(), 300);
  EXPECT_NEAR(ekf.landmark(0).x(), 5.0, 1e-12);
  EXPECT_EQ(ekf.Asymmetry(), 0.0);
}

}  // namespace
}  // namespace fullslam
