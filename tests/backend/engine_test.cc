// The one solve engine seen through its two faces, Optimizer and Mapper:
// roles decide what outlier methods act on, every outlier method works in
// Mapper, marginals are one computation, user-defined factors are solved,
// options are checked when the object is built, and errors cannot be read
// as values.
#include <cmath>
#include <memory>
#include <sstream>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Dense>

#include "fullslam/backend/mapper.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/graph/custom_factor.h"
#include "fullslam/graph/factor_errors.h"
#include "fullslam/io/graph_io.h"
#include "testing/datasets.h"

namespace fullslam {
namespace {

using ::testing::HasSubstr;

const Eigen::Matrix3d kInformation = Eigen::Vector3d(100, 100, 1000).asDiagonal();

// A 4 m square of 16 odometry steps with a little noise, in a Mapper.
Mapper SquareMapper(OutlierMethod method) {
  Mapper::Options options;
  options.solver.outliers = method;
  Mapper mapper(options);
  EXPECT_TRUE(mapper.AddPose(0, Pose2()).ok());
  for (int i = 1; i <= 16; ++i) {
    const double noise = 0.01 * ((i * 7) % 5 - 2);
    const Pose2 z(1.0 + noise, -noise, i % 4 == 0 ? M_PI / 2 + noise : 0.0);
    EXPECT_TRUE(mapper.AddOdometry(i - 1, i, z, kInformation).ok());
  }
  return mapper;
}

const Optimizer::Summary::LoopClosure* Find(const Optimizer::Summary& s, FactorId id) {
  for (const auto& loop : s.loop_closures) {
    if (loop.factor == id) return &loop;
  }
  return nullptr;
}

class MapperOutliers : public ::testing::TestWithParam<OutlierMethod> {};

TEST_P(MapperOutliers, KeepsTheTrueLoopAndRejectsTheFalseOne) {
  Mapper mapper = SquareMapper(GetParam());
  const auto truth = mapper.AddLoopClosure(16, 0, Pose2(), kInformation);
  const auto fake = mapper.AddLoopClosure(8, 0, Pose2(), kInformation);
  ASSERT_TRUE(truth.ok() && fake.ok());
  const Optimizer::Summary s = mapper.Solve();
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  EXPECT_EQ(s.outlier_method, ToString(GetParam()));
  ASSERT_EQ(s.loop_closures.size(), 2u);
  EXPECT_TRUE(Find(s, *truth)->inlier);
  EXPECT_FALSE(Find(s, *fake)->inlier);
  // The square is not folded onto itself: pose 8 stays at the far corner.
  const Pose2 p8 = mapper.Pose2Estimate(8).value();
  EXPECT_NEAR(p8.x(), 4.0, 0.2);
  EXPECT_NEAR(p8.y(), 4.0, 0.2);
  // A later solve (state kept) says the same.
  ASSERT_TRUE(mapper.AddOdometry(16, 17, Pose2(1, 0, 0), kInformation).ok());
  const Optimizer::Summary again = mapper.Solve();
  ASSERT_TRUE(again.ok());
  EXPECT_TRUE(Find(again, *truth)->inlier);
  EXPECT_FALSE(Find(again, *fake)->inlier);
}

INSTANTIATE_TEST_SUITE_P(All,
                         MapperOutliers,
                         ::testing::Values(OutlierMethod::kGnc,
                                           OutlierMethod::kDcs,
                                           OutlierMethod::kSwitchable),
                         [](const ::testing::TestParamInfo<OutlierMethod>& info) {
                           return std::string(ToString(info.param));
                         });

TEST(FactorRoles, OutlierMethodsActOnRolesNotOnIds) {
  // Odometry that skips an id (64 → 66) is odometry; a loop closure between
  // consecutive ids (5 → 6) is a loop closure.
  Mapper mapper = SquareMapper(OutlierMethod::kGnc);
  ASSERT_TRUE(mapper.AddOdometry(16, 18, Pose2(1, 0, 0), kInformation).ok());
  const auto loop = mapper.AddLoopClosure(5, 6, Pose2(1, 0, 0), kInformation);
  ASSERT_TRUE(loop.ok());
  const auto& factors = mapper.graph().factors();
  EXPECT_EQ(factors[factors.size() - 2].role, FactorRole::kOdometry);
  EXPECT_FALSE(factors[factors.size() - 2].IsLoopClosure());
  EXPECT_TRUE(factors[*loop].IsLoopClosure());
  const Optimizer::Summary s = mapper.Solve();
  ASSERT_TRUE(s.ok());
  ASSERT_EQ(s.loop_closures.size(), 1u);
  EXPECT_EQ(s.loop_closures[0].factor, *loop);
}

TEST(FactorRoles, TheG2oReaderStatesItsRule) {
  const std::string text =
      "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 2 2 0 0\nVERTEX_XY 9 1 1\n"
      "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 2 1 -1 0 0 1 0 0 1 0 1\n"
      "EDGE_SE2 0 2 2 0 0 1 0 0 1 0 1\nEDGE_SE2_XY 1 9 0 1 1 0 1\n";
  std::istringstream in(text);
  auto doc = ReadGraph(in, "roles.g2o");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  const auto& f = doc->graph.factors();
  ASSERT_EQ(f.size(), 4u);
  EXPECT_EQ(f[0].role, FactorRole::kOdometry);
  EXPECT_EQ(f[1].role, FactorRole::kOdometry);  // Backwards, still consecutive.
  EXPECT_EQ(f[2].role, FactorRole::kLoopClosure);
  EXPECT_EQ(f[3].role, FactorRole::kLandmark);
  EXPECT_STREQ(ToString(FactorRole::kLoopClosure), "loop_closure");
  EXPECT_EQ(FactorRoleFromString("landmark").value(), FactorRole::kLandmark);
  EXPECT_FALSE(FactorRoleFromString("loop").ok());
}

// A chain of 2D points with BetweenPoint2 factors and one prior: linear and
// Gaussian, so the marginals are exactly blocks of (AᵀΩA)⁻¹.
Graph PointChain(int n) {
  Graph g;
  for (int i = 0; i < n; ++i) {
    EXPECT_TRUE(g.AddVariable(Variable::FromPoint2(i, Eigen::Vector2d(i, 0.1 * i))).ok());
  }
  g.AddFactor(Factor::PriorPoint2(0, Eigen::Vector2d(0, 0), Eigen::Vector2d(4, 9).asDiagonal()));
  for (int i = 1; i < n; ++i) {
    Eigen::Matrix2d info;
    info << 2.0 + i, 0.5, 0.5, 1.0 + 0.1 * i;
    g.AddFactor(Factor::BetweenPoint2(i - 1, i, Eigen::Vector2d(1, 0), info));
  }
  return g;
}

Eigen::MatrixXd DenseInverseOfChain(const Graph& g, int n) {
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  for (const Factor& f : g.factors()) {
    const Eigen::Matrix2d info = f.Information();
    const int a = 2 * static_cast<int>(f.keys[0]);
    H.block<2, 2>(a, a) += info;
    if (f.type == FactorType::kPrior) continue;
    const int b = 2 * static_cast<int>(f.keys[1]);
    H.block<2, 2>(b, b) += info;
    H.block<2, 2>(a, b) -= info;
    H.block<2, 2>(b, a) -= info;
  }
  return H.inverse();
}

TEST(Marginals, OnePathForOptimizerAndMapperEqualToADenseInverse) {
  constexpr int kN = 40;
  const Graph g = PointChain(kN);
  const Eigen::MatrixXd dense = DenseInverseOfChain(g, kN);
  // Two points far apart: their cross block is off the factor's pattern.
  const std::vector<Key> ids = {3, 37};
  const auto joint = Optimizer().JointMarginal(g, ids);
  ASSERT_TRUE(joint.ok()) << joint.status().ToString();
  EXPECT_LT((joint->block<2, 2>(0, 2) - dense.block<2, 2>(6, 74)).norm(), 1e-12);
  EXPECT_LT((joint->block<2, 2>(0, 0) - dense.block<2, 2>(6, 6)).norm(), 1e-12);
  auto mapper = Mapper::FromGraph(g, Mapper::Options());
  ASSERT_TRUE(mapper.ok());
  const auto from_mapper = mapper->JointMarginal(ids);
  ASSERT_TRUE(from_mapper.ok());
  EXPECT_LT((*from_mapper - *joint).norm(), 1e-12);
  const auto each = Optimizer().Marginals(g, {0, 20});
  ASSERT_TRUE(each.ok());
  EXPECT_LT(((*each)[1] - dense.block<2, 2>(40, 40)).norm(), 1e-12);
}

TEST(Marginals, MapperEqualsOptimizerOnM3500) {
  const std::string dir = testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(dir);
  auto doc = ReadGraphFile(dir + "/pose2d/carlone_via_cpl-slam/M3500.g2o");
  ASSERT_TRUE(doc.ok());
  Graph& graph = doc->graph;
  ASSERT_TRUE(Optimizer().Optimize(&graph).ok());
  std::vector<Key> poses;
  for (const auto& v : graph.variables()) poses.push_back(v.id);
  const auto from_optimizer = Optimizer().Marginals(graph, poses);
  ASSERT_TRUE(from_optimizer.ok());
  auto mapper = Mapper::FromGraph(graph, Mapper::Options());
  ASSERT_TRUE(mapper.ok());
  const auto from_mapper = mapper->Marginals(poses);
  ASSERT_TRUE(from_mapper.ok());
  ASSERT_EQ(from_mapper->size(), poses.size());
  double worst = 0.0;
  for (std::size_t i = 1; i < poses.size(); ++i) {  // Pose 0 is the gauge: zero.
    const Eigen::MatrixXd& a = (*from_optimizer)[i];
    const double e = ((*from_mapper)[i] - a).norm() / a.norm();
    if (e > 1e-9 && worst <= 1e-9) {
      ADD_FAILURE() << "pose " << poses[i] << "\n" << a << "\nmapper\n" << (*from_mapper)[i];
    }
    worst = std::max(worst, e);
  }
  EXPECT_LT(worst, 1e-9);
}

// r = (‖t − b‖ − z) / σ: range to a beacon at a known place.
class RangeOnly final : public CustomFactor {
 public:
  RangeOnly(Key pose, Eigen::Vector2d beacon, double range)
      : CustomFactor({pose}, {VariableType::kPose2}, 1), beacon_(std::move(beacon)), z_(range) {}
  bool Evaluate(const double* const* x, double* r, double* const* jacobians) const override {
    const Eigen::Vector2d d = Eigen::Vector2d(x[0][0], x[0][1]) - beacon_;
    r[0] = (d.norm() - z_) / 0.01;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      jacobians[0][0] = d.x() / d.norm() / 0.01;
      jacobians[0][1] = d.y() / d.norm() / 0.01;
      jacobians[0][2] = 0.0;
    }
    return true;
  }

 private:
  Eigen::Vector2d beacon_;
  double z_;
};

TEST(CustomFactors, AnalyticAndNumericJacobiansAgreeAndTheFactorIsSolved) {
  const Eigen::Vector2d beacon(3, 4);
  const RangeOnly analytic(0, beacon, 5.0);
  const NumericCustomFactor numeric(
      {0}, {VariableType::kPose2}, 1, [&](const double* const* x, double* r) {
        r[0] = ((Eigen::Vector2d(x[0][0], x[0][1]) - beacon).norm() - 5.0) / 0.01;
        return true;
      });
  const double pose[3] = {0.7, -0.4, 0.3};
  const double* values[1] = {pose};
  double ra = 0, rn = 0, ja[3], jn[3];
  double* jacobian_a[1] = {ja};
  double* jacobian_n[1] = {jn};
  ASSERT_TRUE(analytic.Evaluate(values, &ra, jacobian_a));
  ASSERT_TRUE(numeric.Evaluate(values, &rn, jacobian_n));
  EXPECT_DOUBLE_EQ(ra, rn);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(ja[k], jn[k], 1e-6 * std::max(1.0, std::abs(ja[k])));

  // Two beacons fix a pose's position; a prior fixes its heading.
  Graph g;
  ASSERT_TRUE(g.AddVariable(Variable::FromPose2(0, Pose2(0.7, -0.4, 0.3))).ok());
  g.AddFactor(Factor::PriorPose2(0, Pose2(0, 0, 0.3), Eigen::Vector3d(1e-6, 1e-6, 1).asDiagonal()));
  const Eigen::Vector2d truth(1, 1);
  for (const Eigen::Vector2d& b : {Eigen::Vector2d(3, 4), Eigen::Vector2d(-2, 1.5)}) {
    g.AddFactor(Factor::Custom(std::make_shared<RangeOnly>(0, b, (truth - b).norm())));
  }
  const Optimizer::Summary s = Optimizer().Optimize(&g);
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  EXPECT_NEAR(g.variable(0).AsPose2().x(), 1.0, 1e-6);
  EXPECT_NEAR(g.variable(0).AsPose2().y(), 1.0, 1e-6);
  EXPECT_LT(s.final_chi2, 1e-5);  // The heading prior's pull on x, y: 2e-6.
}

TEST(CustomFactors, Pose3TangentJacobiansAreLiftedForCeres) {
  // r = t − target on a Pose3 through NumericCustomFactor (tangent: δt in
  // the world frame); the solve must land on the target.
  const Eigen::Vector3d target(1, -2, 3);
  Graph g;
  ASSERT_TRUE(g.AddVariable(Variable::FromPose3(0, Pose3())).ok());
  g.AddFactor(Factor::PriorPose3(0, Pose3(), 1e-6 * Matrix6d::Identity()));
  g.AddFactor(Factor::Custom(
      std::make_shared<NumericCustomFactor>(std::vector<Key>{0},
                                            std::vector<VariableType>{VariableType::kPose3},
                                            3,
                                            [&](const double* const* x, double* r) {
                                              for (int k = 0; k < 3; ++k)
                                                r[k] = 100.0 * (x[0][k] - target[k]);
                                              return true;
                                            })));
  const Optimizer::Summary s = Optimizer().Optimize(&g);
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  EXPECT_LT((g.variable(0).AsPose3().translation() - target).norm(), 1e-6);
}

TEST(CustomFactors, ValidationNamesAWrongTypeAndTheG2oWriterRefusesThem) {
  Graph g;
  ASSERT_TRUE(g.AddVariable(Variable::FromPoint2(0, Eigen::Vector2d(0, 0))).ok());
  g.AddFactor(Factor::Custom(std::make_shared<RangeOnly>(0, Eigen::Vector2d(1, 1), 1.0)));
  const ValidationReport report = g.Validate();
  ASSERT_FALSE(report.ok());
  EXPECT_THAT(report.errors[0], HasSubstr("expects another type than variable 0"));
  GraphDocument doc;
  doc.graph = g;
  doc.lines.push_back({GraphDocument::LineKind::kFactor, 0});
  std::ostringstream out;
  const Status written = WriteG2o(doc, out);
  EXPECT_FALSE(written.ok());
  EXPECT_THAT(written.message(), HasSubstr("custom factor"));
  EXPECT_TRUE(out.str().empty());
}

TEST(Options, CheckedWhenBuiltNamingTheFieldAndTheValue) {
  Optimizer::Options options;
  options.gnc_schedule.mu_factor = 0.5;
  const Optimizer optimizer(options);
  ASSERT_FALSE(optimizer.status().ok());
  EXPECT_THAT(optimizer.status().message(), HasSubstr("gnc_schedule.mu_factor = 0.5"));
  Graph g = PointChain(3);
  const Optimizer::Summary s = optimizer.Optimize(&g);
  EXPECT_EQ(s.termination, Termination::kInvalidOptions);
  EXPECT_EQ(g.variable(2).AsPoint2(), Eigen::Vector2d(2, 0.2));  // Untouched.

  Mapper::Options bad;
  bad.solver.max_iterations = -3;
  EXPECT_FALSE(Mapper::Create(bad).ok());
  Mapper mapper(bad);
  EXPECT_THAT(mapper.status().message(), HasSubstr("max_iterations = -3"));
  EXPECT_EQ(mapper.Solve().termination, Termination::kInvalidOptions);
}

TEST(ResultDeathTest, ReadingTheValueOfAnErrorAbortsWithItsMessage) {
  const Result<int> error = Status::InvalidArgument("no such vertex 7");
  EXPECT_DEATH((void)error.value(), "no such vertex 7");
}

}  // namespace
}  // namespace fullslam
