#include "fullslam/graph/graph.h"

#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace fullslam {
namespace {

using ::testing::HasSubstr;

Graph TwoPoses() {
  Graph g;
  EXPECT_TRUE(g.AddVariable(Variable::FromPose2(0, Pose2())).ok());
  EXPECT_TRUE(g.AddVariable(Variable::FromPose2(1, Pose2(1, 0, 0))).ok());
  g.AddFactor(Factor::BetweenPose2(0, 1, Pose2(1, 0, 0), Eigen::Matrix3d::Identity()));
  return g;
}

std::string AllErrors(const ValidationReport& r) {
  std::string s;
  for (const auto& e : r.errors) s += e + "\n";
  return s;
}

TEST(Graph, ValidGraphValidates) {
  const ValidationReport r = TwoPoses().Validate();
  EXPECT_TRUE(r.ok()) << r.ToString();
  EXPECT_TRUE(r.warnings.empty());
}

TEST(Graph, DuplicateIdIsRejected) {
  Graph g = TwoPoses();
  const Status s = g.AddVariable(Variable::FromPoint2(1, Eigen::Vector2d::Zero()));
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(s.message(), HasSubstr("duplicate variable id 1"));
  EXPECT_EQ(g.variables().size(), 2u);
}

TEST(Graph, ValidateNamesFactorOnMissingVariable) {
  Graph g = TwoPoses();
  g.AddFactor(Factor::BetweenPose2(1, 7, Pose2(), Eigen::Matrix3d::Identity()));
  EXPECT_THAT(AllErrors(g.Validate()), HasSubstr("refers to missing variable 7"));
}

TEST(Graph, ValidateNamesNonFiniteValue) {
  Graph g = TwoPoses();
  g.mutable_variables()[1].value[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(AllErrors(g.Validate()), HasSubstr("variable 1 has a non-finite value"));
}

TEST(Graph, ValidateNamesInformationThatIsNotPositiveDefinite) {
  Graph g = TwoPoses();
  Eigen::Matrix3d bad = Eigen::Matrix3d::Identity();
  bad(2, 2) = -1;
  g.AddFactor(Factor::BetweenPose2(0, 1, Pose2(), bad));
  EXPECT_THAT(AllErrors(g.Validate()), HasSubstr("not positive definite"));
  Eigen::Matrix3d asym = Eigen::Matrix3d::Identity();
  asym(0, 1) = 0.5;
  g.AddFactor(Factor::BetweenPose2(0, 1, Pose2(), asym));
  EXPECT_THAT(AllErrors(g.Validate()), HasSubstr("not symmetric"));
}

TEST(Graph, ValidateNamesWrongVariableType) {
  Graph g = TwoPoses();
  ASSERT_TRUE(g.AddVariable(Variable::FromPoint2(5, Eigen::Vector2d(1, 1))).ok());
  g.AddFactor(Factor::BetweenPose2(0, 5, Pose2(), Eigen::Matrix3d::Identity()));
  EXPECT_THAT(AllErrors(g.Validate()), HasSubstr("expects another type than variable 5"));
}

TEST(Graph, ValidateWarnsOfUntouchedVariable) {
  Graph g = TwoPoses();
  ASSERT_TRUE(g.AddVariable(Variable::FromPoint2(9, Eigen::Vector2d(1, 1))).ok());
  const ValidationReport r = g.Validate();
  EXPECT_TRUE(r.ok());
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_THAT(r.warnings[0], HasSubstr("variable 9 is not touched by any factor"));
}

TEST(Graph, ConnectedComponentsSeesTwoParts) {
  Graph g = TwoPoses();
  ASSERT_TRUE(g.AddVariable(Variable::FromPose2(10, Pose2())).ok());
  ASSERT_TRUE(g.AddVariable(Variable::FromPose2(11, Pose2())).ok());
  g.AddFactor(Factor::BetweenPose2(10, 11, Pose2(), Eigen::Matrix3d::Identity()));
  int n = 0;
  const auto c = g.ConnectedComponents(&n);
  EXPECT_EQ(n, 2);
  EXPECT_EQ(c[0], c[1]);
  EXPECT_EQ(c[2], c[3]);
  EXPECT_NE(c[0], c[2]);
}

TEST(Graph, CountsPosesAndLandmarks) {
  Graph g = TwoPoses();
  ASSERT_TRUE(g.AddVariable(Variable::FromPoint2(2, Eigen::Vector2d(1, 1))).ok());
  EXPECT_EQ(g.NumPoses(), 2u);
  EXPECT_EQ(g.NumLandmarks(), 1u);
}

TEST(GraphDeathTest, MissingVariableLookupIsACallerBug) {
  const Graph g = TwoPoses();
  EXPECT_DEATH(g.variable(42), "no variable with id 42");
}

}  // namespace
}  // namespace fullslam
