#include "fullslam/io/sensor_log.h"

#include <cmath>
#include <functional>
#include <limits>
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

// Writes the log, reads it back and writes it again: the two texts must be
// identical. Returns the text.
std::string ExpectWriteReadWriteIdentical(const SensorLog& log) {
  std::ostringstream first;
  EXPECT_TRUE(WriteSensorLog(log, first).ok());
  auto back = Read(first.str());
  EXPECT_TRUE(back.ok()) << back.status().ToString();
  if (!back.ok()) return first.str();
  std::ostringstream second;
  EXPECT_TRUE(WriteSensorLog(*back, second).ok());
  EXPECT_EQ(first.str(), second.str());
  return first.str();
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
  auto back = Read(ExpectWriteReadWriteIdentical(*log));
  ASSERT_TRUE(back.ok());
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
               "test.log:3: OBS range -1: expected a finite non-negative value"},
        BadLog{"NanNumber",
               "FULLSLAM_LOG 1\nTRUTH 1 nan 0 0\n",
               "test.log:2: token 3 'nan': expected a finite number"},
        BadLog{"LaserCount",
               "FULLSLAM_LOG 1\nLASER 1 3 -1 0.5 10 0.01 1 2\n",
               "test.log:2: LASER announces 3 readings, found 2"},
        BadLog{"LaserBeyondMax",
               "FULLSLAM_LOG 1\nLASER 1 2 -1 0.5 10 0.01 1 12\n",
               "test.log:2: LASER reading 2 12: expected a range in [0, max_range 10]"},
        BadLog{"LaserZeroIncrement",
               "FULLSLAM_LOG 1\nLASER 1 2 -1 0 10 0.01 1 2\n",
               "test.log:2: LASER angle_increment 0: expected a finite positive value"},
        BadLog{"LaserMoreThanATurn",
               "FULLSLAM_LOG 1\nLASER 1 3 -1 4 10 0.01 1 2 3\n",
               "LASER beams span more than a full turn"},
        BadLog{"ObsCovarianceNotPd",
               "FULLSLAM_LOG 1\nSCAN 1 1 0.01 0.01\nOBS 1 0 - - 0.01 0.2 0.01\n",
               "test.log:3: OBS covariance (0.01 0.2 0.01) is not positive definite"},
        BadLog{"ObsSixValues",
               "FULLSLAM_LOG 1\nSCAN 1 1 0.01 0.01\nOBS 1 0 - - 0.01 0\n",
               "test.log:3: OBS needs 3, 4 or 7 values, found 6"},
        BadLog{"ScanZeroVariance",
               "FULLSLAM_LOG 1\nSCAN 1 0 0 0.01\n",
               "test.log:2: SCAN var_range 0: expected a finite positive value"},
        BadLog{"VelNegativeDt",
               "FULLSLAM_LOG 1\nVEL 1 1 0 -0.1 0 0\n",
               "test.log:2: VEL dt -0.1: expected a finite non-negative value"},
        BadLog{"LandmarkIdBeyondInt",
               "FULLSLAM_LOG 1\nLANDMARK 4294967296 0 0\n",
               "test.log:2: token 2 '4294967296': expected a landmark id >= 0"},
        BadLog{"NegativeLandmarkId",
               "FULLSLAM_LOG 1\nLANDMARK -3 0 0\n",
               "test.log:2: LANDMARK id -3: expected an id >= 0"},
        BadLog{"Empty", "", "empty log"}),
    [](const ::testing::TestParamInfo<BadLog>& info) { return info.param.name; });

TEST(SensorLog, LaserScansAndObservationCovariancesRoundTrip) {
  auto log = Read(
      "FULLSLAM_LOG 1\n"
      "LASER 1.5 4 -1.5 0.25 30 0.0004 1.25 - 29.5 0\n"
      "SCAN 1.5 3 0.01 0.001\n"
      "OBS 2 0.5 - 0.4 0.01 0.001 0.002\n"
      "OBS 3 -0.5 7 - 0.02 0 0.003\n"
      "OBS 4 0 -1\n");
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_EQ(log->NumLaserScans(), 1u);
  const auto& laser = std::get<LaserScanRecord>(log->records[0]);
  ASSERT_EQ(laser.ranges.size(), 4u);
  EXPECT_FALSE(LaserScanRecord::IsReturn(laser.ranges[1]));
  EXPECT_DOUBLE_EQ(laser.Bearing(3), -0.75);
  EXPECT_DOUBLE_EQ(laser.ranges[2], 29.5);
  const auto& scan = std::get<ScanRecord>(log->records[1]);
  EXPECT_DOUBLE_EQ(*scan.observations[0].descriptor, 0.4);
  EXPECT_DOUBLE_EQ(scan.Covariance(0)(0, 1), 0.001);
  EXPECT_FALSE(scan.observations[1].descriptor.has_value());
  EXPECT_EQ(scan.observations[1].true_id, 7);
  EXPECT_DOUBLE_EQ(scan.Covariance(1)(1, 1), 0.003);
  EXPECT_FALSE(scan.observations[2].covariance.has_value());
  EXPECT_DOUBLE_EQ(scan.Covariance(2)(1, 1), 0.001);  // The scan's variances.
  const std::string first = ExpectWriteReadWriteIdentical(*log);
  EXPECT_NE(first.find("LASER 1.5 4 -1.5 0.25 30 4e-04 1.25 - 29.5 0\n"), std::string::npos)
      << first;
}

TEST(SensorLog, CommentsAndCrlfAreAccepted) {
  auto log = Read("FULLSLAM_LOG 1\r\n# comment\r\nTRUTH 1 2 3 0.5  \r\n");
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_DOUBLE_EQ(std::get<TruthRecord>(log->records[0]).pose.y(), 3.0);
}

TEST(SensorLog, Utf8ByteOrderMarkIsSkipped) {
  auto log = Read(
      "\xEF\xBB\xBF"
      "FULLSLAM_LOG 1\nTRUTH 1 2 3 0.5\n");
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_EQ(log->records.size(), 1u);
}

TEST(SensorLog, DirectoryIsAnErrorThatSaysSo) {
  auto log = ReadSensorLogFile(::testing::TempDir());
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(), HasSubstr(": is a directory"));
}

TEST(SensorLog, EchoedTokensAreCapped) {
  auto log = Read("FULLSLAM_LOG 1\nTRUTH 1 " + std::string(100000, 'x') + " 0 0\n");
  ASSERT_FALSE(log.ok());
  EXPECT_LT(log.status().message().size(), 300u);
  EXPECT_THAT(log.status().message(), HasSubstr("…(100000 bytes)"));
}

// The writer checks every record with the reader's rules before it writes
// anything; the error names the record and the field.
TEST(SensorLog, WriterRefusesWhatTheReaderWouldRefuse) {
  ScanRecord scan;
  scan.time_s = 2;
  scan.var_range = 0.01;
  scan.var_bearing = 0.001;
  scan.observations.push_back({5.0, 0.1, 3, std::nullopt, std::nullopt});
  OdometryRecord odom;
  odom.time_s = 1;
  LaserScanRecord laser;
  laser.time_s = 3;
  laser.angle_increment_rad = 0.1;
  laser.max_range = 10;
  laser.var_range = 0.01;
  laser.ranges = {1.0, std::numeric_limits<double>::infinity()};
  SensorLog valid;
  valid.records = {odom, scan, laser};
  std::ostringstream ok;
  ASSERT_TRUE(WriteSensorLog(valid, ok).ok());
  struct Case {
    const char* name;
    std::function<void(SensorLog*)> damage;
    const char* message;
  };
  const std::vector<Case> cases = {
      {"truth inf",
       [](SensorLog* l) {
         l->records.emplace_back(TruthRecord{4, Pose2(INFINITY, 0, 0)});
       },
       "record 4: TRUTH x inf: expected a finite number"},
      {"scan sigma 0",
       [](SensorLog* l) { std::get<ScanRecord>(l->records[1]).var_bearing = 0; },
       "record 2: SCAN var_bearing 0: expected a finite positive value"},
      {"scan sigma nan",
       [](SensorLog* l) { std::get<ScanRecord>(l->records[1]).var_range = NAN; },
       "SCAN var_range nan"},
      {"odometry nan",
       [](SensorLog* l) { std::get<OdometryRecord>(l->records[0]).increment = Pose2(NAN, 0, 0); },
       "record 1: ODOM x nan"},
      {"odometry covariance",
       [](SensorLog* l) { std::get<OdometryRecord>(l->records[0]).covariance(1, 1) = -1; },
       "ODOM covariance has a negative variance"},
      {"obs covariance",
       [](SensorLog* l) {
         std::get<ScanRecord>(l->records[1]).observations[0].covariance = Eigen::Matrix2d::Zero();
       },
       "OBS covariance (0 0 0) is not positive definite"},
      {"laser nan reading",
       [](SensorLog* l) { std::get<LaserScanRecord>(l->records[2]).ranges[0] = NAN; },
       "LASER reading 1 nan"},
      {"time backwards",
       [](SensorLog* l) {
         l->records.emplace_back(TruthRecord{0.5, Pose2()});
       },
       "record 4: time goes backwards: 0.5 s after 3 s"},
      {"start inf", [](SensorLog* l) { l->start = Pose2(0, INFINITY, 0); }, "START y inf"},
      {"name with a line break",
       [](SensorLog* l) { l->name = "a\nTRUTH 0 0 0 0"; },
       "NAME: a line break"},
  };
  for (const auto& c : cases) {
    SensorLog log = valid;
    c.damage(&log);
    std::ostringstream out;
    const Status s = WriteSensorLog(log, out);
    ASSERT_FALSE(s.ok()) << c.name;
    EXPECT_THAT(s.message(), HasSubstr(c.message)) << c.name;
    EXPECT_TRUE(out.str().empty()) << c.name;
  }
}

// simulate --speed 1e308 wrote TRUTH inf, which the reader then refused.
TEST(SensorLog, SimulatorOverflowIsRefusedWhenWritten) {
  Simulator::Options o;
  o.steps = 5;
  o.speed = 1e308;
  auto log = Simulator(o).Run();
  if (!log.ok()) GTEST_SKIP() << "the simulator refuses it itself: " << log.status().ToString();
  const std::string path = ::testing::TempDir() + "/sensor_log_overflow.log";
  const Status s = WriteSensorLogFile(*log, path);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.message(), HasSubstr("inf"));
  EXPECT_FALSE(ReadSensorLogFile(path).ok());  // Nothing was written.
}

}  // namespace
}  // namespace fullslam
