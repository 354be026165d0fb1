#include "fullslam/backend/optimizer.h"

#include <cmath>

#include <ceres/ceres.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fullslam/backend/initialization.h"
#include "fullslam/graph/factor_errors.h"
#include "fullslam/io/graph_io.h"
#include "testing/factor_jacobian_check.h"

namespace fullslam {
namespace {

using ::testing::HasSubstr;

std::string Fixture(const std::string& name) {
  return std::string(FULLSLAM_TEST_DATA_DIR) + "/" + name;
}

Graph ReadFixture(const std::string& name) {
  auto doc = ReadGraphFile(Fixture(name));
  EXPECT_TRUE(doc.ok()) << doc.status().ToString();
  return doc->graph;
}

TEST(CostFunctions, EveryFactorTypeHasCorrectJacobians2d) {
  Graph g = ReadFixture("loop2d.g2o");
  // Away from the optimum so residuals are non-zero.
  g.FindMutableVariable(1)->value[2] += 0.3;
  g.FindMutableVariable(10)->value[0] += 0.2;
  g.AddFactor(Factor::PriorPose2(2, Pose2(1, 1, 3), Eigen::Vector3d(4, 5, 6).asDiagonal()));
  Eigen::Matrix3d dense;
  dense << 4, 1, 0.5, 1, 3, 0.2, 0.5, 0.2, 2;
  g.AddFactor(Factor::BetweenPose2(3, 1, Pose2(0.3, 0.1, -2), dense));
  for (const Factor& f : g.factors()) EXPECT_TRUE(testing::JacobiansMatchNumeric(f, g));
}

TEST(CostFunctions, EveryFactorTypeHasCorrectJacobians3d) {
  Graph g = ReadFixture("loop3d.g2o");
  Matrix6d dense = Matrix6d::Identity() * 5;
  dense(0, 4) = dense(4, 0) = 1.0;
  dense(2, 3) = dense(3, 2) = -0.5;
  g.AddFactor(Factor::BetweenPose3(
      2, 0, Pose3(QuaternionExp(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(1, 2, 3)), dense));
  g.AddFactor(Factor::PriorPose3(1, Pose3(), Matrix6d::Identity()));
  g.AddFactor(Factor::PriorPoint3(5, Eigen::Vector3d(1, 1, 1), Eigen::Matrix3d::Identity()));
  for (const Factor& f : g.factors()) EXPECT_TRUE(testing::JacobiansMatchNumeric(f, g));
}

TEST(CostFunctions, WhiteningGivesG2oChi2) {
  // ‖U e‖² = eᵀΩe for a dense Ω: U must be the upper factor (REFERENCE.md).
  Graph g = ReadFixture("loop2d.g2o");
  g.FindMutableVariable(2)->value[0] += 0.4;
  Eigen::Matrix3d dense;
  dense << 4, 1, 0.5, 1, 3, 0.2, 0.5, 0.2, 2;
  const std::size_t k = g.AddFactor(Factor::BetweenPose2(1, 2, Pose2(1, 0, 1.5), dense));
  auto cost = internal::MakeCostFunction(g.factors()[k], g);
  const double* params[2] = {g.variable(1).value.data(), g.variable(2).value.data()};
  Eigen::Vector3d r;
  cost->Evaluate(params, r.data(), nullptr);
  EXPECT_NEAR(r.squaredNorm(), FactorChi2(g.factors()[k], g), 1e-10);
}

TEST(Optimizer, ConsistentLoopOptimisesToZeroChi2) {
  Graph g = ReadFixture("loop2d.g2o");
  const Optimizer::Summary s = Optimizer().Optimize(&g);
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  EXPECT_GT(s.initial_chi2, 1.0);
  EXPECT_LT(s.final_chi2, 1e-12);
  EXPECT_NEAR(g.variable(2).value[0], 1.0, 1e-8);
  EXPECT_NEAR(g.variable(2).value[1], 1.0, 1e-8);
  EXPECT_NEAR(std::abs(g.variable(2).value[2]), kPi, 1e-8);
  EXPECT_NEAR(g.variable(10).value[0], 0.5, 1e-8);
}

TEST(Optimizer, EveryMinimizerAndLinearSolverConverges) {
  for (MinimizerType m :
       {MinimizerType::kGaussNewton, MinimizerType::kLevenbergMarquardt, MinimizerType::kDogleg}) {
    for (LinearSolverChoice l : {LinearSolverChoice::kCholmod, LinearSolverChoice::kSchur}) {
      Graph g = ReadFixture("loop2d.g2o");
      Optimizer::Options options;
      options.minimizer = m;
      options.linear_solver = l;
      const Optimizer::Summary s = Optimizer(options).Optimize(&g);
      EXPECT_TRUE(s.ok()) << s.BriefReport();
      EXPECT_LT(s.final_chi2, 1e-10) << ToString(m) << " " << ToString(l);
      EXPECT_THAT(s.linear_solver, HasSubstr(l == LinearSolverChoice::kSchur ? "SCHUR" : "NORMAL"));
    }
  }
}

// A 2D loop of 60 poses with noisy odometry and loops (deterministic
// noise), every Ω multiplied by `scale`, initial values the odometry chain.
Graph NoisyLoop(double scale) {
  Graph g;
  const int n = 60;
  auto truth = [](int i) {
    const double a = 2 * kPi * i / 30.0;
    return Pose2(10 * std::cos(a), 10 * std::sin(a), a + kPi / 2);
  };
  auto noise = [](int i, double amplitude) {
    return Pose2(amplitude * std::sin(1.3 * i),
                 amplitude * std::cos(2.1 * i),
                 0.2 * amplitude * std::sin(0.7 * i));
  };
  Eigen::Matrix3d info;
  info << 100, 10, 0, 10, 50, 5, 0, 5, 400;
  info *= scale;
  Pose2 guess;
  EXPECT_TRUE(g.AddVariable(Variable::FromPose2(0, guess)).ok());
  for (int i = 1; i < n; ++i) {
    const Pose2 z = truth(i - 1).Inverse() * truth(i) * noise(i, 0.05);
    guess = guess * z;
    EXPECT_TRUE(g.AddVariable(Variable::FromPose2(i, guess)).ok());
    g.AddFactor(Factor::BetweenPose2(i - 1, i, z, info));
  }
  for (int i = 0; i + 30 < n; i += 3) {
    const Pose2 z = truth(i).Inverse() * truth(i + 30) * noise(100 + i, 0.1);
    Factor loop = Factor::BetweenPose2(i, i + 30, z, info);
    loop.role = FactorRole::kLoopClosure;
    g.AddFactor(loop);
  }
  return g;
}

// Ceres's gradient tolerance, LM diagonal clamps and Jacobian scaling are
// absolute: before the problem was normalised, the graph at 1e-12 stopped
// at its initial guess ("converged", 0 iterations) and at 1e-9 early.
TEST(Optimizer, ACommonScaleOfTheInformationChangesNeitherIterationsNorChi2) {
  for (MinimizerType m :
       {MinimizerType::kGaussNewton, MinimizerType::kLevenbergMarquardt, MinimizerType::kDogleg}) {
    Optimizer::Options options;
    options.minimizer = m;
    Graph reference = NoisyLoop(1.0);
    const Optimizer::Summary base = Optimizer(options).Optimize(&reference);
    ASSERT_TRUE(base.ok()) << base.BriefReport();
    ASSERT_GT(base.iterations, 1) << ToString(m);
    ASSERT_GT(base.final_chi2, 1.0);
    for (double scale : {1e-12, 1e-9, 1e6}) {
      Graph g = NoisyLoop(scale);
      std::vector<double> chi2;
      options.callback = [&chi2](const Optimizer::IterationReport& r) {
        chi2.push_back(r.chi2);
        return true;
      };
      const Optimizer::Summary s = Optimizer(options).Optimize(&g);
      options.callback = nullptr;
      ASSERT_TRUE(s.ok()) << s.BriefReport();
      EXPECT_EQ(s.iterations, base.iterations) << ToString(m) << " at " << scale;
      EXPECT_NEAR(s.final_chi2 / scale, base.final_chi2, 1e-6 * base.final_chi2)
          << ToString(m) << " at " << scale;
      EXPECT_NEAR(s.initial_chi2 / scale, base.initial_chi2, 1e-9 * base.initial_chi2);
      // The callback's χ² is in the user's units, not the normalised ones.
      ASSERT_FALSE(chi2.empty());
      EXPECT_NEAR(chi2.front() / scale, base.initial_chi2, 1e-6 * base.initial_chi2);
      for (int i : {0, 30, 59}) {
        for (int d = 0; d < 3; ++d) {
          EXPECT_NEAR(g.variable(i).value[d], reference.variable(i).value[d], 1e-6);
        }
      }
      // Marginals are of the user's information: they scale by 1/scale.
      Optimizer plain;
      auto a = plain.Marginals(g, {45});
      auto b = plain.Marginals(reference, {45});
      ASSERT_TRUE(a.ok() && b.ok());
      EXPECT_NEAR((*a)[0](0, 0) * scale, (*b)[0](0, 0), 1e-6 * (*b)[0](0, 0));
    }
  }
}

TEST(Optimizer, FixLineHoldsTheGauge) {
  Graph g = ReadFixture("loop2d.g2o");  // FIX 0
  const auto before = g.variable(0).value;
  ASSERT_TRUE(Optimizer().Optimize(&g).ok());
  EXPECT_EQ(g.variable(0).value, before);
}

Graph WithoutPriors(Graph g) {
  std::vector<Factor> keep;
  for (const auto& f : g.factors()) {
    if (f.type != FactorType::kPrior) keep.push_back(f);
  }
  g.mutable_factors() = keep;
  return g;
}

TEST(Optimizer, DefaultGaugeIsSmallestPoseIdAndExplicitFixWins) {
  Graph g = WithoutPriors(ReadFixture("loop2d.g2o"));
  g.FindMutableVariable(0)->fixed = false;
  EXPECT_EQ(ChooseGauge(g, {}), std::vector<Key>{0});
  g.FindMutableVariable(3)->value = {5, 5, 1, 0, 0, 0, 0};
  const auto pose3 = g.variable(3).value;
  Optimizer::Options options;
  options.fixed = {3};
  const Optimizer::Summary s = Optimizer(options).Optimize(&g);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s.gauge, std::vector<Key>{3});
  EXPECT_EQ(g.variable(3).value, pose3);
  EXPECT_LT(s.final_chi2, 1e-10);  // The loop is rigidly moved onto pose 3.
}

TEST(Optimizer, EachDisconnectedPartGetsItsOwnGauge) {
  Graph g;
  for (Key id : {0, 1, 20, 21}) ASSERT_TRUE(g.AddVariable(Variable::FromPose2(id, Pose2())).ok());
  g.AddFactor(Factor::BetweenPose2(0, 1, Pose2(1, 0, 0), Eigen::Matrix3d::Identity()));
  g.AddFactor(Factor::BetweenPose2(20, 21, Pose2(0, 1, 0), Eigen::Matrix3d::Identity()));
  const Optimizer::Summary s = Optimizer().Optimize(&g);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s.gauge, (std::vector<Key>{0, 20}));
  EXPECT_NEAR(g.variable(1).value[0], 1, 1e-9);
  EXPECT_NEAR(g.variable(21).value[1], 1, 1e-9);
}

TEST(Optimizer, APriorAnchorsItsPart) {
  Graph g;
  ASSERT_TRUE(g.AddVariable(Variable::FromPose2(0, Pose2(3, 3, 0))).ok());
  ASSERT_TRUE(g.AddVariable(Variable::FromPose2(1, Pose2())).ok());
  g.AddFactor(Factor::PriorPose2(1, Pose2(1, 2, 0.5), Eigen::Matrix3d::Identity()));
  g.AddFactor(Factor::BetweenPose2(0, 1, Pose2(1, 0, 0), Eigen::Matrix3d::Identity()));
  EXPECT_TRUE(ChooseGauge(g, {}).empty());
  ASSERT_TRUE(Optimizer().Optimize(&g).ok());
  EXPECT_NEAR(g.variable(1).value[1], 2, 1e-9);
}

// Basalt-style check: without a gauge the 2D Hessian has a 3-D nullspace,
// the 3D one a 6-D nullspace; holding the gauge pose removes it.
int NullspaceDimension(const Graph& g, bool hold_first) {
  internal::Pose2Manifold m2;
  internal::Pose3Manifold m3;
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::vector<std::array<double, 7>> values;
  for (const auto& v : g.variables()) values.push_back(v.value);
  for (std::size_t i = 0; i < values.size(); ++i) {
    const auto type = g.variables()[i].type;
    problem.AddParameterBlock(values[i].data(),
                              AmbientSize(type),
                              type == VariableType::kPose2   ? static_cast<ceres::Manifold*>(&m2)
                              : type == VariableType::kPose3 ? static_cast<ceres::Manifold*>(&m3)
                                                             : nullptr);
  }
  auto find = [&](Key id) {
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (g.variables()[i].id == id) return values[i].data();
    }
    return static_cast<double*>(nullptr);
  };
  for (const auto& f : g.factors()) {
    std::vector<double*> blocks;
    for (int s = 0; s < f.num_keys(); ++s)
      blocks.push_back(find(f.keys[static_cast<std::size_t>(s)]));
    problem.AddResidualBlock(internal::MakeCostFunction(f, g).release(), nullptr, blocks);
  }
  if (hold_first) problem.SetParameterBlockConstant(values[0].data());
  ceres::CRSMatrix crs;
  problem.Evaluate(ceres::Problem::EvaluateOptions(), nullptr, nullptr, nullptr, &crs);
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int r = 0; r < crs.num_rows; ++r) {
    for (int k = crs.rows[static_cast<std::size_t>(r)];
         k < crs.rows[static_cast<std::size_t>(r) + 1];
         ++k) {
      J(r, crs.cols[static_cast<std::size_t>(k)]) = crs.values[static_cast<std::size_t>(k)];
    }
  }
  // Ceres reports zero columns for a constant block: drop them.
  if (hold_first) {
    const int skip = TangentSize(g.variables()[0].type);
    J = J.rightCols(J.cols() - skip).eval();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(J.transpose() * J);
  const double largest = eig.eigenvalues().maxCoeff();
  int zero = 0;
  for (int i = 0; i < eig.eigenvalues().size(); ++i) zero += eig.eigenvalues()[i] < 1e-9 * largest;
  return zero;
}

TEST(Optimizer, HessianHasGaugeNullspaceUntilFixed) {
  const Graph g2 = WithoutPriors(ReadFixture("loop2d.g2o"));
  EXPECT_EQ(NullspaceDimension(g2, false), 3);
  EXPECT_EQ(NullspaceDimension(g2, true), 0);
  Graph g3 = ReadFixture("loop3d.g2o");
  EXPECT_EQ(NullspaceDimension(g3, false), 6);
  EXPECT_EQ(NullspaceDimension(g3, true), 0);
}

TEST(Optimizer, AbortLeavesTheGraphUnchanged) {
  Graph g = ReadFixture("loop2d.g2o");
  const Graph before = g;
  Optimizer::Options options;
  options.callback = [](const Optimizer::IterationReport& r) { return r.iteration < 1; };
  const Optimizer::Summary s = Optimizer(options).Optimize(&g);
  EXPECT_EQ(s.termination, Termination::kUserAbort);
  EXPECT_FALSE(s.ok());
  for (std::size_t i = 0; i < g.variables().size(); ++i) {
    EXPECT_EQ(g.variables()[i].value, before.variables()[i].value);
  }
}

TEST(Optimizer, InvalidGraphIsNotSolved) {
  Graph g = ReadFixture("loop2d.g2o");
  g.AddFactor(Factor::BetweenPose2(0, 99, Pose2(), Eigen::Matrix3d::Identity()));
  const Optimizer::Summary s = Optimizer().Optimize(&g);
  EXPECT_EQ(s.termination, Termination::kInvalidGraph);
  EXPECT_THAT(s.message, HasSubstr("missing variable 99"));
}

TEST(Optimizer, VariableWithoutEstimateIsRefused) {
  Graph g = ReadFixture("loop2d.g2o");
  g.FindMutableVariable(2)->has_estimate = false;
  const Optimizer::Summary s = Optimizer().Optimize(&g);
  EXPECT_EQ(s.termination, Termination::kInvalidGraph);
  EXPECT_THAT(s.message, HasSubstr("no estimate"));
}

TEST(Optimizer, SummaryDefaultsSayNotRun) {
  const Optimizer::Summary s;
  EXPECT_EQ(s.termination, Termination::kNotRun);
  EXPECT_THAT(s.BriefReport(), HasSubstr("not run"));
  EXPECT_THAT(s.ToJson(), HasSubstr("\"initial_chi2\""));
}

TEST(Optimizer, OptionsValidateNamesTheField) {
  Optimizer::Options o;
  o.max_iterations = -1;
  EXPECT_THAT(o.Validate().message(), HasSubstr("max_iterations = -1"));
  o = Optimizer::Options();
  o.num_threads = 0;
  EXPECT_THAT(o.Validate().message(), HasSubstr("num_threads"));
}

TEST(Optimizer, StringsRoundTrip) {
  for (auto m :
       {MinimizerType::kLevenbergMarquardt, MinimizerType::kDogleg, MinimizerType::kGaussNewton}) {
    EXPECT_EQ(*MinimizerTypeFromString(ToString(m)), m);
  }
  for (auto l :
       {LinearSolverChoice::kAuto, LinearSolverChoice::kCholmod, LinearSolverChoice::kSchur}) {
    EXPECT_EQ(*LinearSolverChoiceFromString(ToString(l)), l);
  }
  for (auto i : {InitMethod::kAuto, InitMethod::kFile, InitMethod::kSpanningTree}) {
    EXPECT_EQ(*InitMethodFromString(ToString(i)), i);
  }
  EXPECT_FALSE(MinimizerTypeFromString("newton").ok());
}

TEST(Initialization, SpanningTreeRecoversConsistentGraphExactly) {
  Graph g = ReadFixture("loop2d.g2o");
  for (auto& v : g.mutable_variables()) {
    if (v.id != 0) v.has_estimate = false;
  }
  auto report = Initialize(&g, InitMethod::kAuto, ChooseGauge(g, {}));
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->chosen, InitMethod::kSpanningTree);
  EXPECT_LT(TotalChi2(g), 1e-20);
  EXPECT_NEAR(g.variable(10).value[1], 0.5, 1e-12);
}

TEST(Initialization, AutoKeepsTheBetterGuess) {
  Graph g = ReadFixture("loop2d.g2o");
  g.mutable_factors()[1].measurement[0] += 0.3;  // Inconsistent: the optimum has chi2 > 0.
  ASSERT_TRUE(Optimizer().Optimize(&g).ok());    // File values now optimal.
  auto report = Initialize(&g, InitMethod::kAuto, ChooseGauge(g, {}));
  ASSERT_TRUE(report.ok());
  EXPECT_LE(report->file_chi2, report->spanning_tree_chi2);
  EXPECT_EQ(report->chosen, InitMethod::kFile);
  Graph incomplete = ReadFixture("loop2d.g2o");
  incomplete.FindMutableVariable(1)->has_estimate = false;
  EXPECT_FALSE(Initialize(&incomplete, InitMethod::kFile, {0}).ok());
}

TEST(Initialization, AutoKeepsAGuessWithinTheNoiseAndTriesChordalOnlyWhenNoneIs) {
  // The tree is exact (χ² 0) while the file's values are far off: the tree
  // is kept and chordal is not even computed.
  Graph g = ReadFixture("loop2d.g2o");
  for (auto& v : g.mutable_variables()) {
    if (v.id != 0) v.value[0] += 3.0;
  }
  auto close = Initialize(&g, InitMethod::kAuto, ChooseGauge(g, {}));
  ASSERT_TRUE(close.ok());
  EXPECT_GT(close->file_chi2, 100.0);
  EXPECT_EQ(close->chosen, InitMethod::kSpanningTree);
  EXPECT_EQ(close->chordal_chi2, -1.0);
  // A loop closure 2 m off with a strong information: every guess is far
  // beyond the noise (χ² ≫ the residual components), so chordal is tried
  // and the lowest χ² wins.
  Graph far = ReadFixture("loop2d.g2o");
  for (auto& f : far.mutable_factors()) {
    if (f.type != FactorType::kBetweenPose2) continue;
    f.information.topLeftCorner<3, 3>() *= 1e4;
  }
  far.mutable_factors()[1].measurement[0] += 2.0;
  auto report = Initialize(&far, InitMethod::kAuto, ChooseGauge(far, {}));
  ASSERT_TRUE(report.ok());
  std::size_t components = 0;
  for (const auto& f : far.factors()) components += static_cast<std::size_t>(f.dim);
  EXPECT_GT(report->spanning_tree_chi2, static_cast<double>(components));
  EXPECT_GE(report->chordal_chi2, 0.0);
  const double chosen = report->chosen == InitMethod::kChordal ? report->chordal_chi2
                        : report->chosen == InitMethod::kFile  ? report->file_chi2
                                                               : report->spanning_tree_chi2;
  EXPECT_NEAR(TotalChi2(far), chosen, 1e-9 * chosen);
  for (double other : {report->file_chi2, report->spanning_tree_chi2, report->chordal_chi2}) {
    EXPECT_LE(chosen, other);
  }
}

TEST(Initialization, SpanningTree3dFollowsEdgesBackwards) {
  Graph g;
  ASSERT_TRUE(g.AddVariable(Variable::FromPose3(0, Pose3())).ok());
  ASSERT_TRUE(g.AddVariable(Variable::Uninitialized(1, VariableType::kPose3)).ok());
  const Pose3 z(QuaternionExp(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(1, 2, 3));
  g.AddFactor(Factor::BetweenPose3(1, 0, z, Matrix6d::Identity()));  // Backwards from 0.
  EXPECT_EQ(InitializeSpanningTree(&g, {0}), 0u);
  EXPECT_LT(TotalChi2(g), 1e-20);
}

}  // namespace
}  // namespace fullslam
