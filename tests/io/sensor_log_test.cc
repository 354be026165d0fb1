#include "fullslam/io/sensor_log.h"

#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fullslam/sim/simulator.h"

namespace fullslam {
namespace {

using ::testing::HasSubstr;

Result<SensorLog> Read(const std::string& text) {
  std::istringstream in(text);
  return ReadSensorLog(in, "test.log");
}

TEST(SensorLog, RoundTripKeepsEveryRecordAndDouble) {
  Simulator::Options o;
  o.steps = 50;
  o.clutter_rate = 1;
  auto log = Simulator(o).Run();
  ASSERT_TRUE(log.ok());
  log->records.emplace_back(VelocityRecord{1000, 0.5, -0.1, 0.02, 1e-4, 2e-4});
  log->records.emplace_back(PositionRecord{1001, Eigen::Vector2d(3.25, -1.5)});
  ScanRecord scan;
  scan.time_s = 1002;
  scan.var_range = 0.01;
  scan.var_bearing = 0.001;
  scan.observations.push_back({5.0, 0.1, kUnknownId, 0.35, std::nullopt});
  log->records.emplace_back(scan);
  std::ostringstream first;
  ASSERT_TRUE(WriteSensorLog(*log, first).ok());
  auto back = Read(first.str());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  std::ostringstream second;
  ASSERT_TRUE(WriteSensorLog(*back, second).ok());
  EXPECT_EQ(first.str(), second.str());
  EXPECT_EQ(back->records.size(), log->records.size());
  EXPECT_EQ(back->landmarks, log->landmarks);
  const auto& last = std::get<ScanRecord>(back->records.back());
  EXPECT_EQ(last.observations[0].true_id, kUnknownId);
  EXPECT_DOUBLE_EQ(*last.observations[0].descriptor, 0.35);
}

struct BadLog {
  std::string name;
  std::string text;
  std::string expected;
};

class SensorLogBadInput : public ::testing::TestWithParam<BadLog> {};

TEST_P(SensorLogBadInput, IsAClearErrorWithFileAndLine) {
  auto log = Read(GetParam().text);
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(), HasSubstr(GetParam().expected));
}

INSTANTIATE_TEST_SUITE_P(
    Table,
    SensorLogBadInput,
    ::testing::Values(
        BadLog{"NoHeader", "ODOM 1 0 0 0 1 0 0 1 0 1\n", "test.log:1: expected the header"},
        BadLog{"WrongVersion", "FULLSLAM_LOG 2\n", "test.log:1: unsupported log version"},
        BadLog{"MissingField",
               "FULLSLAM_LOG 1\nODOM 1 0 0 0 1 0 0 1 0\n",
               "test.log:2: ODOM needs 10 values, found 9"},
        BadLog{"TimeBackwards",
               "FULLSLAM_LOG 1\nTRUTH 2 0 0 0\nTRUTH 1 0 0 0\n",
               "test.log:3: time goes backwards: 1 s after 2 s"},
        BadLog{"UnknownRecord",
               "FULLSLAM_LOG 1\nLIDAR 1 2 3\n",
               "test.log:2: unknown record type 'LIDAR'"},
        BadLog{"MissingObs",
               "FULLSLAM_LOG 1\nSCAN 1 2 0.01 0.01\nOBS 1 0 3\nTRUTH 2 0 0 0\n",
               "test.log:4: expected 1 more OBS lines for the SCAN on line 2"},
        BadLog{"TruncatedScan",
               "FULLSLAM_LOG 1\nSCAN 1 2 0.01 0.01\nOBS 1 0 3\n",
               "the SCAN on line 2 is missing 1 OBS lines"},
        BadLog{"BadId",
               "FULLSLAM_LOG 1\nSCAN 1 1 0.01 0.01\nOBS 1 0 x\n",
               "test.log:3: token 4 'x': expected a landmark id"},
        BadLog{"NegativeRange",
               "FULLSLAM_LOG 1\nSCAN 1 1 0.01 0.01\nOBS -1 0 3\n",
               "test.log:3: token 2 '-1': expected a non-negative value"},
        BadLog{"NanNumber",
               "FULLSLAM_LOG 1\nTRUTH 1 nan 0 0\n",
               "test.log:2: token 3 'nan': expected a finite number"},
        BadLog{"Empty", "", "empty log"}),
    [](const ::testing::TestParamInfo<BadLog>& info) { return info.param.name; });

TEST(SensorLog, CommentsAndCrlfAreAccepted) {
  auto log = Read("FULLSLAM_LOG 1\r\n# comment\r\nTRUTH 1 2 3 0.5  \r\n");
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_DOUBLE_EQ(std::get<TruthRecord>(log->records[0]).pose.y(), 3.0);
}

}  // namespace
}  // namespace fullslam
