#include "fullslam/backend/mapper.h"

#include <cmath>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Dense>

#include "fullslam/geometry/range_bearing.h"
#include "fullslam/graph/factor_errors.h"
#include "testing/factor_jacobian_check.h"
#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

using ::testing::HasSubstr;

constexpr Key kLandmarkBase = 1000;

// A square path of `n` poses with noisy odometry, four landmarks seen by
// range–bearing, and a loop closure from the last pose back to the first.
struct LoopProblem {
  std::vector<Pose2> truth;
  std::vector<Eigen::Vector2d> landmarks{{2, 2}, {-1, 3}, {5, -1}, {3, 6}};
  Eigen::Matrix3d odometry_information = Eigen::Vector3d(100, 100, 400).asDiagonal();
  Eigen::Matrix2d rb_information = Eigen::Vector2d(25, 900).asDiagonal();
  Eigen::Matrix3d loop_information = Eigen::Vector3d(50, 50, 200).asDiagonal();
};

LoopProblem MakeLoop(int n) {
  LoopProblem p;
  Pose2 x;
  for (int i = 0; i < n; ++i) {
    p.truth.push_back(x);
    const bool turn = (i + 1) % (n / 4) == 0;
    x = x * Pose2(1.0, 0.0, turn ? M_PI / 2 : 0.0);
  }
  return p;
}

// Feeds the loop into `mapper`; returns the loop closure's factor id.
FactorId Feed(const LoopProblem& p, Mapper* mapper, unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> odo(0.0, 0.1), head(0.0, 0.05), range(0.0, 0.2),
      bearing(0.0, 0.033);
  EXPECT_TRUE(mapper->AddPose(0, p.truth[0]).ok());
  for (std::size_t i = 0; i < p.truth.size(); ++i) {
    if (i > 0) {
      const Pose2 d = p.truth[i - 1].Between(p.truth[i]);
      const Pose2 z(d.x() + odo(rng), d.y() + odo(rng), d.theta() + head(rng));
      auto r = mapper->AddOdometry(
          static_cast<Key>(i - 1), static_cast<Key>(i), z, p.odometry_information);
      EXPECT_TRUE(r.ok()) << r.status().ToString();
    }
    for (std::size_t j = 0; j < p.landmarks.size(); ++j) {
      const Eigen::Vector2d z = ObserveRangeBearing(p.truth[i], p.landmarks[j]);
      if (z[0] > 4.5) continue;
      auto r = mapper->AddRangeBearing(static_cast<Key>(i),
                                       kLandmarkBase + static_cast<Key>(j),
                                       z[0] + range(rng),
                                       z[1] + bearing(rng),
                                       p.rb_information);
      EXPECT_TRUE(r.ok()) << r.status().ToString();
    }
  }
  const Key last = static_cast<Key>(p.truth.size() - 1);
  auto loop =
      mapper->AddLoopClosure(last, 0, p.truth.back().Between(p.truth[0]), p.loop_information);
  EXPECT_TRUE(loop.ok());
  return loop.value();
}

double MaxPoseDifference(const Graph& a, const Graph& b) {
  double worst = 0.0;
  for (const auto& v : a.variables()) {
    const Variable& w = b.variable(v.id);
    for (int d = 0; d < AmbientSize(v.type); ++d) {
      worst = std::max(
          worst,
          std::abs(v.value[static_cast<std::size_t>(d)] - w.value[static_cast<std::size_t>(d)]));
    }
  }
  return worst;
}

TEST(Mapper, SolvesLikeTheOptimizerOnTheSameGraph) {
  const LoopProblem p = MakeLoop(20);
  Mapper mapper;
  Feed(p, &mapper);
  Graph before = mapper.graph();
  const Optimizer::Summary s = mapper.Solve();
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  EXPECT_LT(s.final_chi2, s.initial_chi2);
  EXPECT_EQ(s.gauge, std::vector<Key>{0});
  const Optimizer::Summary reference = Optimizer().Optimize(&before);
  ASSERT_TRUE(reference.ok());
  EXPECT_NEAR(s.final_chi2, reference.final_chi2, 1e-9 * reference.final_chi2);
  EXPECT_LT(MaxPoseDifference(mapper.graph(), before), 1e-7);
}

TEST(Mapper, KeptProblemAndRebuiltProblemAgreeAcrossIncrementalSolves) {
  const LoopProblem p = MakeLoop(24);
  Mapper::Options kept, rebuilt;
  kept.solve_every = rebuilt.solve_every = 5;
  rebuilt.keep_problem = false;
  Mapper a(kept), b(rebuilt);
  Feed(p, &a);
  Feed(p, &b);
  EXPECT_EQ(a.solves().size(), 4U);  // After poses 5, 10, 15, 20 (before 6, 11, 16, 21).
  ASSERT_EQ(a.solves().size(), b.solves().size());
  ASSERT_TRUE(a.Solve().ok());
  ASSERT_TRUE(b.Solve().ok());
  for (std::size_t k = 0; k < a.solves().size(); ++k) {
    EXPECT_NEAR(a.solves()[k].final_chi2,
                b.solves()[k].final_chi2,
                1e-7 * (1.0 + b.solves()[k].final_chi2));
  }
  EXPECT_LT(MaxPoseDifference(a.graph(), b.graph()), 1e-7);
}

TEST(Mapper, NewPosesChainOffTheOptimisedEstimate) {
  const LoopProblem p = MakeLoop(20);
  Mapper mapper;
  Feed(p, &mapper);
  ASSERT_TRUE(mapper.Solve().ok());
  const Pose2 last = mapper.Pose2Estimate(19).value();
  const Pose2 z(1.0, 0.0, 0.1);
  ASSERT_TRUE(mapper.AddOdometry(19, 20, z, p.odometry_information).ok());
  const Pose2 added = mapper.Pose2Estimate(20).value();
  const Pose2 expected = last * z;
  EXPECT_NEAR(added.x(), expected.x(), 1e-12);
  EXPECT_NEAR(added.y(), expected.y(), 1e-12);
  EXPECT_NEAR(added.theta(), expected.theta(), 1e-12);
}

TEST(Mapper, AGivenInitialPoseIsWhereANewPoseStarts) {
  const LoopProblem p = MakeLoop(20);
  Mapper mapper;
  Feed(p, &mapper);
  const Pose2 z(1.0, 0.0, 0.1), initial(3.0, -2.0, 0.5);
  ASSERT_TRUE(mapper.AddOdometry(19, 20, z, p.odometry_information, initial).ok());
  const Pose2 added = mapper.Pose2Estimate(20).value();
  EXPECT_EQ(added.x(), initial.x());
  EXPECT_EQ(added.y(), initial.y());
  EXPECT_EQ(added.theta(), initial.theta());
  // An existing pose keeps its estimate; a non-finite start is refused.
  ASSERT_TRUE(mapper.AddOdometry(19, 20, z, p.odometry_information, Pose2()).ok());
  EXPECT_EQ(mapper.Pose2Estimate(20).value().x(), initial.x());
  const std::size_t factors = mapper.graph().factors().size();
  EXPECT_FALSE(mapper.AddOdometry(20, 21, z, p.odometry_information, Pose2(NAN, 0.0, 0.0)).ok());
  EXPECT_EQ(mapper.graph().factors().size(), factors);
  EXPECT_FALSE(mapper.Pose2Estimate(21).ok());
}

TEST(Mapper, DisablingAFactorEqualsSolvingWithoutIt) {
  const LoopProblem p = MakeLoop(20);
  Optimizer::Options tight;
  tight.function_tolerance = 1e-14;
  Mapper::Options options;
  options.solver = tight;
  Mapper mapper(options);
  const FactorId loop = Feed(p, &mapper);
  ASSERT_TRUE(mapper.Solve().ok());
  const Graph with_loop = mapper.graph();
  ASSERT_TRUE(mapper.SetFactorEnabled(loop, false).ok());
  ASSERT_TRUE(mapper.Solve().ok());
  // Reference: the same graph without the loop closure, solved from scratch.
  Graph without = with_loop;
  without.mutable_factors()[loop].enabled = false;
  ASSERT_TRUE(Optimizer(tight).Optimize(&without).ok());
  EXPECT_LT(MaxPoseDifference(mapper.graph(), without), 1e-6);
  // Back on: the loop's solution again.
  ASSERT_TRUE(mapper.SetFactorEnabled(loop, true).ok());
  ASSERT_TRUE(mapper.Solve().ok());
  EXPECT_LT(MaxPoseDifference(mapper.graph(), with_loop), 1e-6);
  // Removed for good.
  ASSERT_TRUE(mapper.RemoveFactor(loop).ok());
  EXPECT_FALSE(mapper.graph().factors()[loop].enabled);
  EXPECT_THAT(mapper.SetFactorEnabled(loop, true).message(), HasSubstr("removed"));
  EXPECT_THAT(mapper.SetFactorEnabled(9999, true).message(), HasSubstr("does not exist"));
}

TEST(Mapper, RejectsBadInputAndChangesNothing) {
  Mapper mapper;
  ASSERT_TRUE(mapper.AddPose(0, Pose2()).ok());
  const Eigen::Matrix3d info = Eigen::Matrix3d::Identity();
  EXPECT_THAT(mapper.AddPose(0, Pose2()).message(), HasSubstr("duplicate"));
  EXPECT_THAT(mapper.AddOdometry(5, 6, Pose2(1, 0, 0), info).status().message(),
              HasSubstr("unknown"));
  EXPECT_THAT(mapper.AddOdometry(0, 1, Pose2(1, 0, 0), -info).status().message(),
              HasSubstr("positive definite"));
  EXPECT_FALSE(mapper.graph().HasVariable(1));  // The failed odometry added nothing.
  EXPECT_THAT(mapper.AddPoint2(7, Eigen::Vector2d(NAN, 0)).message(), HasSubstr("non-finite"));
  ASSERT_TRUE(mapper.AddPoint2(7, Eigen::Vector2d(1, 0)).ok());
  EXPECT_THAT(mapper.AddLoopClosure(0, 7, Pose2(), info).status().message(),
              HasSubstr("another type"));
  EXPECT_THAT(mapper.Pose2Estimate(7).status().message(), HasSubstr("not a"));
  EXPECT_THAT(mapper.Marginal(7).status().message(), HasSubstr("no enabled factor"));
  EXPECT_EQ(mapper.graph().factors().size(), 0U);
  EXPECT_EQ(mapper.graph().variables().size(), 2U);
}

// The dense reference: whitened residuals of every enabled factor,
// differentiated numerically in the tangent of every free variable;
// Σ = (JᵀJ)⁻¹.
Eigen::MatrixXd DenseCovariance(const Graph& graph,
                                const std::vector<Key>& free,
                                std::vector<int>* offsets) {
  int n = 0;
  for (Key id : free) {
    offsets->push_back(n);
    n += TangentSize(graph.variable(id).type);
  }
  auto residuals = [&](const Eigen::VectorXd& delta) {
    Graph g = graph;
    for (std::size_t k = 0; k < free.size(); ++k) {
      Variable* v = g.FindMutableVariable(free[k]);
      for (int d = 0; d < TangentSize(v->type); ++d) {
        v->value[static_cast<std::size_t>(d)] += delta[(*offsets)[k] + d];
      }
    }
    std::vector<double> r;
    for (const Factor& f : g.factors()) {
      if (!f.enabled) continue;
      Eigen::LLT<Eigen::MatrixXd> llt(f.Information());
      const Eigen::MatrixXd u = llt.matrixU();
      const Eigen::VectorXd e = u * FactorError(f, g);
      r.insert(r.end(), e.data(), e.data() + e.size());
    }
    return Eigen::VectorXd(
        Eigen::Map<Eigen::VectorXd>(r.data(), static_cast<Eigen::Index>(r.size())));
  };
  const Eigen::MatrixXd J = testing::NumericJacobian(residuals, n);
  return (J.transpose() * J).inverse();
}

TEST(Mapper, CovariancesMatchADenseReference) {
  const LoopProblem p = MakeLoop(12);
  Mapper mapper;
  Feed(p, &mapper);
  ASSERT_TRUE(mapper.Solve().ok());
  std::vector<Key> free;
  for (const auto& v : mapper.graph().variables()) {
    if (v.id != 0) free.push_back(v.id);
  }
  std::vector<int> offsets;
  const Eigen::MatrixXd dense = DenseCovariance(mapper.graph(), free, &offsets);
  auto block = [&](std::size_t a, std::size_t b) {
    return Eigen::MatrixXd(dense.block(offsets[a],
                                       offsets[b],
                                       TangentSize(mapper.graph().variable(free[a]).type),
                                       TangentSize(mapper.graph().variable(free[b]).type)));
  };
  // Marginals of a pose and a landmark.
  const auto pose5 =
      static_cast<std::size_t>(std::find(free.begin(), free.end(), 5) - free.begin());
  const auto lm =
      static_cast<std::size_t>(std::find(free.begin(), free.end(), kLandmarkBase) - free.begin());
  const auto marginal = mapper.Marginal(5);
  ASSERT_TRUE(marginal.ok()) << marginal.status().ToString();
  EXPECT_TRUE(testing::MatricesNear(marginal.value(), block(pose5, pose5), 1e-6));
  const auto marginals = mapper.Marginals({5, kLandmarkBase});
  ASSERT_TRUE(marginals.ok());
  EXPECT_TRUE(testing::MatricesNear(marginals.value()[1], block(lm, lm), 1e-6));
  // A joint covariance, with its cross blocks.
  const auto joint = mapper.JointMarginal({kLandmarkBase, 5});
  ASSERT_TRUE(joint.ok());
  ASSERT_EQ(joint.value().rows(), 5);
  EXPECT_TRUE(testing::MatricesNear(joint.value().block(0, 0, 2, 2), block(lm, lm), 1e-6));
  EXPECT_TRUE(testing::MatricesNear(joint.value().block(0, 2, 2, 3), block(lm, pose5), 1e-6));
  EXPECT_TRUE(testing::MatricesNear(joint.value().block(2, 0, 3, 2), block(pose5, lm), 1e-6));
  // The gauge pose is held: zero covariance.
  EXPECT_EQ(mapper.Marginal(0).value().norm(), 0.0);
}

TEST(Mapper, BetweenPoint2FactorHasCorrectJacobians) {
  Graph g;
  ASSERT_TRUE(g.AddVariable(Variable::FromPoint2(1, Eigen::Vector2d(0.3, -1))).ok());
  ASSERT_TRUE(g.AddVariable(Variable::FromPoint2(2, Eigen::Vector2d(2, 4))).ok());
  Eigen::Matrix2d info;
  info << 3, 0.5, 0.5, 2;
  g.AddFactor(Factor::BetweenPoint2(1, 2, Eigen::Vector2d(1, 1), info));
  EXPECT_TRUE(testing::JacobiansMatchNumeric(g.factors()[0], g));
  const Eigen::VectorXd e = FactorError(g.factors()[0], g);
  EXPECT_NEAR(e[0], 0.7, 1e-15);
  EXPECT_NEAR(e[1], 4.0, 1e-15);
}

// Linear-Gaussian equivalence. Robot positions x_k ∈ R², x_{k+1} = x_k + u_k
// + w, landmark-position measurements z = l − x + v, a Gaussian prior on x_0:
// the Kalman filter's final (x_N, l) mean and covariance are the full-SLAM
// solution's and its joint marginal covariance.
TEST(Mapper, KalmanFilterAndFullSlamAgreeOnALinearGaussianProblem) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n01(0.0, 1.0);
  const int steps = 30, num_landmarks = 5;
  const Eigen::Matrix2d Q = (Eigen::Matrix2d() << 0.04, 0.01, 0.01, 0.02).finished();
  const Eigen::Matrix2d R = (Eigen::Matrix2d() << 0.09, -0.02, -0.02, 0.05).finished();
  const Eigen::Matrix2d P0 = 0.01 * Eigen::Matrix2d::Identity();
  std::vector<Eigen::Vector2d> l(num_landmarks);
  for (auto& p : l) p = Eigen::Vector2d(10 * n01(rng), 10 * n01(rng));

  // Kalman filter over [x, l_0 … l_{m−1}] (landmarks appended when first seen).
  Eigen::VectorXd mu = Eigen::Vector2d(0.1, -0.2);
  Eigen::MatrixXd P = P0;
  std::vector<int> slot(num_landmarks, -1);

  Mapper mapper;
  ASSERT_TRUE(mapper.AddPoint2(0, mu.head<2>()).ok());
  ASSERT_TRUE(mapper.AddFactor(Factor::PriorPoint2(0, mu.head<2>(), P0.inverse())).ok());
  Eigen::Vector2d x_true(0, 0);
  for (int k = 1; k <= steps; ++k) {
    const Eigen::Vector2d u(0.5 + 0.1 * n01(rng), 0.3 * n01(rng));
    x_true += u;
    const Eigen::Vector2d u_measured = u + Q.llt().matrixL() * Eigen::Vector2d(n01(rng), n01(rng));
    mu.head<2>() += u_measured;
    P.topLeftCorner<2, 2>() += Q;
    ASSERT_TRUE(mapper.AddPoint2(k, mapper.Point2Estimate(k - 1).value() + u_measured).ok());
    ASSERT_TRUE(mapper.AddFactor(Factor::BetweenPoint2(k - 1, k, u_measured, Q.inverse())).ok());
    for (int j = 0; j < num_landmarks; ++j) {
      if ((k + j) % 3 != 0) continue;
      const Eigen::Vector2d z = l[static_cast<std::size_t>(j)] - x_true +
                                R.llt().matrixL() * Eigen::Vector2d(n01(rng), n01(rng));
      if (slot[static_cast<std::size_t>(j)] < 0) {
        // Insertion: l = x + z, exact for a linear model.
        const auto n = mu.size();
        slot[static_cast<std::size_t>(j)] = static_cast<int>(n);
        mu.conservativeResize(n + 2);
        mu.tail<2>() = mu.head<2>() + z;
        Eigen::MatrixXd Pn = Eigen::MatrixXd::Zero(n + 2, n + 2);
        Pn.topLeftCorner(n, n) = P;
        Pn.block(n, 0, 2, n) = P.topRows(2);
        Pn.block(0, n, n, 2) = P.leftCols(2);
        Pn.block(n, n, 2, 2) = P.topLeftCorner<2, 2>() + R;
        P = Pn;
        ASSERT_TRUE(mapper.AddPoint2(kLandmarkBase + j, mapper.Point2Estimate(k).value() + z).ok());
      } else {
        const int s = slot[static_cast<std::size_t>(j)];
        Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2, mu.size());
        H.leftCols(2) = -Eigen::Matrix2d::Identity();
        H.block(0, s, 2, 2) = Eigen::Matrix2d::Identity();
        const Eigen::Vector2d innovation = z - H * mu;
        const Eigen::Matrix2d S = H * P * H.transpose() + R;
        const Eigen::MatrixXd K = P * H.transpose() * S.inverse();
        mu += K * innovation;
        const Eigen::MatrixXd IKH = Eigen::MatrixXd::Identity(mu.size(), mu.size()) - K * H;
        P = IKH * P * IKH.transpose() + K * R * K.transpose();  // Joseph form.
      }
      ASSERT_TRUE(
          mapper.AddFactor(Factor::BetweenPoint2(k, kLandmarkBase + j, z, R.inverse())).ok());
    }
    // The filter's state keeps only the current position: x_k replaces x_{k−1}.
  }
  Optimizer::Options tight;
  tight.function_tolerance = 1e-15;
  Mapper::Options options;
  options.solver = tight;
  Mapper solved = Mapper::FromGraph(mapper.graph(), options).value();
  const Optimizer::Summary s = solved.Solve();
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  EXPECT_TRUE(s.gauge.empty());  // The prior anchors the graph.

  std::vector<Key> keys{steps};
  std::vector<int> order;
  for (int j = 0; j < num_landmarks; ++j) {
    if (slot[static_cast<std::size_t>(j)] >= 0) {
      keys.push_back(kLandmarkBase + j);
      order.push_back(slot[static_cast<std::size_t>(j)]);
    }
  }
  Eigen::VectorXd graph_mean(2 * static_cast<Eigen::Index>(keys.size()));
  graph_mean.head<2>() = solved.Point2Estimate(steps).value();
  Eigen::VectorXd kf_mean(graph_mean.size());
  kf_mean.head<2>() = mu.head<2>();
  std::vector<int> kf_index{0};
  for (std::size_t k = 1; k < keys.size(); ++k) {
    graph_mean.segment<2>(2 * static_cast<Eigen::Index>(k)) =
        solved.Point2Estimate(keys[k]).value();
    kf_mean.segment<2>(2 * static_cast<Eigen::Index>(k)) = mu.segment<2>(order[k - 1]);
    kf_index.push_back(order[k - 1]);
  }
  const double mean_scale = kf_mean.cwiseAbs().maxCoeff();
  EXPECT_LT((graph_mean - kf_mean).cwiseAbs().maxCoeff(), 1e-9 * mean_scale);

  const Eigen::MatrixXd graph_cov = solved.JointMarginal(keys).value();
  Eigen::MatrixXd kf_cov(graph_cov.rows(), graph_cov.cols());
  for (std::size_t a = 0; a < keys.size(); ++a) {
    for (std::size_t b = 0; b < keys.size(); ++b) {
      kf_cov.block<2, 2>(2 * static_cast<Eigen::Index>(a), 2 * static_cast<Eigen::Index>(b)) =
          P.block<2, 2>(kf_index[a], kf_index[b]);
    }
  }
  const double cov_scale = kf_cov.cwiseAbs().maxCoeff();
  EXPECT_LT((graph_cov - kf_cov).cwiseAbs().maxCoeff(), 1e-9 * cov_scale) << "graph\n"
                                                                          << graph_cov << "\nKF\n"
                                                                          << kf_cov;
}

}  // namespace
}  // namespace fullslam
