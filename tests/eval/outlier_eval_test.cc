#include "fullslam/eval/outlier_eval.h"

#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace fullslam {
namespace {

using ::testing::HasSubstr;

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/outlier_eval_" + name;
  std::ofstream(path) << text;
  return path;
}

TEST(EvaluateOutliers, CountsPrecisionAndRecallOfAConstructedCase) {
  // Known false: (1,5), (2,7) (listed reversed and twice), (3,9) (never
  // classified). Rejected: (5,1) and (2,7) correctly, (4,8) wrongly; (3,9)
  // is kept.
  const std::vector<std::pair<Key, Key>> truth = {{1, 5}, {7, 2}, {2, 7}, {3, 9}};
  const std::vector<LoopClosureVerdict> loops = {
      {5, 1, false}, {2, 7, false}, {4, 8, false}, {3, 9, true}, {0, 6, true}};
  const OutlierEvaluation e = EvaluateOutliers(loops, truth);
  EXPECT_EQ(e.known_false, 3U);
  EXPECT_EQ(e.true_positives, 2U);
  EXPECT_EQ(e.false_positives, 1U);
  EXPECT_EQ(e.false_negatives, 1U);
  ASSERT_TRUE(e.precision.has_value());
  ASSERT_TRUE(e.recall.has_value());
  EXPECT_DOUBLE_EQ(*e.precision, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(*e.recall, 2.0 / 3.0);
  const nlohmann::json j = nlohmann::json::parse(e.ToJson());
  EXPECT_EQ(j["true_positives"].get<int>(), 2);
  EXPECT_EQ(j["known_false"].get<int>(), 3);
  EXPECT_DOUBLE_EQ(j["precision"].get<double>(), 2.0 / 3.0);
}

TEST(EvaluateOutliers, NoDetectionsHaveNoPrecisionAndNoFalseOnesNoRecall) {
  const OutlierEvaluation none = EvaluateOutliers({{1, 2, true}}, {{1, 2}});
  EXPECT_FALSE(none.precision.has_value());
  ASSERT_TRUE(none.recall.has_value());
  EXPECT_EQ(*none.recall, 0.0);
  const OutlierEvaluation clean = EvaluateOutliers({{1, 2, false}}, {});
  EXPECT_FALSE(clean.recall.has_value());
  EXPECT_EQ(*clean.precision, 0.0);
  EXPECT_TRUE(nlohmann::json::parse(clean.ToJson())["recall"].is_null());
}

TEST(ReadTrueOutliers, ReadsPairsSkippingCommentsAndEmptyLines) {
  const std::string path = WriteFile("good.txt", "# header\n3 7\n\n10 2\n");
  auto read = ReadTrueOutliers(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ(*read, (std::vector<std::pair<Key, Key>>{{3, 7}, {10, 2}}));
}

TEST(ReadTrueOutliers, ErrorsNameTheFileAndLine) {
  const std::string path = WriteFile("bad.txt", "# header\n3 7\nthree 7\n");
  auto read = ReadTrueOutliers(path);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.status().code(), StatusCode::kParseError);
  EXPECT_EQ(read.status().message(), path + ":3: expected 'i j'");
  auto missing = ReadTrueOutliers("/nonexistent/labels.txt");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kIoError);
  EXPECT_THAT(missing.status().message(), HasSubstr("cannot open '/nonexistent/labels.txt'"));
  auto one_key = ReadTrueOutliers(WriteFile("one.txt", "5\n"));
  ASSERT_FALSE(one_key.ok());
  EXPECT_THAT(one_key.status().message(), HasSubstr("one.txt:1: expected 'i j'"));
}

}  // namespace
}  // namespace fullslam
