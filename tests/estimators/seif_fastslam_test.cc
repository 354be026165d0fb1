// SEIF and FastSLAM 2.0 against their exact references (docs/estimators.md).
#include <map>
#include <memory>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Dense>

#include "estimators/linear_world.h"
#include "fullslam/ekf/ekf_slam.h"
#include "fullslam/estimators/eif_slam.h"
#include "fullslam/estimators/estimator_factory.h"
#include "fullslam/estimators/fastslam2.h"
#include "fullslam/estimators/seif_slam.h"
#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

std::vector<int> AllLandmarks(const OnlineEstimator& f) {
  std::vector<int> all(static_cast<std::size_t>(f.num_landmarks()));
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  return all;
}

// Without sparsification the SEIF's updates are the EIF's: the same Ω and ξ
// (linear world: they do not depend on the mean), and relaxation converges
// to the EIF's mean.
TEST(Seif, WithoutSparsificationItsInformationIsTheEifs) {
  const testing::LinearWorld w = testing::MakeLinearWorld(30, 6, 5);
  const Pose2 start = Pose2::FromVector(w.start);
  SeifSlam::Options seif_options;
  seif_options.model = LinearModel();
  seif_options.max_active_landmarks = 0;
  EifSlam::Options eif_options;
  eif_options.model = LinearModel();
  SeifSlam seif(start, w.P0, seif_options);
  EifSlam eif(start, w.P0, eif_options);
  testing::RunLinearWorld(w, &seif);
  testing::RunLinearWorld(w, &eif);
  EXPECT_TRUE(testing::MatricesNear(seif.information_matrix(), eif.information_matrix(), 1e-9));
  EXPECT_TRUE(testing::MatricesNear(seif.information_vector(), eif.information_vector(), 1e-9));
  seif.Relax(2000);
  EXPECT_LT((seif.pose().ToVector() - eif.pose().ToVector()).norm(), 1e-9);
  for (int i : AllLandmarks(eif)) EXPECT_LT((seif.landmark(i) - eif.landmark(i)).norm(), 1e-9);
}

// On the nonlinear models, without sparsification and with exact recovery,
// the SEIF linearises where the EIF does: one filter.
TEST(Seif, WithoutSparsificationAndExactRecoveryItIsTheEifOnRangeBearing) {
  SeifSlam::Options seif_options;
  seif_options.max_active_landmarks = 0;
  seif_options.exact_recovery = true;
  const Eigen::Matrix3d P0 = Eigen::Vector3d(0.01, 0.02, 0.003).asDiagonal();
  SeifSlam seif(Pose2(1, 2, 0.3), P0, seif_options);
  EifSlam eif(Pose2(1, 2, 0.3), P0, EifSlam::Options());
  for (OnlineEstimator* f : std::vector<OnlineEstimator*>{&seif, &eif}) {
    testing::DriveRangeBearing(f);
  }
  EXPECT_TRUE(testing::MatricesNear(seif.information_matrix(), eif.information_matrix(), 1e-8));
  EXPECT_LT((seif.pose().ToVector() - eif.pose().ToVector()).norm(), 1e-9);
  EXPECT_TRUE(testing::MatricesNear(seif.pose_covariance(), eif.pose_covariance(), 1e-9));
  EXPECT_TRUE(testing::MatricesNear(seif.JointLandmarkCovariance(AllLandmarks(eif)),
                                    eif.JointLandmarkCovariance(AllLandmarks(eif)),
                                    1e-9));
}

// Sparsification bounds the robot's links and removes exactly the
// deactivated ones; μ stays the fixed point of the new (Ω̃, ξ̃).
TEST(Seif, SparsificationBoundsTheActiveLandmarks) {
  const testing::LinearWorld w = testing::MakeLinearWorld(40, 12, 7);
  SeifSlam::Options o;
  o.model = LinearModel();
  o.max_active_landmarks = 3;
  SeifSlam seif(Pose2::FromVector(w.start), w.P0, o);
  testing::RunLinearWorld(w, &seif);
  EXPECT_LE(seif.active().size(), 3u);
  const Eigen::MatrixXd Omega = seif.information_matrix();
  int linked = 0;
  for (int j = 0; j < seif.num_landmarks(); ++j) {
    if (!Omega.block(0, 3 + 2 * j, 3, 2).isZero(0.0)) ++linked;
  }
  EXPECT_LE(linked, 3);
  // Still a valid information matrix, and its mean close to the relaxed one.
  Eigen::LLT<Eigen::MatrixXd> llt(Omega);
  ASSERT_EQ(llt.info(), Eigen::Success);
  seif.Relax(3000);
  const Eigen::VectorXd mean = llt.solve(seif.information_vector());
  EXPECT_LT((mean.head<2>() - seif.pose().translation()).norm(), 1e-8);
}

// FastSLAM 2.0 with known association on a short linear run: with many
// particles its mixture mean is the Kalman filter's. The tolerance is a few
// standard errors of a 3000-particle estimate (the posterior's σ ≈ 0.1–0.3 m
// over a 10-step run gives ≈ 0.01 m): 0.03 m.
TEST(FastSlam2, ManyParticlesConvergeToTheKalmanFiltersMean) {
  const testing::LinearWorld w = testing::MakeLinearWorld(10, 4, 11);
  const Pose2 start = Pose2::FromVector(w.start);
  EkfSlam::Options ekf_options;
  ekf_options.model = LinearModel();
  EkfSlam kf(start, w.P0, ekf_options);
  FastSlam2::Options o;
  o.model = LinearModel();
  o.particles = 3000;
  o.seed = 4;
  FastSlam2 fs(start, w.P0, o);
  testing::RunLinearWorld(w, &kf);
  testing::RunLinearWorld(w, &fs);
  EXPECT_LT((fs.pose().translation() - kf.pose().translation()).norm(), 0.03);
  for (int i : AllLandmarks(kf)) EXPECT_LT((fs.landmark(i) - kf.landmark(i)).norm(), 0.03) << i;
  // Its covariance is the KF's within the sampling error too (20%).
  const Eigen::Matrix2d ratio = kf.pose_covariance().topLeftCorner<2, 2>().inverse() *
                                fs.pose_covariance().topLeftCorner<2, 2>();
  EXPECT_NEAR(ratio.trace() / 2, 1.0, 0.2);
}

TEST(FastSlam2, IsDeterministicForASeedAndSharesItsMaps) {
  const testing::LinearWorld w = testing::MakeLinearWorld(40, 30, 2);
  FastSlam2::Options o;
  o.model = LinearModel();
  o.particles = 50;
  FastSlam2 a(Pose2::FromVector(w.start), w.P0, o), b(Pose2::FromVector(w.start), w.P0, o);
  testing::RunLinearWorld(w, &a);
  testing::RunLinearWorld(w, &b);
  EXPECT_EQ(a.pose().ToVector(), b.pose().ToVector());
  EXPECT_EQ(a.landmark(3), b.landmark(3));
  EXPECT_GT(a.resamplings(), 0);
  // 50 particles × 30 landmarks unshared would be 50 × (2·32 − 1) nodes;
  // how much is shared depends on the resampling history, which rounding
  // changes between compilers (gcc -O3: under half; clang -O1 with the
  // sanitizers: 2164 of 3150), so the bound is three quarters.
  EXPECT_LT(a.CountMapNodes(), 50 * 63 * 3 / 4);
}

// Per-particle data association on the linear world: no true ids given, each
// particle matches or starts landmarks itself; the most likely particle's
// decisions must follow the true landmarks.
TEST(FastSlam2, PerParticleAssociationFollowsTheTrueLandmarks) {
  // 20 landmarks drawn from N(0, 10² I): a few pairs a gate apart.
  const testing::LinearWorld w = testing::MakeLinearWorld(40, 20, 2);
  FastSlam2::Options o;
  o.unmapped_density = 0.01;
  o.model = LinearModel();
  o.particles = 50;
  o.per_particle_association = true;
  FastSlam2 fs(Pose2::FromVector(w.start), w.P0, o);
  ASSERT_TRUE(fs.AssociatesItself());
  std::map<int, int> true_of;  // Estimator index → the true id that started it.
  int right = 0, total = 0, orphans = 0;
  for (const testing::LinearStep& s : w.steps) {
    fs.PredictOdometry(s.odometry, w.Q);
    fs.BeginScan();
    const std::vector<Eigen::Matrix2d> Rs(s.z.size(), w.R);
    const std::vector<std::vector<int>> candidates(s.z.size(), AllLandmarks(fs));
    const auto own = fs.CorrectAssociating(s.z, Rs, candidates, 100);
    ASSERT_EQ(own.new_landmarks.size(), own.created_by.size());
    for (std::size_t k = 0; k < own.new_landmarks.size(); ++k) {
      true_of[own.new_landmarks[k]] = s.seen[static_cast<std::size_t>(own.created_by[k])];
    }
    for (std::size_t a = 0; a < s.z.size(); ++a) {
      ASSERT_GE(own.landmark[a], 0);
      if (own.created[a]) continue;
      ++total;
      right += true_of.at(own.landmark[a]) == s.seen[a] ? 1 : 0;
    }
    orphans += static_cast<int>(own.orphaned.size());
    for (auto it = own.orphaned.rbegin(); it != own.orphaned.rend(); ++it) {
      // Shift the bookkeeping as RemoveLandmark shifts the indices.
      std::map<int, int> shifted;
      for (const auto& [index, id] : true_of) {
        if (index != *it) shifted[index > *it ? index - 1 : index] = id;
      }
      true_of.swap(shifted);
      fs.RemoveLandmark(*it);
    }
  }
  EXPECT_GT(total, 200);
  EXPECT_GE(right, total * 98 / 100) << right << " of " << total;
  // Every true landmark, and a few duplicates started where the gate was
  // wide (measured: 23).
  EXPECT_LE(fs.num_landmarks(), 25);
  EXPECT_GE(fs.num_landmarks(), 20);
  EXPECT_TRUE(fs.IsFinite());
  // Some landmarks were lost at resampling (measured: 7 in 15 resamplings);
  // once they are removed, every landmark left is held by some particle:
  // finite moments.
  EXPECT_GT(fs.resamplings(), 0);
  EXPECT_GT(orphans, 0);
  for (int i = 0; i < fs.num_landmarks(); ++i) {
    EXPECT_TRUE(fs.landmark(i).allFinite()) << i;
    EXPECT_TRUE(fs.landmark_covariance(i).allFinite()) << i;
  }
}

// Within one scan a particle gives a landmark to one observation only; an
// observation outside every gate starts a landmark.
TEST(FastSlam2, PerParticleAssociationIsExclusiveAndStartsTheUnmatched) {
  FastSlam2::Options o;
  o.model = LinearModel();
  o.particles = 20;
  o.per_particle_association = true;
  const Eigen::Matrix2d R = 0.01 * Eigen::Matrix2d::Identity();
  FastSlam2 fs(Pose2(), 1e-6 * Eigen::Matrix3d::Identity(), o);
  const std::vector<Eigen::Vector2d> first{{5, 0}, {0, 5}};
  auto own = fs.CorrectAssociating(first, {R, R}, {{}, {}}, 100);
  EXPECT_EQ(own.landmark, (std::vector<int>{0, 1}));
  EXPECT_EQ(own.created, (std::vector<bool>{true, true}));
  // Two sightings of landmark 0, one of 1, one far from both.
  const std::vector<Eigen::Vector2d> second{{5.01, 0}, {4.99, 0}, {0, 5}, {-20, 0}};
  const std::vector<int> both{0, 1};
  own = fs.CorrectAssociating(second, {R, R, R, R}, {both, both, both, both}, 100);
  EXPECT_EQ(own.landmark[0], 0);
  EXPECT_TRUE(own.created[1]) << "landmark 0 is taken by the first sighting";
  EXPECT_EQ(own.landmark[2], 1);
  EXPECT_TRUE(own.created[3]);
  EXPECT_EQ(fs.num_landmarks(), 4);
  // The per-scan limit drops what it cannot start.
  own = fs.CorrectAssociating({{30, 30}, {-30, 30}}, {R, R}, {{}, {}}, 1);
  EXPECT_EQ(own.new_landmarks.size(), 1u);
  EXPECT_EQ(own.landmark[1], -1);
}

TEST(EstimatorFactory, UnknownNamesListTheValidOnes) {
  const auto bad = EstimatorKindFromString("kalman");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message(),
            "unknown estimator 'kalman'; expected one of ekf, ukf, eif, seif, fastslam2");
  for (EstimatorKind k : AllEstimatorKinds()) {
    EXPECT_EQ(EstimatorKindFromString(ToString(k)).value(), k);
    EstimatorOptions o;
    o.kind = k;
    EXPECT_STREQ(MakeEstimator(o, Pose2(), Eigen::Matrix3d::Identity())->name(), ToString(k));
  }
}

}  // namespace
}  // namespace fullslam
