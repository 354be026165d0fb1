#include "fullslam/eval/run_metrics.h"

#include <cmath>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace fullslam {
namespace {

SensorLog TwoLandmarks() {
  SensorLog log;
  log.landmarks = {{1, Eigen::Vector2d(0, 0)}, {2, Eigen::Vector2d(10, 0)}};
  return log;
}

TEST(EvaluateMap, EveryLandmarkCountsADuplicateTheIdentityFigureDoesNot) {
  // True landmark 1 mapped twice (1 m and 3 m off), landmark 2 once (1 m).
  const std::vector<MappedLandmark> map = {
      {Eigen::Vector2d(1, 0), 1}, {Eigen::Vector2d(0, 3), 1}, {Eigen::Vector2d(10, 1), 2}};
  const Alignment identity;
  const MapError e = EvaluateMap(map, TwoLandmarks(), &identity);
  ASSERT_TRUE(e.by_identity.has_value());
  ASSERT_TRUE(e.all.has_value());
  EXPECT_EQ(e.by_identity->count, 2U);
  EXPECT_DOUBLE_EQ(e.by_identity->rmse, 1.0);
  EXPECT_DOUBLE_EQ(e.by_identity->max, 1.0);
  EXPECT_EQ(e.all->count, 3U);
  EXPECT_DOUBLE_EQ(e.all->rmse, std::sqrt(11.0 / 3.0));
  EXPECT_DOUBLE_EQ(e.all->mean, 5.0 / 3.0);
  EXPECT_DOUBLE_EQ(e.all->median, 1.0);
  EXPECT_DOUBLE_EQ(e.all->max, 3.0);
  EXPECT_GT(e.all->rmse, e.by_identity->rmse);
  EXPECT_EQ(e.mapped, 3U);
  EXPECT_EQ(e.true_matched, 2U);
  const nlohmann::json j = nlohmann::json::parse(e.ToJson());
  EXPECT_DOUBLE_EQ(j["map_error"]["rmse"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(j["map_error_all"]["max"].get<double>(), 3.0);
  EXPECT_EQ(j["map_error_all"]["mapped_landmarks"].get<int>(), 3);
  EXPECT_EQ(j["map_error_all"]["true_landmarks_matched"].get<int>(), 2);
}

TEST(EvaluateMap, UsesTheGivenAlignmentForBothAndScoresUnidentifiedLandmarks) {
  // The map is the truth shifted by (+5, 0): the alignment (−5, 0) undoes
  // it. A landmark with no identity still counts over every landmark.
  Alignment shift;
  shift.translation = Eigen::Vector3d(-5, 0, 0);
  const std::vector<MappedLandmark> map = {{Eigen::Vector2d(5, 0), 1},
                                           {Eigen::Vector2d(15, 2), -1}};
  const MapError e = EvaluateMap(map, TwoLandmarks(), &shift);
  ASSERT_TRUE(e.by_identity && e.all);
  EXPECT_EQ(e.by_identity->count, 1U);
  EXPECT_NEAR(e.by_identity->rmse, 0.0, 1e-12);
  EXPECT_EQ(e.all->count, 2U);
  EXPECT_NEAR(e.all->max, 2.0, 1e-12);
  EXPECT_EQ(e.true_matched, 2U);
}

TEST(EvaluateMap, MatchesTheIdentityFigureOfMapErrorAgainstLog) {
  const SensorLog log = TwoLandmarks();
  const std::vector<MappedLandmark> map = {{Eigen::Vector2d(0.5, 0.2), 1},
                                           {Eigen::Vector2d(9.0, -0.4), 2}};
  const MapError e = EvaluateMap(map, log, nullptr);  // The landmarks' own alignment.
  const auto old = MapErrorAgainstLog(
      {{1, Eigen::Vector2d(0.5, 0.2)}, {2, Eigen::Vector2d(9.0, -0.4)}}, log, nullptr);
  ASSERT_TRUE(e.by_identity && old);
  EXPECT_EQ(e.by_identity->rmse, old->rmse);
  ASSERT_TRUE(e.all.has_value());
  EXPECT_NEAR(e.all->rmse, e.by_identity->rmse, 1e-12);  // No copies: the same.
  // No identities and no alignment: nothing to align by, no figure.
  const MapError none = EvaluateMap({{Eigen::Vector2d(1, 1), -1}}, log, nullptr);
  EXPECT_FALSE(none.by_identity.has_value());
  EXPECT_FALSE(none.all.has_value());
  EXPECT_TRUE(nlohmann::json::parse(none.ToJson())["map_error_all"].is_null());
}

}  // namespace
}  // namespace fullslam
