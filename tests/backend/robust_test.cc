// The robust back end: outlier-aware loop closures and the chordal and
// odometry initialisations, on small constructed graphs with known answers.
#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "fullslam/backend/initialization.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam {
namespace {

// A 2D grid walk of `n` poses with noisy odometry and correct loop closures
// between poses that revisit a place; `truth` gets the true poses.
Graph GridWalk2d(int n, double noise, std::vector<Pose2>* truth, unsigned seed = 3) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  Graph graph;
  Pose2 x;
  for (int i = 0; i < n; ++i) {
    truth->push_back(x);
    const bool turn = i % 10 == 9;
    x = x * Pose2(1.0, 0.0, turn ? M_PI / 2 : 0.0);
  }
  const Eigen::Matrix3d info = Eigen::Vector3d(100, 100, 1000).asDiagonal();
  Pose2 chained = (*truth)[0];
  EXPECT_TRUE(graph.AddVariable(Variable::FromPose2(0, chained)).ok());
  for (int i = 1; i < n; ++i) {
    const Pose2 d =
        (*truth)[static_cast<std::size_t>(i - 1)].Between((*truth)[static_cast<std::size_t>(i)]);
    const Pose2 z(d.x() + noise * g(rng), d.y() + noise * g(rng), d.theta() + 0.3 * noise * g(rng));
    chained = chained * z;
    EXPECT_TRUE(graph.AddVariable(Variable::FromPose2(i, chained)).ok());
    graph.AddFactor(Factor::BetweenPose2(i - 1, i, z, info));
  }
  // Loop closures: every pose back to the one 40 steps earlier (same place).
  for (int i = 40; i < n; i += 3) {
    const Pose2 d =
        (*truth)[static_cast<std::size_t>(i - 40)].Between((*truth)[static_cast<std::size_t>(i)]);
    graph.AddFactor(Factor::BetweenPose2(i - 40, i, d, info, FactorRole::kLoopClosure));
  }
  return graph;
}

double MaxTranslationError(const Graph& graph, const std::vector<Pose2>& truth) {
  double worst = 0.0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const Pose2 p = graph.variable(static_cast<Key>(i)).AsPose2();
    worst = std::max(worst, (p.translation() - truth[i].translation()).norm());
  }
  return worst;
}

class OutlierMethods : public ::testing::TestWithParam<OutlierMethod> {};

TEST_P(OutlierMethods, RejectAGrossFalseLoopClosure) {
  std::vector<Pose2> truth;
  Graph graph = GridWalk2d(120, 0.01, &truth);
  Graph clean = graph;
  // One gross false loop closure: "pose 100 is 1 m ahead of pose 5".
  const std::size_t false_loop =
      graph.AddFactor(Factor::BetweenPose2(5,
                                           100,
                                           Pose2(1.0, 0.0, 0.0),
                                           Eigen::Vector3d(100, 100, 1000).asDiagonal(),
                                           FactorRole::kLoopClosure));
  Optimizer::Options options;
  options.outliers = GetParam();
  const Optimizer::Summary s = Optimizer(options).Optimize(&graph);
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  ASSERT_FALSE(s.loop_closures.empty());
  for (const auto& c : s.loop_closures) {
    EXPECT_EQ(c.inlier, c.factor != false_loop) << ToString(GetParam()) << ": loop " << c.factor
                                                << " chi2 " << c.chi2 << " weight " << c.weight;
  }
  EXPECT_EQ(s.num_outliers, 1U);
  ASSERT_TRUE(Optimizer().Optimize(&clean).ok());
  // The robust solution is the outlier-free one (to the robust cost's pull).
  double worst = 0.0;
  for (const auto& v : clean.variables()) {
    worst = std::max(
        worst, (graph.variable(v.id).AsPose2().translation() - v.AsPose2().translation()).norm());
  }
  EXPECT_LT(worst, 0.01) << ToString(GetParam());
  EXPECT_LT(MaxTranslationError(graph, truth), 0.2);
  EXPECT_NEAR(s.final_inlier_chi2,
              TotalChi2(graph) - FactorChi2(graph.factors()[false_loop], graph),
              1e-6 * (1 + s.final_inlier_chi2));
}

// A false loop that the guess has already bent the graph to fit: GNC from
// that (trusted) guess keeps it — a local minimum of the TLS cost — and the
// verification's deletion χ² (≈ 3² / 0.29 ≈ 31 here: what dropping it would
// take off the cost, above the 0.9999 bound of 21.1) rejects it.
TEST(OutlierMethods, GncVerificationRejectsAFalseLoopTheGuessWasBentTo) {
  Graph graph;
  const Eigen::Matrix3d odometry = Eigen::Vector3d(100, 100, 1000).asDiagonal();
  for (int i = 0; i < 30; ++i) {
    ASSERT_TRUE(graph.AddVariable(Variable::FromPose2(i, Pose2(i, 0, 0))).ok());
    if (i > 0) graph.AddFactor(Factor::BetweenPose2(i - 1, i, Pose2(1, 0, 0), odometry));
  }
  // The only loop: 3 m too long, and confident.
  graph.AddFactor(Factor::BetweenPose2(
      0, 29, Pose2(32, 0, 0), 1e4 * Eigen::Matrix3d::Identity(), FactorRole::kLoopClosure));
  ASSERT_TRUE(Optimizer().Optimize(&graph).ok());  // The guess: least squares, bent.
  ASSERT_GT(graph.variable(29).AsPose2().x(), 31.5);
  for (int rounds : {0, 10}) {
    Graph g = graph;
    Optimizer::Options options;
    options.outliers = OutlierMethod::kGnc;
    options.gnc_trust_initial_guess = true;
    options.gnc_starts = 1;  // The bent guess alone (a second start would undo the bend).
    options.gnc_verify_rounds = rounds;
    const Optimizer::Summary s = Optimizer(options).Optimize(&g);
    ASSERT_TRUE(s.ok()) << s.message;
    ASSERT_EQ(s.loop_closures.size(), 1u);
    if (rounds == 0) {
      EXPECT_TRUE(s.loop_closures[0].inlier);  // GNC alone keeps it…
      EXPECT_GT(g.variable(29).AsPose2().x(), 31.5);
    } else {
      EXPECT_FALSE(s.loop_closures[0].inlier);  // …the verification does not.
      EXPECT_EQ(s.outlier_verify_rejections, 1);
      EXPECT_NEAR(g.variable(29).AsPose2().x(), 29.0, 1e-6);
    }
  }
}

TEST(OutlierMethods, TlsCostCapsOnlyTheLoopClosures) {
  Graph graph;
  const Eigen::Matrix3d information = Eigen::Matrix3d::Identity();
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(graph.AddVariable(Variable::FromPose2(i, Pose2())).ok());
  graph.AddFactor(Factor::BetweenPose2(0, 1, Pose2(2, 0, 0), information));  // χ² 4
  graph.AddFactor(Factor::BetweenPose2(1, 2, Pose2(0, 3, 0), information));  // χ² 9
  graph.AddFactor(Factor::BetweenPose2(
      0, 2, Pose2(10, 0, 0), information, FactorRole::kLoopClosure));  // χ² 100
  const double bound = 11.344866730144373;                             // χ²₃(0.99).
  EXPECT_NEAR(TlsCost(graph), 4 + 9 + bound, 1e-9);
  EXPECT_NEAR(TotalChi2(graph), 113, 1e-9);
}

TEST(OutlierMethods, PlainLeastSquaresIsPulledByTheFalseLoop) {
  std::vector<Pose2> truth;
  Graph graph = GridWalk2d(120, 0.01, &truth);
  graph.AddFactor(Factor::BetweenPose2(5,
                                       100,
                                       Pose2(1.0, 0.0, 0.0),
                                       Eigen::Vector3d(100, 100, 1000).asDiagonal(),
                                       FactorRole::kLoopClosure));
  const Optimizer::Summary s = Optimizer().Optimize(&graph);
  ASSERT_TRUE(s.ok());
  EXPECT_GT(MaxTranslationError(graph, truth), 1.0);  // What the methods above avoid.
}

INSTANTIATE_TEST_SUITE_P(All,
                         OutlierMethods,
                         ::testing::Values(OutlierMethod::kSwitchable,
                                           OutlierMethod::kDcs,
                                           OutlierMethod::kGnc),
                         [](const auto& info) { return std::string(ToString(info.param)); });

TEST(RobustKernels, EveryCeresKernelParsesAndSolves) {
  for (const char* name : {"huber", "cauchy", "soft_l1", "arctan", "tukey"}) {
    auto kernel = RobustKernelFromString(name);
    ASSERT_TRUE(kernel.ok()) << name;
    EXPECT_STREQ(ToString(*kernel), name);
    std::vector<Pose2> truth;
    Graph graph = GridWalk2d(60, 0.01, &truth);
    ASSERT_TRUE(Optimizer().Optimize(&graph).ok());
    // From the least-squares solution (Tukey's kernel redescends: from the
    // drifted odometry guess it would give the loops no weight at all).
    const Graph plain = graph;
    for (Factor& f : graph.mutable_factors()) {
      if (f.IsLoopClosure()) f.robust = {*kernel, 1.0};
    }
    ASSERT_TRUE(Optimizer().Optimize(&graph).ok()) << name;
    // Without outliers a kernel barely moves the least-squares solution.
    double worst = 0.0;
    for (const auto& v : plain.variables()) {
      worst = std::max(
          worst, (graph.variable(v.id).AsPose2().translation() - v.AsPose2().translation()).norm());
    }
    EXPECT_LT(worst, 0.05) << name;
  }
  EXPECT_FALSE(RobustKernelFromString("welsch").ok());
  EXPECT_FALSE(OutlierMethodFromString("ransac").ok());
}

TEST(Initialization, ChordalRecoversExactRotationsOnANoiseFree2dGraph) {
  std::vector<Pose2> truth;
  Graph graph = GridWalk2d(120, 0.0, &truth);
  for (auto& v : graph.mutable_variables()) {
    if (v.id != 0) v.SetPose2(Pose2(5, -3, 2.0));  // A useless guess.
  }
  auto report = Initialize(&graph, InitMethod::kChordal, {0});
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->chosen, InitMethod::kChordal);
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const Pose2 p = graph.variable(static_cast<Key>(i)).AsPose2();
    EXPECT_NEAR(WrapAngle(p.theta() - truth[i].theta()), 0.0, 1e-9) << i;
    EXPECT_NEAR((p.translation() - truth[i].translation()).norm(), 0.0, 1e-9) << i;
  }
}

TEST(Initialization, ChordalRecoversExactRotationsOnANoiseFree3dGraph) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Pose3> truth;
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    truth.emplace_back(Eigen::Quaterniond(Eigen::AngleAxisd(2.5 * u(rng), axis)),
                       Eigen::Vector3d(5 * u(rng), 5 * u(rng), 5 * u(rng)));
  }
  Graph graph;
  Matrix6d info = Matrix6d::Identity() * 100;
  for (int i = 0; i < 30; ++i) {
    ASSERT_TRUE(graph.AddVariable(Variable::FromPose3(i, i == 0 ? truth[0] : Pose3())).ok());
  }
  for (int i = 1; i < 30; ++i) {
    graph.AddFactor(Factor::BetweenPose3(
        i - 1,
        i,
        truth[static_cast<std::size_t>(i - 1)].Between(truth[static_cast<std::size_t>(i)]),
        info));
  }
  for (int i = 5; i < 30; i += 4) {
    graph.AddFactor(Factor::BetweenPose3(
        i - 5,
        i,
        truth[static_cast<std::size_t>(i - 5)].Between(truth[static_cast<std::size_t>(i)]),
        info,
        FactorRole::kLoopClosure));
  }
  auto report = Initialize(&graph, InitMethod::kChordal, {0});
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const Pose3 p = graph.variable(static_cast<Key>(i)).AsPose3();
    EXPECT_LT(p.rotation().angularDistance(truth[i].rotation()), 1e-9) << i;
    EXPECT_LT((p.translation() - truth[i].translation()).norm(), 1e-8) << i;
  }
}

TEST(Initialization, OdometryChainsConsecutivePosesBeforeLoops) {
  std::vector<Pose2> truth;
  Graph graph = GridWalk2d(60, 0.0, &truth);
  // A false loop listed first: a plain breadth-first tree from pose 0 would
  // place pose 45 through it; the odometry chain does not.
  graph.mutable_factors().insert(
      graph.mutable_factors().begin(),
      Factor::BetweenPose2(
          0, 45, Pose2(50, 50, 1), Eigen::Matrix3d::Identity(), FactorRole::kLoopClosure));
  auto report = Initialize(&graph, InitMethod::kOdometry, {0});
  ASSERT_TRUE(report.ok());
  EXPECT_LT(MaxTranslationError(graph, truth), 1e-9);
}

}  // namespace
}  // namespace fullslam
