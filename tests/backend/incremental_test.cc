// Incremental solving (Mapper::Update, IncrementalOptions) and the replay
// that measures it: the local solves move only their window, the rule sends
// a disagreeing loop closure or a changed graph to a full solve, and a run
// of updates ends where the batch solve of the same graph does.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "fullslam/backend/initialization.h"
#include "fullslam/backend/mapper.h"
#include "fullslam/backend/replay.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam {
namespace {

const Eigen::Matrix3d kOdometryInformation = Eigen::Vector3d(400, 400, 2500).asDiagonal();
const Eigen::Matrix3d kLoopInformation = Eigen::Vector3d(100, 100, 900).asDiagonal();

// Three laps of a 12 × 12 m square, a pose per metre, noisy odometry, and a
// loop closure from every pose of laps 2 and 3 to the same corner of the
// square in lap 1 (and every fourth one to lap 2): the graph a loop-closing
// pipeline builds when it keeps coming back. Poses 0 … 143, file values at
// the origin (the replay chains the odometry).
Graph ThreeLaps(unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> xy(0.0, 0.05), heading(0.0, 0.02), loop_xy(0.0, 0.1),
      loop_heading(0.0, 0.03);
  const int side = 12, lap = 4 * side, n = 3 * lap;
  std::vector<Pose2> truth;
  Pose2 x;
  for (int i = 0; i < n; ++i) {
    truth.push_back(x);
    x = x * Pose2(1.0, 0.0, (i + 1) % side == 0 ? M_PI / 2 : 0.0);
  }
  Graph g;
  for (int i = 0; i < n; ++i) EXPECT_TRUE(g.AddVariable(Variable::FromPose2(i, Pose2())).ok());
  const auto at = [&](int i) { return truth[static_cast<std::size_t>(i)]; };
  const auto noisy = [&](const Pose2& d, auto& t, auto& r) {
    return Pose2(d.x() + t(rng), d.y() + t(rng), d.theta() + r(rng));
  };
  for (int i = 1; i < n; ++i) {
    g.AddFactor(Factor::BetweenPose2(
        i - 1, i, noisy(at(i - 1).Between(at(i)), xy, heading), kOdometryInformation));
    for (int back = lap; back <= 2 * lap && back <= i; back += lap) {
      if (back == 2 * lap && i % 4 != 0) continue;
      const int j = i - back;
      g.AddFactor(Factor::BetweenPose2(j,
                                       i,
                                       noisy(at(j).Between(at(i)), loop_xy, loop_heading),
                                       kLoopInformation,
                                       FactorRole::kLoopClosure));
    }
  }
  return g;
}

Mapper::Options Incremental() {
  Mapper::Options options;
  options.incremental.enabled = true;
  // To the last digits: the two ends are compared to 1e-6 in the estimates
  // (at 1e-12 the sanitizer build's solve stopped 1.05e-6 away).
  options.solver.function_tolerance = 1e-15;
  options.solver.gradient_tolerance = 1e-16;
  return options;
}

// The batch solve of the same graph: the spanning tree, then Optimizer.
Graph Batch(const Graph& graph, const Optimizer::Options& options, Optimizer::Summary* summary) {
  Graph g = graph;
  InitializeSpanningTree(&g, {0}, true);
  *summary = Optimizer(options).Optimize(&g);
  return g;
}

double MaxDifference(const Graph& a, const Graph& b) {
  double worst = 0.0;
  for (const Variable& v : a.variables()) {
    const Variable& w = b.variable(v.id);
    for (std::size_t d = 0; d < 3; ++d) worst = std::max(worst, std::abs(v.value[d] - w.value[d]));
  }
  return worst;
}

TEST(Incremental, UpdatesEndAtTheBatchOptimumOfAGraphWithLoopClosures) {
  const Graph graph = ThreeLaps(3);
  const Mapper::Options options = Incremental();
  Result<ReplaySummary> replay = Replay(graph, options);
  ASSERT_TRUE(replay.ok()) << replay.status().ToString();
  ASSERT_TRUE(replay->final_solve.ok()) << replay->final_solve.BriefReport();
  // Both kinds ran: windows between full solves, full solves when the
  // laps come back (the rule), and none failed.
  EXPECT_GT(replay->local_solves, 100U);
  EXPECT_GE(replay->full_solves, 3U);  // The first, then at least two by the rule.
  EXPECT_EQ(replay->failed_solves, 0U);
  EXPECT_EQ(replay->newest.size(), graph.variables().size());
  Optimizer::Summary batch;
  const Graph solved = Batch(graph, options.solver, &batch);
  ASSERT_TRUE(batch.ok());
  EXPECT_NEAR(replay->final_solve.final_chi2, batch.final_chi2, 1e-6 * batch.final_chi2);
  EXPECT_LT(MaxDifference(replay->graph, solved), 1e-6);
  // The full solve after every pose ends at the same optimum.
  ReplayOptions every_pose;
  every_pose.step = ReplayOptions::Step::kSolve;
  Result<ReplaySummary> full = Replay(graph, options, every_pose);
  ASSERT_TRUE(full.ok());
  EXPECT_EQ(full->local_solves, 0U);
  EXPECT_NEAR(full->final_solve.final_chi2, batch.final_chi2, 1e-6 * batch.final_chi2);
  // Along the way the newest pose stays near what a full solve gives (5 cm
  // RMS; dead reckoning drifts by 0.5 m over a lap).
  double sum = 0.0;
  ASSERT_EQ(replay->newest.size(), full->newest.size());
  for (std::size_t t = 0; t < replay->newest.size(); ++t) {
    const Pose2 a = replay->newest[t].AsPose2(), b = full->newest[t].AsPose2();
    sum += (a.translation() - b.translation()).squaredNorm();
  }
  EXPECT_LT(std::sqrt(sum / static_cast<double>(replay->newest.size())), 0.1);
}

TEST(Incremental, ReplaysGiveTheSameBitsWhateverTheHeap) {
  const Graph graph = ThreeLaps(5);
  Result<ReplaySummary> first = Replay(graph, Incremental());
  ASSERT_TRUE(first.ok());
  // Other allocations in between move every block the next replay makes.
  std::vector<std::vector<double>> clutter;
  for (int i = 0; i < 200; ++i) clutter.emplace_back(static_cast<std::size_t>(37 * i + 5), 1.0);
  Result<ReplaySummary> second = Replay(graph, Incremental());
  ASSERT_TRUE(second.ok());
  ASSERT_EQ(first->newest.size(), second->newest.size());
  for (std::size_t t = 0; t < first->newest.size(); ++t) {
    ASSERT_EQ(first->newest[t].value, second->newest[t].value) << "step " << t;
  }
  EXPECT_EQ(first->final_solve.final_chi2, second->final_solve.final_chi2);
}

// A chain of `n` poses with exact odometry, solved in full once.
Mapper ChainSolvedOnce(int n) {
  Mapper mapper(Incremental());
  EXPECT_TRUE(mapper.AddPose(0, Pose2()).ok());
  for (int i = 1; i < n; ++i) {
    EXPECT_TRUE(mapper.AddOdometry(i - 1, i, Pose2(1, 0, 0.1), kOdometryInformation).ok());
  }
  const Optimizer::Summary first = mapper.Update();
  EXPECT_TRUE(first.ok());
  EXPECT_FALSE(first.local);  // No full solve before: this is one.
  return mapper;
}

TEST(Incremental, ALocalUpdateMovesOnlyItsWindow) {
  Mapper mapper = ChainSolvedOnce(30);
  const Graph before = mapper.graph();
  // A new pose whose odometry disagrees mildly with a prior on it: within
  // the rule's bound, so a local update, which moves the window alone.
  ASSERT_TRUE(mapper.AddOdometry(29, 30, Pose2(1, 0, 0.1), kOdometryInformation).ok());
  const Pose2 chained = mapper.Pose2Estimate(30).value();
  Factor prior = Factor::PriorPose2(30, chained * Pose2(0.05, 0.05, 0.0), kLoopInformation);
  ASSERT_TRUE(mapper.AddFactor(prior).ok());
  const double chi2_before = TotalChi2(mapper.graph());
  const Optimizer::Summary update = mapper.Update();
  ASSERT_TRUE(update.ok()) << update.BriefReport();
  EXPECT_TRUE(update.local);
  EXPECT_LT(update.final_chi2, update.initial_chi2);
  // The chain's other factors are exact: the window's χ² is the graph's.
  EXPECT_NEAR(update.initial_chi2, chi2_before, 1e-9 * chi2_before);
  EXPECT_NEAR(update.final_chi2, TotalChi2(mapper.graph()), 1e-9 * chi2_before);
  const int window = Mapper::Options().incremental.window_poses;
  for (int i = 0; i < 31; ++i) {
    const Pose2 now = mapper.Pose2Estimate(i).value();
    if (i < 31 - window) {
      const Pose2 then = before.variable(i).AsPose2();
      EXPECT_EQ(now.x(), then.x()) << "pose " << i << " is outside the window";
      EXPECT_EQ(now.theta(), then.theta()) << "pose " << i;
    }
  }
  EXPECT_GT((mapper.Pose2Estimate(30)->translation() - chained.translation()).norm(), 1e-3);
}

TEST(Incremental, TheRuleSendsDisagreementAndChangesToAFullSolve) {
  Mapper mapper = ChainSolvedOnce(40);
  // A loop closure the estimate agrees with: local.
  const Pose2 p0 = mapper.Pose2Estimate(0).value(), p39 = mapper.Pose2Estimate(39).value();
  auto agreeing = mapper.AddLoopClosure(39, 0, p39.Between(p0), kLoopInformation);
  ASSERT_TRUE(agreeing.ok());
  EXPECT_TRUE(mapper.Update().local);
  // One a metre off (drift the loop reveals): full, and the whole chain moves.
  auto disagreeing =
      mapper.AddLoopClosure(39,
                            20,
                            p39.Between(mapper.Pose2Estimate(20).value()) * Pose2(1.0, 0.0, 0.0),
                            kLoopInformation);
  ASSERT_TRUE(disagreeing.ok());
  const Pose2 p5 = mapper.Pose2Estimate(5).value();
  const Optimizer::Summary full = mapper.Update();
  ASSERT_TRUE(full.ok());
  EXPECT_FALSE(full.local);
  EXPECT_GT((mapper.Pose2Estimate(5)->translation() - p5.translation()).norm(), 1e-4);
  // Nothing new: local (and nothing to move far).
  EXPECT_TRUE(mapper.Update().local);
  // Disabling a factor changes the graph outside any window: full.
  ASSERT_TRUE(mapper.SetFactorEnabled(disagreeing.value(), false).ok());
  EXPECT_FALSE(mapper.Update().local);
  EXPECT_TRUE(mapper.Update().local);
  // Fixing a variable: full.
  ASSERT_TRUE(mapper.SetFixed(3, true).ok());
  EXPECT_FALSE(mapper.Update().local);
  // full_every_poses forces one after that many poses.
  Mapper::Options every = Incremental();
  every.incremental.full_every_poses = 3;
  Mapper scheduled(every);
  ASSERT_TRUE(scheduled.AddPose(0, Pose2()).ok());
  std::vector<bool> local;
  for (int i = 1; i <= 7; ++i) {
    ASSERT_TRUE(scheduled.AddOdometry(i - 1, i, Pose2(1, 0, 0), kOdometryInformation).ok());
    local.push_back(scheduled.Update().local);
  }
  EXPECT_EQ(local, (std::vector<bool>{false, true, true, false, true, true, false}));
}

TEST(Incremental, ALoopThatCameWithItsPoseIsTestedAlone) {
  Mapper mapper = ChainSolvedOnce(40);
  // A new pose by odometry (χ² 0, it placed the pose) and a loop closure
  // 0.35 m off: χ² 12.25, beyond χ²₃⁻¹(0.99) = 11.34 — the odometry must
  // not loosen the bound to two factors' (Bonferroni 12.84).
  ASSERT_TRUE(mapper.AddOdometry(39, 40, Pose2(1, 0, 0.1), kOdometryInformation).ok());
  const Pose2 p20 = mapper.Pose2Estimate(20).value(), p40 = mapper.Pose2Estimate(40).value();
  ASSERT_TRUE(
      mapper.AddLoopClosure(40, 20, p40.Between(p20) * Pose2(0.35, 0, 0), kLoopInformation).ok());
  const Optimizer::Summary update = mapper.Update();
  EXPECT_FALSE(update.local);
}

TEST(Incremental, ALoopTheOutlierMethodRejectedDoesNotFailTheWindowsNearIt) {
  Mapper::Options options = Incremental();
  options.solver.outliers = OutlierMethod::kDcs;
  Mapper mapper(options);
  ASSERT_TRUE(mapper.AddPose(0, Pose2()).ok());
  for (int i = 1; i < 30; ++i) {
    ASSERT_TRUE(mapper.AddOdometry(i - 1, i, Pose2(1, 0, 0.1), kOdometryInformation).ok());
  }
  // A false loop: 10 m off. The full solve weighs it down (DCS).
  ASSERT_TRUE(mapper.AddLoopClosure(29, 5, Pose2(10, 0, 0), kLoopInformation).ok());
  ASSERT_FALSE(mapper.Update().local);
  int local = 0;
  for (int i = 30; i < 36; ++i) {  // Pose 29 stays in the windows.
    ASSERT_TRUE(mapper.AddOdometry(i - 1, i, Pose2(1, 0, 0.1), kOdometryInformation).ok());
    local += mapper.Update().local ? 1 : 0;
  }
  EXPECT_EQ(local, 6);
}

TEST(Incremental, ALandmarkFirstSeenInTheWindowMovesWithItsResightings) {
  Mapper mapper = ChainSolvedOnce(20);
  const Eigen::Matrix2d information = Eigen::Vector2d(100, 2500).asDiagonal();
  // First seen from pose 19 (placed by that sighting), then an update.
  const Eigen::Vector2d landmark(20.0, 3.0);
  const auto sight = [&](Key pose, double bias) {
    const Eigen::Vector2d z = ObserveRangeBearing(mapper.Pose2Estimate(pose).value(), landmark) +
                              Eigen::Vector2d(bias, 0);
    return mapper.AddRangeBearing(pose, 500, z[0], z[1], information).ok();
  };
  ASSERT_TRUE(sight(19, 0.0));
  ASSERT_TRUE(mapper.Update().local);
  const Eigen::Vector2d placed = mapper.Point2Estimate(500).value();
  // Re-sighted from a new pose, 3 cm further: a window update moves it.
  ASSERT_TRUE(mapper.AddOdometry(19, 20, Pose2(1, 0, 0.1), kOdometryInformation).ok());
  ASSERT_TRUE(sight(20, 0.03));
  const Optimizer::Summary update = mapper.Update();
  ASSERT_TRUE(update.local) << update.BriefReport();
  EXPECT_GT((mapper.Point2Estimate(500).value() - placed).norm(), 1e-3);
}

TEST(Incremental, AReSightingTheWindowCannotExplainGoesToAFullSolve) {
  Mapper mapper = ChainSolvedOnce(30);
  const Eigen::Matrix2d information = Eigen::Vector2d(100, 2500).asDiagonal();
  const Eigen::Vector2d landmark(25.0, 8.0);
  const auto sight = [&](Key pose, double bias) {
    const Eigen::Vector2d z = ObserveRangeBearing(mapper.Pose2Estimate(pose).value(), landmark) +
                              Eigen::Vector2d(bias, 0);
    return mapper.AddRangeBearing(pose, 500, z[0], z[1], information).ok();
  };
  ASSERT_TRUE(sight(29, 0.0));
  ASSERT_TRUE(mapper.Update().local);
  for (int i = 30; i < 45; ++i) {  // The landmark leaves the window: held.
    ASSERT_TRUE(mapper.AddOdometry(i - 1, i, Pose2(1, 0, 0.1), kOdometryInformation).ok());
    ASSERT_TRUE(mapper.Update().local);
  }
  // Consistent: a window.
  ASSERT_TRUE(mapper.AddOdometry(44, 45, Pose2(1, 0, 0.1), kOdometryInformation).ok());
  ASSERT_TRUE(sight(45, 0.02));
  EXPECT_TRUE(mapper.Update().local);
  // Two metres off the map: the window's test sends it to a full solve.
  ASSERT_TRUE(mapper.AddOdometry(45, 46, Pose2(1, 0, 0.1), kOdometryInformation).ok());
  ASSERT_TRUE(sight(46, 2.0));
  const Optimizer::Summary update = mapper.Update();
  EXPECT_FALSE(update.local);
  ASSERT_FALSE(update.notes.empty());
  EXPECT_NE(update.notes.back().find("degrees of freedom"), std::string::npos)
      << update.notes.back();
}

TEST(Incremental, SolveEveryRunsUpdatesWhenEnabledAndOptionsAreChecked) {
  Mapper::Options options = Incremental();
  options.solve_every = 1;
  Mapper mapper(options);
  ASSERT_TRUE(mapper.AddPose(0, Pose2()).ok());
  for (int i = 1; i <= 5; ++i) {
    ASSERT_TRUE(mapper.AddOdometry(i - 1, i, Pose2(1, 0, 0), kOdometryInformation).ok());
  }
  ASSERT_EQ(mapper.solves().size(), 5U);  // Before poses 1 … 5.
  EXPECT_FALSE(mapper.solves()[0].local);
  EXPECT_TRUE(mapper.solves()[4].local);
  Mapper::Options bad = Incremental();
  bad.incremental.window_poses = 0;
  EXPECT_FALSE(bad.Validate().ok());
  bad = Incremental();
  bad.incremental.full_solve_probability = 1.0;
  EXPECT_FALSE(Mapper::Create(bad).ok());
  // A graph the replay cannot place: a landmark without a value and no
  // sighting to place it.
  Graph g;
  ASSERT_TRUE(g.AddVariable(Variable::FromPose2(0, Pose2())).ok());
  ASSERT_TRUE(g.AddVariable(Variable::Uninitialized(1, VariableType::kPoint2)).ok());
  g.AddFactor(Factor::PriorPoint2(1, Eigen::Vector2d(1, 1), Eigen::Matrix2d::Identity()));
  EXPECT_FALSE(Replay(g, Incremental()).ok());
  // … but a sighting in the same step places it, whatever the factors' order.
  g.AddFactor(Factor::PosePoint2(0, 1, Eigen::Vector2d(1, 1), Eigen::Matrix2d::Identity()));
  Result<ReplaySummary> placed = Replay(g, Incremental());
  ASSERT_TRUE(placed.ok()) << placed.status().ToString();
  EXPECT_LT((placed->graph.variable(1).AsPoint2() - Eigen::Vector2d(1, 1)).norm(), 1e-9);
}

}  // namespace
}  // namespace fullslam
