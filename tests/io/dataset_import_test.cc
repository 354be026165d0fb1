// The imports checked against the data's own references (issue: simulator,
// sensor-log format and the real range-bearing datasets). Skip without data.
#include "fullslam/io/dataset_import.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <Eigen/Geometry>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "testing/datasets.h"

namespace fullslam {
namespace {

// An import must read back through the log reader unchanged.
void ExpectReadsBack(const SensorLog& log) {
  std::ostringstream out;
  ASSERT_TRUE(WriteSensorLog(log, out).ok());
  std::istringstream in(out.str());
  auto back = ReadSensorLog(in, "import");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->records.size(), log.records.size());
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? NAN : v[v.size() / 2];
}

TEST(UtiasImport, PairDistancesMatchLandmarkGroundTruth) {
  const std::string dir = testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(dir);
  ImportReport report;
  UtiasOptions options;
  auto log = ImportUtias(dir + "/range_bearing/mrclam/MRCLAM_Dataset1", options, &report);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_EQ(log->landmarks.size(), 15u);
  ExpectReadsBack(*log);
  // Observations within 0.1 s of each other see the robot in (nearly) one
  // place: the law of cosines gives the landmarks' distance without any pose.
  std::vector<std::pair<double, Observation>> obs;
  for (const auto& r : log->records) {
    if (const auto* s = std::get_if<ScanRecord>(&r)) {
      for (const auto& o : s->observations) obs.emplace_back(s->time_s, o);
    }
  }
  std::vector<double> errors;
  for (std::size_t i = 0; i < obs.size(); ++i) {
    for (std::size_t j = i + 1; j < obs.size() && obs[j].first - obs[i].first < 0.1; ++j) {
      const Observation& a = obs[i].second;
      const Observation& b = obs[j].second;
      if (a.true_id == b.true_id) continue;
      const double implied =
          std::sqrt(a.range * a.range + b.range * b.range -
                    2 * a.range * b.range * std::cos(a.bearing_rad - b.bearing_rad));
      const double truth = (log->landmarks.at(a.true_id) - log->landmarks.at(b.true_id)).norm();
      errors.push_back(std::abs(implied - truth));
    }
  }
  ASSERT_GT(errors.size(), 100u);
  const double median = Median(errors);
  RecordProperty("pairs", static_cast<int>(errors.size()));
  RecordProperty("median_error_m", std::to_string(median));
  // Within the sensor noise: ~√2 · σ_r for a pair (σ_r ≈ 0.1 m).
  EXPECT_LT(median, 0.2) << errors.size() << " pairs";
}

TEST(VictoriaParkImport, DeadReckoningStaysNearGpsOverTheFirstMinute) {
  const std::string dir = testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(dir);
  ImportReport report;
  auto log = ImportVictoriaPark(dir + "/landmark2d/victoria_park", VictoriaParkOptions(), &report);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  ExpectReadsBack(*log);
  const double t0 = *log->start_time_s;
  Pose2 pose = *log->start;
  std::vector<Eigen::Vector2d> dr, gps;
  for (const auto& r : log->records) {
    if (RecordTime(r) > t0 + 60) break;
    if (const auto* o = std::get_if<OdometryRecord>(&r)) pose = pose * o->increment;
    if (const auto* p = std::get_if<PositionRecord>(&r)) {
      dr.push_back(pose.translation());
      gps.push_back(p->position);
    }
  }
  ASSERT_GT(dr.size(), 100u);
  // Rigid 2D fit of dead reckoning onto GPS (GPS has its own frame).
  Eigen::Vector2d mean_d = Eigen::Vector2d::Zero(), mean_g = Eigen::Vector2d::Zero();
  for (std::size_t i = 0; i < dr.size(); ++i) {
    mean_d += dr[i];
    mean_g += gps[i];
  }
  mean_d /= static_cast<double>(dr.size());
  mean_g /= static_cast<double>(dr.size());
  double sxx = 0, sxy = 0;
  for (std::size_t i = 0; i < dr.size(); ++i) {
    const Eigen::Vector2d a = dr[i] - mean_d, b = gps[i] - mean_g;
    sxx += a.dot(b);
    sxy += a.x() * b.y() - a.y() * b.x();
  }
  const double angle = std::atan2(sxy, sxx);
  const Eigen::Matrix2d R = Eigen::Rotation2Dd(angle).toRotationMatrix();
  double sum = 0, travelled = 0;
  for (std::size_t i = 0; i < dr.size(); ++i) {
    sum += (R * (dr[i] - mean_d) + mean_g - gps[i]).squaredNorm();
    if (i > 0) travelled += (gps[i] - gps[i - 1]).norm();
  }
  const double rms = std::sqrt(sum / static_cast<double>(dr.size()));
  RecordProperty("rms_m", std::to_string(rms));
  RecordProperty("travelled_m", std::to_string(travelled));
  EXPECT_GT(travelled, 50.0);
  EXPECT_LT(rms, 0.05 * travelled) << "rms " << rms << " m over " << travelled << " m";
}

TEST(VictoriaParkImport, NearbyTreesAreReobservedConsistently) {
  const std::string dir = testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(dir);
  auto log = ImportVictoriaPark(dir + "/landmark2d/victoria_park", VictoriaParkOptions(), nullptr);
  ASSERT_TRUE(log.ok());
  // Trees within 15 m, in consecutive scans less than 0.5 s apart, placed in
  // the world by dead reckoning: each has a detection of the next scan close by.
  Pose2 pose = *log->start;
  std::vector<Eigen::Vector2d> previous;
  double previous_time = -1;
  std::vector<double> gaps;
  for (const auto& r : log->records) {
    if (const auto* o = std::get_if<OdometryRecord>(&r)) pose = pose * o->increment;
    const auto* s = std::get_if<ScanRecord>(&r);
    if (s == nullptr) continue;
    std::vector<Eigen::Vector2d> now;
    for (const auto& obs : s->observations) {
      if (obs.range > 15) continue;
      now.push_back(pose.TransformFrom(
          obs.range * Eigen::Vector2d(std::cos(obs.bearing_rad), std::sin(obs.bearing_rad))));
    }
    if (s->time_s - previous_time < 0.5) {
      for (const auto& p : previous) {
        double best = 1e9;
        for (const auto& q : now) best = std::min(best, (p - q).norm());
        if (best < 1e8) gaps.push_back(best);
      }
    }
    previous = now;
    previous_time = s->time_s;
  }
  ASSERT_GT(gaps.size(), 1000u);
  const double median = Median(gaps);
  std::size_t within = 0;
  for (double g : gaps) within += g < 1.0;
  const double fraction = static_cast<double>(within) / static_cast<double>(gaps.size());
  RecordProperty("median_gap_m", std::to_string(median));
  RecordProperty("fraction_within_1m", std::to_string(fraction));
  EXPECT_LT(median, 0.5);
  EXPECT_GT(fraction, 0.8);
}

// Trees within 15 m placed in the world by dead reckoning from two scans
// 1–4 s apart across a turn (> 0.3 rad): the median gap from each tree of the
// first scan to the nearest of the second. A wrong laser offset shows here
// (the laser's path is then off by an amount that turns with the heading),
// not between consecutive scans.
double MedianGapAcrossTurns(const SensorLog& log) {
  struct Scan {
    double time_s;
    Pose2 pose;
    std::vector<Eigen::Vector2d> trees;
  };
  std::vector<Scan> scans;
  Pose2 pose = *log.start;
  for (const auto& r : log.records) {
    if (const auto* o = std::get_if<OdometryRecord>(&r)) pose = pose * o->increment;
    const auto* s = std::get_if<ScanRecord>(&r);
    if (s == nullptr) continue;
    Scan scan{s->time_s, pose, {}};
    for (const auto& obs : s->observations) {
      if (obs.range > 15) continue;
      scan.trees.push_back(pose.TransformFrom(
          obs.range * Eigen::Vector2d(std::cos(obs.bearing_rad), std::sin(obs.bearing_rad))));
    }
    scans.push_back(std::move(scan));
  }
  std::vector<double> gaps;
  for (std::size_t i = 0; i < scans.size(); i += 5) {
    for (std::size_t j = i + 1; j < scans.size() && scans[j].time_s - scans[i].time_s < 4; ++j) {
      if (scans[j].time_s - scans[i].time_s < 1) continue;
      if (std::abs(WrapAngle(scans[j].pose.theta() - scans[i].pose.theta())) < 0.3) continue;
      for (const auto& p : scans[i].trees) {
        double best = 1e9;
        for (const auto& q : scans[j].trees) best = std::min(best, (p - q).norm());
        if (best < 5) gaps.push_back(best);
      }
      break;
    }
  }
  EXPECT_GT(gaps.size(), 200u);
  return Median(gaps);
}

TEST(VictoriaParkImport, TreesStayPutAcrossTurns) {
  const std::string dir = testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(dir);
  auto log = ImportVictoriaPark(dir + "/landmark2d/victoria_park", VictoriaParkOptions(), nullptr);
  ASSERT_TRUE(log.ok());
  // The laser at a = 0.95 m from the rear axle (the offset measured from the
  // front axle taken as from the rear) instead of L + a = 3.78 m.
  VictoriaParkOptions front;
  front.a = 0.95 - front.L;
  auto wrong = ImportVictoriaPark(dir + "/landmark2d/victoria_park", front, nullptr);
  ASSERT_TRUE(wrong.ok());
  const double right_gap = MedianGapAcrossTurns(*log);
  const double wrong_gap = MedianGapAcrossTurns(*wrong);
  RecordProperty("median_gap_m", std::to_string(right_gap));
  RecordProperty("median_gap_front_offset_m", std::to_string(wrong_gap));
  // Measured: 0.25 m against 1.13 m.
  EXPECT_LT(right_gap, 0.5);
  EXPECT_LT(right_gap, 0.5 * wrong_gap) << right_gap << " vs " << wrong_gap;
}

TEST(FreiburgImport, ReadsEveryStepWithKnownIds) {
  const std::string dir = testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(dir);
  auto log =
      ImportFreiburg(dir + "/range_bearing/freiburg_ekf_slam_sim", FreiburgOptions(), nullptr);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_EQ(log->NumMotions(), 331u);
  EXPECT_EQ(log->landmarks.size(), 9u);
  EXPECT_GT(log->NumObservations(), 1200u);  // 1212 less the negative ranges.
  ExpectReadsBack(*log);
  for (const auto& r : log->records) {
    if (const auto* s = std::get_if<ScanRecord>(&r)) {
      for (const auto& o : s->observations) EXPECT_EQ(log->landmarks.count(o.true_id), 1u);
    }
  }
}

// A small CARMEN log in the corrected logs' shape: odometry, a scan, the
// re-anchoring ODOM stamped 0 at the scan's corrected pose, more odometry.
TEST(CarmenImport, ReadsScansTruthAndOdometryWithoutTheReanchoringJumps) {
  const std::string path = ::testing::TempDir() + "/small_carmen.log";
  {
    std::ofstream out(path);
    out << "# message formats\nPARAM robot_frontlaser_offset 0.0 nohost 0\n"
           "ODOM 0 0 0 0 0 0 0.5 pippo 0.5\n"
           "ODOM 1 0 0 0 0 0 1.0 pippo 1.0\n"
           "FLASER 3 1.5 81.83 2.5 5 6 0.1 5 6 0.1 1.0 pippo 1.0\n"
           "ODOM 5 6 0.1 0 0 0 0 pippo 0\n"
           "NEFF 15\n"
           "ODOM 5.5 6 0.1 0 0 0 0.9 pippo 0.9\n"  // Stamp jitter: held at 1.0.
           "ODOM 6 6 0.1 0 0 0 1.5 pippo 1.5\n"
           "FLASER 3 1 2 3 6.2 6.1 0.12 6.2 6.1 0.12 2.0 pippo 2.0\n";
  }
  ImportReport report;
  auto log = ImportCarmen(path, CarmenOptions(), &report);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  ExpectReadsBack(*log);
  EXPECT_EQ(log->NumLaserScans(), 2u);
  ASSERT_TRUE(log->start.has_value());
  EXPECT_DOUBLE_EQ(log->start->x(), 5.0);
  // Two increments (5 → 5.5 → 6 along the x axis rotated by 0.1), none for the anchor.
  std::vector<OdometryRecord> odometry;
  std::vector<LaserScanRecord> scans;
  std::vector<double> times;
  for (const auto& r : log->records) {
    times.push_back(RecordTime(r));
    if (const auto* o = std::get_if<OdometryRecord>(&r)) odometry.push_back(*o);
    if (const auto* s = std::get_if<LaserScanRecord>(&r)) scans.push_back(*s);
  }
  EXPECT_TRUE(std::is_sorted(times.begin(), times.end()));
  ASSERT_EQ(odometry.size(), 2u);
  EXPECT_NEAR(odometry[0].increment.x(), 0.5 * std::cos(0.1), 1e-12);
  EXPECT_NEAR(odometry[0].increment.y(), -0.5 * std::sin(0.1), 1e-12);
  EXPECT_GT(odometry[0].covariance(0, 0), 0.0);
  ASSERT_EQ(scans.size(), 2u);
  EXPECT_FALSE(LaserScanRecord::IsReturn(scans[0].ranges[1]));  // 81.83: no return.
  EXPECT_DOUBLE_EQ(scans[0].angle_min_rad, -kPi / 2);
  EXPECT_DOUBLE_EQ(scans[0].angle_increment_rad, kPi / 2);  // 3 beams over 180°.
  const std::string notes = [&] {
    std::string all;
    for (const auto& n : report.notes) all += n + "\n";
    return all;
  }();
  EXPECT_NE(notes.find("1 ODOM messages restart the odometry"), std::string::npos) << notes;
  EXPECT_NE(notes.find("1 timestamps went backwards"), std::string::npos) << notes;
  EXPECT_TRUE(ImportCarmen(path, CarmenOptions(), nullptr).ok());  // The report is optional.
}

// The odometry's noise is a random walk: one stretch logged as one ODOM
// step or as ten gets the same composed variance (to the floors), where a
// per-record σ linear in the distance would give ten times less variance.
TEST(CarmenImport, OdometryVarianceDoesNotDependOnTheLoggingRate) {
  const auto composed_variance = [](int records) {
    const std::string path =
        ::testing::TempDir() + "/rate_carmen_" + std::to_string(records) + ".log";
    {
      std::ofstream out(path);
      // The scan, then the corrected logs' re-anchoring ODOM (stamped 0).
      out << "FLASER 3 1 2 3 0 0 0 0 0 0 1.0 pippo 1.0\nODOM 0 0 0 0 0 0 0 pippo 0\n";
      for (int i = 1; i <= records; ++i) {
        const double f = static_cast<double>(i) / records;
        out << "ODOM " << 2.0 * f << " 0 " << 0.5 * f << " 0 0 0 " << 1.0 + f << " pippo 1\n";
      }
      out << "FLASER 3 1 2 3 2 0 0.5 2 0 0.5 2.5 pippo 2.5\n";
    }
    CarmenOptions options;
    options.xy_floor = 0.0;
    options.theta_floor = 0.0;
    auto log = ImportCarmen(path, options, nullptr);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    if (!log.ok()) {
      ADD_FAILURE() << log.status().ToString();
      return sum;
    }
    for (const auto& r : log->records) {
      if (const auto* o = std::get_if<OdometryRecord>(&r)) sum += o->covariance.diagonal();
    }
    return sum;
  };
  const Eigen::Vector3d one = composed_variance(1), ten = composed_variance(10);
  // The steps are collinear: their distances and turns add up to the one
  // step's exactly.
  EXPECT_NEAR(ten.x() / one.x(), 1.0, 1e-9);
  EXPECT_NEAR(ten.z() / one.z(), 1.0, 1e-9);
  const CarmenOptions o;
  const double d = 2.0, turn = 0.5;
  EXPECT_NEAR(one.x(),
              o.xy_per_sqrt_m * o.xy_per_sqrt_m * d + o.xy_per_sqrt_rad * o.xy_per_sqrt_rad * turn,
              1e-12);
}

// Stamps printed too coarsely to tell messages apart are spread up to the
// next stamp; a run at the end of the log, with no next stamp, at the
// log's mean message interval, so every scan keeps a time of its own.
TEST(CarmenImport, ARunOfEqualStampsAtTheEndIsSpreadToo) {
  const std::string path = ::testing::TempDir() + "/coarse_carmen.log";
  {
    std::ofstream out(path);
    out << "FLASER 3 1 2 3 0 0 0 0 0 0 10 pippo 10\n"
           "ODOM 0.1 0 0 0 0 0 20 pippo 20\n"
           "FLASER 3 1 2 3 0.1 0 0 0.1 0 0 20 pippo 20\n"
           "ODOM 0.2 0 0 0 0 0 30 pippo 30\n"
           "FLASER 3 1 2 3 0.2 0 0 0.2 0 0 30 pippo 30\n"
           "ODOM 0.3 0 0 0 0 0 30 pippo 30\n"
           "FLASER 3 1 2 3 0.3 0 0 0.3 0 0 30 pippo 30\n";
  }
  ImportReport report;
  auto log = ImportCarmen(path, CarmenOptions(), &report);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  std::vector<double> scan_times;
  for (const auto& r : log->records) {
    if (const auto* s = std::get_if<LaserScanRecord>(&r)) scan_times.push_back(s->time_s);
  }
  ASSERT_EQ(scan_times.size(), 4u);
  for (std::size_t i = 1; i < scan_times.size(); ++i) {
    EXPECT_GT(scan_times[i], scan_times[i - 1]) << i;
  }
  bool noted = false;
  for (const auto& n : report.notes) noted |= n.find("the run at the end") != std::string::npos;
  EXPECT_TRUE(noted);
  // A log whose only coarse run is in the middle says nothing of an end run.
  {
    std::ofstream out(path);
    out << "FLASER 3 1 2 3 0 0 0 0 0 0 10 pippo 10\n"
           "ODOM 0.1 0 0 0 0 0 10 pippo 10\n"
           "FLASER 3 1 2 3 0.1 0 0 0.1 0 0 20 pippo 20\n";
  }
  ImportReport middle;
  ASSERT_TRUE(ImportCarmen(path, CarmenOptions(), &middle).ok());
  for (const auto& n : middle.notes)
    EXPECT_EQ(n.find("the run at the end"), std::string::npos) << n;
}

TEST(CarmenImport, BadLinesNameFileAndLine) {
  const std::string path = ::testing::TempDir() + "/bad_carmen.log";
  {
    std::ofstream out(path);
    out << "ODOM 0 0 0 0 0 0 0.5 pippo 0.5\nFLASER 3 1 2 3 0 0\n";
  }
  auto log = ImportCarmen(path, CarmenOptions(), nullptr);
  ASSERT_FALSE(log.ok());
  EXPECT_NE(log.status().message().find(path + ":2: FLASER with 3 beams needs 13 values"),
            std::string::npos)
      << log.status().ToString();
  EXPECT_FALSE(ImportCarmen("/nonexistent.log.gz", CarmenOptions(), nullptr).ok());
}

// The real Intel log: every scan, odometry that is its own (not the
// corrections), within Intel's known odometry quality.
TEST(CarmenImport, IntelOdometryIsRawOdometry) {
  const std::string dir = testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(dir);
  ImportReport report;
  auto log = ImportCarmen(dir + "/laser2d/intel-corrected.log.gz", CarmenOptions(), &report);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_EQ(log->NumLaserScans(), 910u);
  // Odometry composed between scans against the corrected poses.
  Pose2 motion, previous;
  bool have = false;
  std::vector<double> translation_errors;
  for (const auto& r : log->records) {
    if (const auto* o = std::get_if<OdometryRecord>(&r)) motion = motion * o->increment;
    if (const auto* t = std::get_if<TruthRecord>(&r)) {
      if (have) {
        const Pose2 truth = previous.Inverse() * t->pose;
        translation_errors.push_back((truth.translation() - motion.translation()).norm());
      }
      previous = t->pose;
      motion = Pose2();
      have = true;
    }
  }
  ASSERT_EQ(translation_errors.size(), 909u);
  const double median = Median(translation_errors);
  EXPECT_GT(median, 0.01);  // Not the corrections themselves…
  EXPECT_LT(median, 0.1);   // …but close to them: 5 cm per 0.55 m step.
}

// A small MRCLAM folder: uneven command rows and one scan between them.
std::string WriteTinyMrclam() {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("fullslam_tiny_mrclam_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "Barcodes.dat") << "# subject barcode\n1 5\n6 63\n";
  std::ofstream(dir / "Landmark_Groundtruth.dat") << "# id x y\n6 1.0 2.0\n";
  std::ofstream(dir / "Robot1_Odometry.dat")
      << "# t v w\n0.0 0.1 0.2\n0.01 0.1 0.2\n0.03 0.2 0.1\n0.33 0.2 0.0\n1.0 0.0 0.0\n";
  std::ofstream(dir / "Robot1_Measurement.dat") << "# t barcode r b\n0.2 63 2.0 0.1\n";
  return dir.string();
}

// Σ dt² var over the VEL records: the variance the records add up to.
std::pair<double, double> SummedVelocityVariance(const SensorLog& log, double* span) {
  double v = 0.0, w = 0.0;
  *span = 0.0;
  for (const auto& r : log.records) {
    if (const auto* vel = std::get_if<VelocityRecord>(&r)) {
      v += vel->dt_s * vel->dt_s * vel->var_v;
      w += vel->dt_s * vel->dt_s * vel->var_omega;
      *span += vel->dt_s;
    }
  }
  return {v, w};
}

TEST(UtiasImport, WhiteMotionNoiseGrowsWithTimeNotWithRecords) {
  const std::string dir = WriteTinyMrclam();
  UtiasOptions options;
  ASSERT_EQ(options.motion_noise, MotionNoise::kWhite);  // The default.
  auto white = ImportUtias(dir, options, nullptr);
  ASSERT_TRUE(white.ok()) << white.status().ToString();
  double span = 0.0;
  const auto [v, w] = SummedVelocityVariance(*white, &span);
  // Four commands over 1 s, the third split at the scan (0.2 s): the
  // variance is σ² · 1 s whatever the cut.
  EXPECT_NEAR(span, 1.0, 1e-12);
  EXPECT_NEAR(v, options.sigma_v * options.sigma_v * span, 1e-15);
  EXPECT_NEAR(w, options.sigma_omega * options.sigma_omega * span, 1e-15);
  options.motion_noise = MotionNoise::kPerRecord;
  auto per_record = ImportUtias(dir, options, nullptr);
  ASSERT_TRUE(per_record.ok()) << per_record.status().ToString();
  const auto [v2, w2] = SummedVelocityVariance(*per_record, &span);
  // Σ dt² σ² over the records 0.01, 0.02, 0.17, 0.13 (the split), 0.67 s.
  const double sum_dt2 = 0.01 * 0.01 + 0.02 * 0.02 + 0.17 * 0.17 + 0.13 * 0.13 + 0.67 * 0.67;
  EXPECT_NEAR(w2, options.sigma_omega * options.sigma_omega * sum_dt2, 1e-12);
  EXPECT_LT(v2, v);
  std::filesystem::remove_all(dir);
}

TEST(DatasetImport, MissingFilesAreClearErrors) {
  auto log = ImportUtias("/nonexistent", UtiasOptions(), nullptr);
  ASSERT_FALSE(log.ok());
  EXPECT_NE(log.status().message().find("cannot open '/nonexistent/Robot1_Odometry.dat'"),
            std::string::npos);
}

// The importers' failure cases of the issue "Reliability II".
Result<SensorLog> ImportCarmenText(const std::string& text) {
  std::istringstream in(text);
  return ImportCarmen(in, "test.log", CarmenOptions(), nullptr);
}

const char* const kCarmenTail = " 5 6 0.1 5 6 0.1 1.0 pippo 1.0\n";

TEST(CarmenImport, TextStreamReadsLikeAFile) {
  auto log = ImportCarmenText(std::string("FLASER 3 1 2 3") + kCarmenTail);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_EQ(log->NumLaserScans(), 1u);
}

// Announcing 5 beams but carrying 180 readings was read as a 5-beam scan
// posed at readings 6..8.
TEST(CarmenImport, ReadingCountMustMatchTheAnnouncedBeams) {
  std::string line = "FLASER 5";
  for (int k = 0; k < 180; ++k) line += " 1.5";
  auto log = ImportCarmenText(line + kCarmenTail);
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(),
              ::testing::HasSubstr("test.log:1: FLASER with 5 beams needs 15 values, found 190"));
  log = ImportCarmenText("ODOM 0 0 0 0 0 0 0.5 pippo 0.5 extra\n");
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(),
              ::testing::HasSubstr("test.log:1: ODOM needs 9 values, found 10"));
}

TEST(CarmenImport, BadBeamCountIsEchoedCapped) {
  auto log = ImportCarmenText("FLASER " + std::string(5000, '9') + kCarmenTail);
  ASSERT_FALSE(log.ok());
  EXPECT_LT(log.status().message().size(), 300u);
  EXPECT_THAT(log.status().message(), ::testing::HasSubstr("…(5000 bytes)"));
}

TEST(CarmenImport, Utf8ByteOrderMarkIsSkipped) {
  auto log = ImportCarmenText(std::string("\xEF\xBB\xBF"
                                          "FLASER 3 1 2 3") +
                              kCarmenTail);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
}

// Poses near the double range make increments that are not finite: the
// import refuses the log instead of handing on (or writing) inf.
TEST(CarmenImport, NonFiniteResultIsRefused) {
  auto log = ImportCarmenText(
      "FLASER 3 1 2 3 1e308 0 0 1e308 0 0 1.0 h 1.0\n"
      "ODOM 1e308 0 0 0 0 0 1.5 h 1.5\nODOM -1e308 0 0 0 0 0 2.0 h 2.0\n");
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(), ::testing::HasSubstr("breaks the sensor-log rules"));
}

TEST(DatasetImport, DirectoryAsAFileIsAnErrorThatSaysSo) {
  auto log = ImportCarmen(::testing::TempDir(), CarmenOptions(), nullptr);
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(), ::testing::HasSubstr(": is a directory"));
  const std::string dir = ::testing::TempDir() + "/freiburg_dir_case";
  std::filesystem::create_directories(dir + "/world.dat");
  auto freiburg = ImportFreiburg(dir, FreiburgOptions(), nullptr);
  ASSERT_FALSE(freiburg.ok());
  EXPECT_THAT(freiburg.status().message(), ::testing::HasSubstr("world.dat: is a directory"));
  std::filesystem::remove_all(dir);
}

// Ids in the numeric tables are read as doubles: 6.5 was truncated to 6.
TEST(DatasetImport, IdColumnsMustHoldWholeNumbers) {
  const std::string dir = ::testing::TempDir() + "/freiburg_id_case";
  std::filesystem::create_directories(dir);
  {
    std::ofstream(dir + "/world.dat") << "\xEF\xBB\xBF"
                                         "1 2 3\n6.5 1 2\n";
    std::ofstream(dir + "/sensor_data.dat") << "ODOMETRY 0 1 0\n";
  }
  auto log = ImportFreiburg(dir, FreiburgOptions(), nullptr);
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(),
              ::testing::HasSubstr("world.dat:2: column 1 6.5: expected an integer id"));
  std::ofstream(dir + "/world.dat") << "1 2 3\n1e10 1 2\n";
  log = ImportFreiburg(dir, FreiburgOptions(), nullptr);
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(),
              ::testing::HasSubstr("column 1 1e+10: expected an integer id"));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fullslam
