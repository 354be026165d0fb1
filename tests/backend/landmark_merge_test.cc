// Landmark merging in Mapper (mapper.h, MergeLandmarks / UndoMerge): the
// GraphSLAM correspondence test on a front end's duplicated landmarks.
#include <cmath>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "backend/landmark_merge.h"
#include "fullslam/backend/mapper.h"
#include "fullslam/geometry/range_bearing.h"

namespace fullslam {
namespace {

using ::testing::HasSubstr;

constexpr Key kFirst = 1000;   // The first copy of each landmark.
constexpr Key kSecond = 2000;  // Where a front end inserted it again.

// A straight drive of `n` poses past `landmarks`, with noisy odometry and
// range–bearing. The first half of the drive sights landmark j as
// kFirst + j, the second half as kSecond + j (the front end lost it and made
// it anew) unless `split` is false; `both_at` poses sight both copies.
struct World {
  std::vector<Pose2> truth;
  std::vector<Eigen::Vector2d> landmarks;
  Eigen::Matrix3d odometry_information = Eigen::Vector3d(400, 400, 2500).asDiagonal();
  Eigen::Matrix2d rb_information = Eigen::Vector2d(100, 2500).asDiagonal();
};

World MakeWorld(std::vector<Eigen::Vector2d> landmarks, int n = 40) {
  World w;
  w.landmarks = std::move(landmarks);
  for (int i = 0; i < n; ++i) w.truth.emplace_back(0.25 * i, 0.0, 0.0);
  return w;
}

// Feeds `w` into `mapper`: copy kFirst + j before pose n/2, kSecond + j from
// it on (or kFirst + j throughout when !split); the poses in `both_at` also
// sight the other copy.
void Feed(const World& w,
          Mapper* mapper,
          bool split = true,
          const std::vector<int>& both_at = {},
          unsigned seed = 3) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> odo(0.0, 0.05), head(0.0, 0.02), range(0.0, 0.1),
      bearing(0.0, 0.02);
  ASSERT_TRUE(mapper->AddPose(0, w.truth[0]).ok());
  const int n = static_cast<int>(w.truth.size());
  for (int i = 0; i < n; ++i) {
    if (i > 0) {
      const Pose2 d = w.truth[i - 1].Between(w.truth[i]);
      const Pose2 z(d.x() + odo(rng), d.y() + odo(rng), d.theta() + head(rng));
      ASSERT_TRUE(mapper->AddOdometry(i - 1, i, z, w.odometry_information).ok());
    }
    for (std::size_t j = 0; j < w.landmarks.size(); ++j) {
      const Eigen::Vector2d z = ObserveRangeBearing(w.truth[i], w.landmarks[j]);
      const Key first = kFirst + j, second = kSecond + j;
      std::vector<Key> ids{(split && i >= n / 2) ? second : first};
      if (std::find(both_at.begin(), both_at.end(), i) != both_at.end()) {
        ids.push_back(ids[0] == first ? second : first);
      }
      for (Key id : ids) {
        ASSERT_TRUE(
            mapper->AddRangeBearing(i, id, z[0] + range(rng), z[1] + bearing(rng), w.rb_information)
                .ok());
      }
    }
  }
}

Mapper::Options MergeOptions() {
  Mapper::Options o;
  o.merge.significance = 0.05;
  o.merge.gating_radius = 3.0;
  return o;
}

TEST(MapperMerge, TwoCopiesOfOneLandmarkBecomeOneAtTheRightPlace) {
  const World w = MakeWorld({{5.0, 2.0}});
  Mapper mapper(MergeOptions());
  Feed(w, &mapper);
  ASSERT_TRUE(mapper.Solve().ok());
  const std::size_t factors_before = mapper.graph().factors().size();
  auto pass = mapper.MergeLandmarks();
  ASSERT_TRUE(pass.ok()) << pass.status().ToString();
  EXPECT_EQ(pass->landmarks, 2u);
  EXPECT_EQ(pass->candidates, 1u);
  EXPECT_EQ(pass->tested, 1u);
  EXPECT_EQ(pass->merged, 1u);
  EXPECT_GE(pass->time_s, pass->covariance_time_s);
  ASSERT_EQ(mapper.merges().size(), 1u);
  const Mapper::MergeRecord& r = mapper.merges()[0];
  EXPECT_EQ(r.kept, kFirst);  // Equal sightings: the smaller id stays.
  EXPECT_EQ(r.removed, kSecond);
  EXPECT_LE(r.d2, internal::Chi2Bound2(0.05));
  EXPECT_EQ(r.moved.size(), 20u);
  EXPECT_EQ(mapper.graph().factors().size(), factors_before + 20);
  EXPECT_EQ(mapper.MergedInto(kSecond), kFirst);
  EXPECT_EQ(mapper.MergedInto(kFirst), kFirst);
  // Every sighting is now on one landmark; the other has none.
  std::size_t on_first = 0, on_second = 0;
  for (const Factor& f : mapper.graph().factors()) {
    if (!f.enabled || f.type != FactorType::kRangeBearing2) continue;
    on_first += f.keys[1] == kFirst ? 1 : 0;
    on_second += f.keys[1] == kSecond ? 1 : 0;
  }
  EXPECT_EQ(on_first, 40u);
  EXPECT_EQ(on_second, 0u);
  ASSERT_TRUE(mapper.Solve().ok());
  // Where the right association puts it (the same measurements, one id
  // throughout), and near the truth (the odometry drifts).
  Mapper known(MergeOptions());
  Feed(w, &known, false);
  ASSERT_TRUE(known.Solve().ok());
  EXPECT_LT((mapper.Point2Estimate(kFirst).value() - known.Point2Estimate(kFirst).value()).norm(),
            1e-4);  // The solver's tolerance: two solves, two paths.
  EXPECT_LT((mapper.Point2Estimate(kFirst).value() - w.landmarks[0]).norm(), 0.2);
  EXPECT_FALSE(mapper.Marginal(kSecond).ok());  // In no enabled factor.
  // A moved sighting cannot be switched back on behind the record's back.
  EXPECT_THAT(mapper.SetFactorEnabled(r.moved[0], true).message(), HasSubstr("UndoMerge"));
  // A second pass finds nothing more to merge.
  auto again = mapper.MergeLandmarks();
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->merged, 0u);
  EXPECT_EQ(again->landmarks, 1u);
}

TEST(MapperMerge, RunsAfterEverySolveWhenEnabled) {
  const World w = MakeWorld({{5.0, 2.0}, {4.0, -2.5}});
  Mapper::Options o = MergeOptions();
  o.merge.enabled = true;
  Mapper mapper(o);
  Feed(w, &mapper);
  ASSERT_TRUE(mapper.Solve().ok());
  ASSERT_EQ(mapper.merge_passes().size(), 1u);
  EXPECT_EQ(mapper.merge_passes()[0].merged, 2u);
  EXPECT_EQ(mapper.MergedInto(kSecond), kFirst);
  EXPECT_EQ(mapper.MergedInto(kSecond + 1), kFirst + 1);
  ASSERT_TRUE(mapper.Solve().ok());
  Mapper known(MergeOptions());
  Feed(w, &known, false);
  ASSERT_TRUE(known.Solve().ok());
  for (Key j = 0; j < 2; ++j) {
    EXPECT_LT((mapper.Point2Estimate(kFirst + j).value() - known.Point2Estimate(kFirst + j).value())
                  .norm(),
              1e-4);  // The solver's tolerance: two solves, two paths.
  }
}

TEST(MapperMerge, RefusesTwoLandmarksSightedInOneScanEvenWhenClose) {
  const World w = MakeWorld({{5.0, 2.0}});
  Mapper mapper(MergeOptions());
  Feed(w, &mapper, true, {10});  // Pose 10 sights both copies.
  ASSERT_TRUE(mapper.Solve().ok());
  EXPECT_LT((mapper.Point2Estimate(kFirst).value() - mapper.Point2Estimate(kSecond).value()).norm(),
            0.2);
  auto pass = mapper.MergeLandmarks();
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ(pass->candidates, 1u);
  EXPECT_EQ(pass->refused_covisible, 1u);
  EXPECT_EQ(pass->tested, 0u);
  EXPECT_EQ(pass->merged, 0u);
  EXPECT_TRUE(mapper.merges().empty());
}

TEST(MapperMerge, RefusesWhenTheChi2TestFails) {
  // Two real landmarks 0.6 m apart, each seen all along, some 10 σ apart in
  // their difference: near enough to be candidates, not one object.
  World w = MakeWorld({{5.0, 2.0}, {5.6, 2.0}});
  Mapper mapper(MergeOptions());
  // Landmark 1 is sighted only in the second half, as kSecond + 1, so the
  // two were never seen together.
  std::mt19937 rng(5);
  std::normal_distribution<double> range(0.0, 0.1), bearing(0.0, 0.02);
  ASSERT_TRUE(mapper.AddPose(0, w.truth[0]).ok());
  for (int i = 0; i < 40; ++i) {
    if (i > 0) {
      ASSERT_TRUE(
          mapper.AddOdometry(i - 1, i, w.truth[i - 1].Between(w.truth[i]), w.odometry_information)
              .ok());
    }
    const std::size_t j = i < 20 ? 0 : 1;
    const Eigen::Vector2d z = ObserveRangeBearing(w.truth[i], w.landmarks[j]);
    const Key id = i < 20 ? kFirst : kSecond + 1;
    ASSERT_TRUE(
        mapper.AddRangeBearing(i, id, z[0] + range(rng), z[1] + bearing(rng), w.rb_information)
            .ok());
  }
  ASSERT_TRUE(mapper.Solve().ok());
  auto pass = mapper.MergeLandmarks();
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ(pass->candidates, 1u);
  EXPECT_EQ(pass->tested, 1u);
  EXPECT_EQ(pass->refused_chi2, 1u);
  EXPECT_EQ(pass->merged, 0u);
}

TEST(MapperMerge, RefusesWhenDescriptorsDisagree) {
  const World w = MakeWorld({{5.0, 2.0}});
  Mapper::Options o = MergeOptions();
  o.merge.descriptor_tolerance = 0.1;
  Mapper mapper(o);
  Feed(w, &mapper);
  ASSERT_TRUE(mapper.AddLandmarkDescriptor(kFirst, 0.30).ok());
  ASSERT_TRUE(mapper.AddLandmarkDescriptor(kSecond, 0.55).ok());
  ASSERT_TRUE(mapper.Solve().ok());
  auto pass = mapper.MergeLandmarks();
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ(pass->refused_descriptor, 1u);
  EXPECT_EQ(pass->merged, 0u);
  // Close enough descriptors merge.
  ASSERT_TRUE(mapper.AddLandmarkDescriptor(kSecond, 0.15).ok());  // Mean 0.35.
  pass = mapper.MergeLandmarks();
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ(pass->merged, 1u);
}

TEST(MapperMerge, UndoRestoresBothLandmarks) {
  const World w = MakeWorld({{5.0, 2.0}});
  Mapper mapper(MergeOptions());
  Feed(w, &mapper);
  ASSERT_TRUE(mapper.Solve().ok());
  const Eigen::Vector2d first = mapper.Point2Estimate(kFirst).value();
  const Eigen::Vector2d second = mapper.Point2Estimate(kSecond).value();
  const Graph before = mapper.graph();
  ASSERT_TRUE(mapper.MergeLandmarks().ok());
  ASSERT_EQ(mapper.merges().size(), 1u);
  ASSERT_TRUE(mapper.UndoMerge(0).ok());
  EXPECT_TRUE(mapper.merges()[0].undone);
  EXPECT_EQ(mapper.MergedInto(kSecond), kSecond);
  EXPECT_LT((mapper.Point2Estimate(kFirst).value() - first).norm(), 1e-12);
  EXPECT_LT((mapper.Point2Estimate(kSecond).value() - second).norm(), 1e-12);
  // The same enabled factors as before the merge; the copies are out for good.
  for (std::size_t k = 0; k < before.factors().size(); ++k) {
    EXPECT_EQ(mapper.graph().factors()[k].enabled, before.factors()[k].enabled) << k;
  }
  for (std::size_t k = before.factors().size(); k < mapper.graph().factors().size(); ++k) {
    EXPECT_FALSE(mapper.graph().factors()[k].enabled);
    EXPECT_FALSE(mapper.SetFactorEnabled(k, true).ok());
  }
  ASSERT_TRUE(mapper.Solve().ok());
  EXPECT_LT((mapper.Point2Estimate(kFirst).value() - first).norm(), 1e-6);
  EXPECT_LT((mapper.Point2Estimate(kSecond).value() - second).norm(), 1e-6);
  EXPECT_TRUE(mapper.Marginal(kSecond).ok());
  EXPECT_FALSE(mapper.UndoMerge(0).ok());  // Undone already.
  EXPECT_FALSE(mapper.UndoMerge(1).ok());  // No such merge.
}

TEST(MapperMerge, UndoIsRefusedWhileALaterMergeInvolvesTheLandmark) {
  // Three copies of one landmark, one per third of the drive.
  const World w = MakeWorld({{5.0, 2.0}}, 60);
  Mapper mapper(MergeOptions());
  Feed(w, &mapper);  // kFirst for poses < 30, kSecond from 30.
  // Re-label poses 45.. as a third copy, by hand: sightings of kThird.
  constexpr Key kThird = 3000;
  std::mt19937 rng(9);
  std::normal_distribution<double> range(0.0, 0.1), bearing(0.0, 0.02);
  for (int i = 45; i < 60; ++i) {
    for (std::size_t k = 0; k < mapper.graph().factors().size(); ++k) {
      const Factor& f = mapper.graph().factors()[k];
      if (f.type == FactorType::kRangeBearing2 && f.keys[0] == static_cast<Key>(i)) {
        ASSERT_TRUE(mapper.RemoveFactor(k).ok());
      }
    }
    const Eigen::Vector2d z = ObserveRangeBearing(w.truth[i], w.landmarks[0]);
    ASSERT_TRUE(
        mapper.AddRangeBearing(i, kThird, z[0] + range(rng), z[1] + bearing(rng), w.rb_information)
            .ok());
  }
  ASSERT_TRUE(mapper.Solve().ok());
  for (int pass = 0; pass < 3 && mapper.merges().size() < 2; ++pass) {
    ASSERT_TRUE(mapper.MergeLandmarks().ok());
    ASSERT_TRUE(mapper.Solve().ok());
  }
  ASSERT_EQ(mapper.merges().size(), 2u);
  EXPECT_EQ(mapper.MergedInto(kThird), kFirst);
  EXPECT_EQ(mapper.MergedInto(kSecond), kFirst);
  EXPECT_THAT(mapper.UndoMerge(0).message(), HasSubstr("undo it first"));
  ASSERT_TRUE(mapper.UndoMerge(1).ok());
  ASSERT_TRUE(mapper.UndoMerge(0).ok());
  EXPECT_EQ(mapper.MergedInto(kSecond), kSecond);
  EXPECT_EQ(mapper.MergedInto(kThird), kThird);
}

TEST(MapperMerge, OptionsAreChecked) {
  Mapper::Options o;
  o.merge.significance = 1.0;
  EXPECT_THAT(o.Validate().message(), HasSubstr("merge.significance"));
  o = Mapper::Options();
  o.merge.gating_radius = 0.0;
  EXPECT_THAT(o.Validate().message(), HasSubstr("merge.gating_radius"));
  o = Mapper::Options();
  o.merge.descriptor_tolerance = NAN;
  EXPECT_THAT(o.Validate().message(), HasSubstr("merge.descriptor_tolerance"));
  Mapper bad(o);
  EXPECT_FALSE(bad.MergeLandmarks().ok());
  EXPECT_TRUE(Mapper::Options().Validate().ok());
}

TEST(MapperMerge, NearPairsFindsExactlyThePairsWithinTheRadius) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-20.0, 20.0);
  std::vector<Eigen::Vector2d> points;
  for (int i = 0; i < 400; ++i) points.emplace_back(u(rng), u(rng));
  const double radius = 1.5;
  std::vector<std::pair<std::size_t, std::size_t>> brute;
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (std::size_t j = i + 1; j < points.size(); ++j) {
      if ((points[i] - points[j]).norm() <= radius) brute.emplace_back(i, j);
    }
  }
  EXPECT_EQ(internal::NearPairs(points, radius), brute);
  EXPECT_NEAR(internal::Chi2Bound2(0.05), 5.991464547, 1e-8);
}

TEST(MapperMerge, JointMarginalsOfManyGroupsMatchOneJointMarginalEach) {
  // Few groups take solves per column, many the selected inverse: both must
  // give the Covariance path's answer.
  const World w = MakeWorld({{5.0, 2.0}, {4.0, -2.5}, {7.0, 1.0}});
  Mapper mapper(MergeOptions());
  Feed(w, &mapper);
  ASSERT_TRUE(mapper.Solve().ok());
  std::vector<std::vector<Key>> few{{kFirst, kSecond + 1}}, many;
  for (Key a : {kFirst, kFirst + 1, kFirst + 2, kSecond, kSecond + 1, kSecond + 2}) {
    for (Key p = 0; p < 40; p += 3) many.push_back({a, p});
  }
  for (const auto& groups : {few, many}) {
    auto joint = mapper.JointMarginals(groups);
    ASSERT_TRUE(joint.ok()) << joint.status().ToString();
    ASSERT_EQ(joint->size(), groups.size());
    for (std::size_t g = 0; g < groups.size(); ++g) {
      const Eigen::MatrixXd one = mapper.JointMarginal(groups[g]).value();
      EXPECT_LT(((*joint)[g] - one).norm(), 1e-9 * (1.0 + one.norm())) << g;
    }
  }
}

TEST(MapperMerge, TheMarginalsBoundIsBelowTheJointTest) {
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::Matrix4d a;
    for (int i = 0; i < 16; ++i) a(i / 4, i % 4) = n(rng);
    const Eigen::Matrix4d joint = a * a.transpose() + 1e-3 * Eigen::Matrix4d::Identity();
    Eigen::Matrix4d diagonal = Eigen::Matrix4d::Zero();
    diagonal.block<2, 2>(0, 0) = joint.block<2, 2>(0, 0);
    diagonal.block<2, 2>(2, 2) = joint.block<2, 2>(2, 2);
    const Eigen::Vector2d xa(n(rng), n(rng)), xb(n(rng), n(rng));
    const internal::PairTest t = internal::TestPair(xa, xb, joint);
    ASSERT_TRUE(t.valid);
    EXPECT_LE(internal::D2LowerBound(xa, xb, diagonal), t.d2 * (1 + 1e-9) + 1e-12) << trial;
  }
}

}  // namespace
}  // namespace fullslam
