// Back-end sighting re-association (slam/graph_association.h) and the
// association score both decision sets are measured with
// (eval/association_score.h).
#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "fullslam/backend/mapper.h"
#include "fullslam/eval/association_score.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/slam/graph_association.h"

namespace fullslam {
namespace {

constexpr Key kA = 1000, kB = 1001;
const Eigen::Vector2d kPointA(4.0, 2.0), kPointB(4.0, -2.0);
const Eigen::Matrix2d kRbInformation =
    Eigen::Vector2d(400, 10000).asDiagonal();  // σ 5 cm, 0.01 rad.

// The kernel a pipeline puts on its sightings (OnlineSlam's landmark_robust):
// without one, a swap of two landmarks 4 m apart bends the whole path.
RobustLoss Kernel() {
  RobustLoss k;
  k.kernel = RobustKernel::kCauchy;
  k.scale = 1.0;
  return k;
}

struct Drive {
  Mapper mapper;
  std::vector<FactorId> sightings_of_a, sightings_of_b;  // Per pose.
};

// 30 poses along x, each sighting A and B with small noise; at `swap_at`
// the two sightings go to the wrong landmarks (a planted swap).
Drive MakeDrive(int swap_at, unsigned seed = 3) {
  Drive d;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n_r(0.0, 0.05), n_b(0.0, 0.01), n_o(0.0, 0.005);
  const Eigen::Matrix3d odometry_information = Eigen::Vector3d(4e4, 4e4, 4e4).asDiagonal();
  EXPECT_TRUE(d.mapper.AddPose(0, Pose2()).ok());
  for (int i = 0; i < 30; ++i) {
    const Pose2 truth(0.2 * i, 0.0, 0.0);
    if (i > 0) {
      const Pose2 z(0.2 + n_o(rng), n_o(rng), n_o(rng));
      EXPECT_TRUE(d.mapper.AddOdometry(i - 1, i, z, odometry_information).ok());
    }
    const Eigen::Vector2d za = ObserveRangeBearing(truth, kPointA);
    const Eigen::Vector2d zb = ObserveRangeBearing(truth, kPointB);
    const bool swap = i == swap_at;
    auto fa = d.mapper.AddRangeBearing(
        i, swap ? kB : kA, za(0) + n_r(rng), za(1) + n_b(rng), kRbInformation, Kernel());
    auto fb = d.mapper.AddRangeBearing(
        i, swap ? kA : kB, zb(0) + n_r(rng), zb(1) + n_b(rng), kRbInformation, Kernel());
    EXPECT_TRUE(fa.ok() && fb.ok());
    d.sightings_of_a.push_back(*fa);
    d.sightings_of_b.push_back(*fb);
  }
  return d;
}

SightingReassociation::Options Enabled() {
  SightingReassociation::Options o;
  o.enabled = true;
  o.gating_radius = 6.0;  // A and B are 4 m apart: both are candidates.
  return o;
}

TEST(SightingReassociationTest, FixesAPlantedSwap) {
  Drive d = MakeDrive(/*swap_at=*/20);
  ASSERT_TRUE(d.mapper.Solve().ok());
  SightingReassociation r(Enabled());
  auto pass = r.Pass(&d.mapper, {});
  ASSERT_TRUE(pass.ok()) << pass.status().message();
  EXPECT_EQ(pass->moved, 2u);
  EXPECT_GE(pass->scans, 1u);  // And any right sighting in its 1% tail.
  EXPECT_EQ(pass->new_landmarks + pass->switched_off, 0u);
  // The sighting of A planted on B now lives on A, and the other way round.
  const auto& factors = d.mapper.graph().factors();
  const FactorId a_now = r.Current(d.sightings_of_a[20]);
  const FactorId b_now = r.Current(d.sightings_of_b[20]);
  EXPECT_NE(a_now, d.sightings_of_a[20]);
  EXPECT_EQ(factors[a_now].keys[1], kA);
  EXPECT_EQ(factors[b_now].keys[1], kB);
  EXPECT_TRUE(factors[a_now].enabled);
  EXPECT_FALSE(factors[d.sightings_of_a[20]].enabled);
  // Solved again, the landmarks return to the truth (gauge: pose 0 at the origin).
  ASSERT_TRUE(d.mapper.Solve().ok());
  EXPECT_LT((*d.mapper.Point2Estimate(kA) - kPointA).norm(), 0.05);
  EXPECT_LT((*d.mapper.Point2Estimate(kB) - kPointB).norm(), 0.05);
  // A second pass finds nothing left to fix.
  auto again = r.Pass(&d.mapper, {});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->moved + again->new_landmarks + again->switched_off, 0u);
}

TEST(SightingReassociationTest, LeavesRightSightingsAlone) {
  Drive d = MakeDrive(/*swap_at=*/-1);
  ASSERT_TRUE(d.mapper.Solve().ok());
  SightingReassociation r(Enabled());
  auto pass = r.Pass(&d.mapper, {});
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ(pass->sightings, 60u);
  EXPECT_EQ(pass->moved + pass->new_landmarks + pass->switched_off, 0u);
}

TEST(SightingReassociationTest, ASightingOfNothingNearGetsANewLandmark) {
  Drive d = MakeDrive(/*swap_at=*/-1);
  // Pose 25 sights an object 8 m from A and B, but the front end put it on A.
  const Pose2 x(5.0, 0.0, 0.0);
  const Eigen::Vector2d z = ObserveRangeBearing(x, Eigen::Vector2d(12.0, 0.5));
  auto wrong = d.mapper.AddRangeBearing(25, kA, z(0), z(1), kRbInformation, Kernel());
  ASSERT_TRUE(wrong.ok());
  ASSERT_TRUE(d.mapper.Solve().ok());
  Key next = 5000;
  SightingReassociation r(Enabled());
  auto pass = r.Pass(&d.mapper, [&next] { return next++; });
  ASSERT_TRUE(pass.ok()) << pass.status().message();
  EXPECT_EQ(pass->new_landmarks, 1u);
  const Factor& now = d.mapper.graph().factors()[r.Current(*wrong)];
  EXPECT_EQ(now.keys[1], 5000);
  ASSERT_TRUE(d.mapper.Solve().ok());
  // Where the object is (one sighting from a drifted pose: within 0.5 m), not
  // at A, 8 m away.
  EXPECT_LT((*d.mapper.Point2Estimate(5000) - Eigen::Vector2d(12.0, 0.5)).norm(), 0.5);
  EXPECT_LT((*d.mapper.Point2Estimate(kA) - kPointA).norm(), 0.05);
}

TEST(SightingReassociationTest, WithoutANewKeyAnUnmatchedSightingIsSwitchedOff) {
  Drive d = MakeDrive(/*swap_at=*/-1);
  const Eigen::Vector2d z = ObserveRangeBearing(Pose2(5.0, 0.0, 0.0), Eigen::Vector2d(12.0, 0.5));
  auto wrong = d.mapper.AddRangeBearing(25, kA, z(0), z(1), kRbInformation, Kernel());
  ASSERT_TRUE(wrong.ok());
  ASSERT_TRUE(d.mapper.Solve().ok());
  SightingReassociation r(Enabled());
  auto pass = r.Pass(&d.mapper, {});
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ(pass->switched_off, 1u);
  EXPECT_TRUE(r.SwitchedOff(*wrong));
  EXPECT_FALSE(d.mapper.graph().factors()[*wrong].enabled);
  // Reconsidered on the next pass, and still matching nothing.
  ASSERT_TRUE(d.mapper.Solve().ok());
  auto again = r.Pass(&d.mapper, {});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->reconsidered, 1u);
  EXPECT_EQ(again->restored, 0u);
}

// Landmark C is sighted from poses 0–10 only, though poses 20–30 have it in
// range; pose 25 sights something right where C is, which the front end
// put on A. The match to C is compatible; visibility refuses it.
struct UnseenLandmark {
  Drive drive;
  FactorId wrong = 0;
};

UnseenLandmark MakeUnseenLandmark() {
  UnseenLandmark u{MakeDrive(/*swap_at=*/-1), 0};
  const Key kC = 1002;
  const Eigen::Vector2d c(3.0, 6.0);
  for (int i = 0; i <= 10; ++i) {
    const Eigen::Vector2d z = ObserveRangeBearing(Pose2(0.2 * i, 0.0, 0.0), c);
    EXPECT_TRUE(u.drive.mapper.AddRangeBearing(i, kC, z(0), z(1), kRbInformation, Kernel()).ok());
  }
  const Eigen::Vector2d z = ObserveRangeBearing(Pose2(5.0, 0.0, 0.0), c);
  u.wrong = *u.drive.mapper.AddRangeBearing(25, kA, z(0), z(1), kRbInformation, Kernel());
  EXPECT_TRUE(u.drive.mapper.Solve().ok());
  return u;
}

TEST(SightingReassociationTest, VisibilityRefusesALandmarkThatShouldHaveBeenSeen) {
  {  // Without the test the sighting goes to C.
    UnseenLandmark u = MakeUnseenLandmark();
    SightingReassociation r(Enabled());
    auto pass = r.Pass(&u.drive.mapper, {});
    ASSERT_TRUE(pass.ok());
    EXPECT_EQ(u.drive.mapper.graph().factors()[r.Current(u.wrong)].keys[1], 1002);
    EXPECT_EQ(pass->refused_by_visibility, 0u);
  }
  SightingReassociation::Options o = Enabled();
  o.visibility.enabled = true;
  o.visibility.max_range = 15.0;
  o.visibility.detection_probability = 0.9;
  UnseenLandmark u = MakeUnseenLandmark();
  SightingReassociation r(o);
  Key next = 7000;
  auto pass = r.Pass(&u.drive.mapper, [&next] { return next++; });
  ASSERT_TRUE(pass.ok()) << pass.status().message();
  EXPECT_GE(pass->refused_by_visibility, 1u);
  EXPECT_EQ(pass->new_landmarks, 1u);
  EXPECT_EQ(u.drive.mapper.graph().factors()[r.Current(u.wrong)].keys[1], 7000);
  // A sensor that sees 1 m only has no expectation of C: the match stands.
  o.visibility.max_range = 1.0;
  UnseenLandmark near = MakeUnseenLandmark();
  SightingReassociation short_range(o);
  auto again = short_range.Pass(&near.drive.mapper, {});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->refused_by_visibility, 0u);
  EXPECT_EQ(near.drive.mapper.graph().factors()[short_range.Current(near.wrong)].keys[1], 1002);
}

// Five landmarks; 15 poses that see them all, 20 blind ones whose odometry
// is weak (the chain's heading σ ≈ 0.9 rad), and 15 more that see them all
// again. With `wrong_frame`, the second stretch is associated as a filter
// that relocalised wrongly would: its sightings of landmark 0 on landmark
// 1 (1 m away), the other four objects on new landmarks 2001–2004.
constexpr Key kIslandLandmark = 1000, kCopy = 2000;
const std::vector<Eigen::Vector2d> kIslandWorld = {{3, 1}, {4, 1}, {2, -3}, {6, -2}, {4, 4}};

struct IslandDrive {
  Mapper mapper;
  std::vector<std::vector<FactorId>> second;  // Per landmark: the second stretch's sightings.
};

IslandDrive MakeIslandDrive(bool wrong_frame) {
  IslandDrive d;
  d.second.resize(kIslandWorld.size());
  std::mt19937 rng(5);
  std::normal_distribution<double> n_r(0.0, 0.02), n_b(0.0, 0.005);
  const Eigen::Matrix3d firm = Eigen::Vector3d(1e4, 1e4, 1e4).asDiagonal();
  const Eigen::Matrix3d weak = Eigen::Vector3d(10, 10, 25).asDiagonal();  // σ 0.32 m, 0.2 rad.
  const Eigen::Matrix2d information = Eigen::Vector2d(2500, 40000).asDiagonal();
  EXPECT_TRUE(d.mapper.AddPose(0, Pose2()).ok());
  for (int i = 0; i < 50; ++i) {
    const Pose2 truth(0.1 * i, 0.0, 0.0);
    if (i > 0) {
      const bool blind = i > 15 && i <= 35;
      EXPECT_TRUE(d.mapper.AddOdometry(i - 1, i, Pose2(0.1, 0, 0), blind ? weak : firm).ok());
    }
    if (i >= 15 && i < 35) continue;
    for (std::size_t l = 0; l < kIslandWorld.size(); ++l) {
      const Eigen::Vector2d z = ObserveRangeBearing(truth, kIslandWorld[l]);
      Key key = kIslandLandmark + static_cast<Key>(l);
      if (wrong_frame && i >= 35) key = l == 0 ? kIslandLandmark + 1 : kCopy + static_cast<Key>(l);
      auto f = d.mapper.AddRangeBearing(i, key, z(0) + n_r(rng), z(1) + n_b(rng), information);
      EXPECT_TRUE(f.ok());
      if (i >= 35) d.second[l].push_back(*f);
    }
  }
  return d;
}

SightingReassociation::Options WithIslands() {
  SightingReassociation::Options o = Enabled();
  o.islands.enabled = true;
  return o;
}

TEST(SightingReassociationTest, AnIslandMappedInAWrongFrameMovesOntoTheMap) {
  IslandDrive d = MakeIslandDrive(/*wrong_frame=*/true);
  ASSERT_TRUE(d.mapper.Solve().ok());
  SightingReassociation r(WithIslands());
  Key next = 3000;
  auto pass = r.Pass(&d.mapper, [&] { return next++; });
  ASSERT_TRUE(pass.ok()) << pass.status().message();
  EXPECT_EQ(pass->islands, 1u);  // The second stretch: the first is the map's frame.
  EXPECT_EQ(pass->islands_reassociated, 1u);
  EXPECT_EQ(pass->island_sightings_moved, 75u);  // 5 objects × 15 sightings.
  EXPECT_EQ(pass->moved + pass->new_landmarks + pass->switched_off, 0u);
  const auto& factors = d.mapper.graph().factors();
  for (std::size_t l = 0; l < kIslandWorld.size(); ++l) {
    for (FactorId f : d.second[l]) {
      EXPECT_EQ(factors[r.Current(f)].keys[1], kIslandLandmark + static_cast<Key>(l)) << l;
      EXPECT_TRUE(factors[r.Current(f)].enabled);
    }
  }
  ASSERT_TRUE(d.mapper.Solve().ok());
  for (std::size_t l = 0; l < kIslandWorld.size(); ++l) {
    const Key key = kIslandLandmark + static_cast<Key>(l);
    EXPECT_LT((*d.mapper.Point2Estimate(key) - kIslandWorld[l]).norm(), 0.05) << l;
  }
  // Nothing is left to move.
  auto again = r.Pass(&d.mapper, [&] { return next++; });
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->islands_reassociated, 0u);
}

TEST(SightingReassociationTest, AnIslandInTheRightFrameIsLeftAlone) {
  IslandDrive d = MakeIslandDrive(/*wrong_frame=*/false);
  ASSERT_TRUE(d.mapper.Solve().ok());
  SightingReassociation r(WithIslands());
  auto pass = r.Pass(&d.mapper, [] { return Key{3000}; });
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ(pass->islands, 1u);
  EXPECT_EQ(pass->islands_tested, 1u);
  EXPECT_EQ(pass->islands_reassociated + pass->island_sightings_moved, 0u);
  // Without the test, the wrong frame stays.
  IslandDrive wrong = MakeIslandDrive(/*wrong_frame=*/true);
  ASSERT_TRUE(wrong.mapper.Solve().ok());
  SightingReassociation plain(Enabled());
  Key next = 3000;
  auto p = plain.Pass(&wrong.mapper, [&] { return next++; });
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(wrong.mapper.graph().factors()[plain.Current(wrong.second[0][0])].keys[1],
            kIslandLandmark + 1);
}

// Twins 0.6 m apart that a filter blended into one landmark (kA): poses
// 0–9 see only the first, 30–39 only the second, 10–29 both, where one
// sighting went to kA and the other was dropped (alternating which; with
// kFirstKept the first is kept every time and 30–39 see it alone too, so
// nothing of the second is on kA; with kClutter the dropped observations
// are scattered points instead of the other twin). A third
// landmark kB, far off, is sighted from every pose; at pose 5 its sighting
// was dropped too (the filter could not tell, the graph can).
const Eigen::Vector2d kTwin0(4.0, 1.0), kTwin1(4.0, 1.6);

struct TwinDrive {
  Mapper mapper;
  std::vector<SightingReassociation::Dropped> dropped;
  std::vector<FactorId> of_twin[2];       // The sightings on kA, by true twin.
  std::vector<std::size_t> dropped_twin;  // Per dropped observation: its twin, or 2 for kB.
};

enum class TwinCase { kAlternating, kFirstKept, kClutter };

TwinDrive MakeTwinDrive(TwinCase twin_case) {
  TwinDrive d;
  std::mt19937 rng(11);
  std::normal_distribution<double> n_r(0.0, 0.05), n_b(0.0, 0.01);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  const Eigen::Matrix3d firm = Eigen::Vector3d(1e4, 1e4, 1e4).asDiagonal();
  EXPECT_TRUE(d.mapper.AddPose(0, Pose2()).ok());
  for (int i = 0; i < 40; ++i) {
    const Pose2 truth(0.1 * i, 0.0, 0.0);
    if (i > 0) {
      EXPECT_TRUE(d.mapper.AddOdometry(i - 1, i, Pose2(0.1, 0, 0), firm).ok());
    }
    const auto observe = [&](const Eigen::Vector2d& l) {
      const Eigen::Vector2d z = ObserveRangeBearing(truth, l);
      const double dr = n_r(rng);  // In this order on every compiler.
      const double db = n_b(rng);
      return Eigen::Vector2d(z(0) + dr, z(1) + db);
    };
    const auto add = [&](Key key, const Eigen::Vector2d& z) {
      auto f = d.mapper.AddRangeBearing(i, key, z(0), z(1), kRbInformation);
      EXPECT_TRUE(f.ok());
      return *f;
    };
    const auto drop = [&](const Eigen::Vector2d& z, std::size_t twin) {
      SightingReassociation::Dropped o;
      o.pose = static_cast<Key>(i);
      o.range = z(0);
      o.bearing_rad = z(1);
      o.information = kRbInformation;
      o.tag = d.dropped.size();
      d.dropped.push_back(o);
      d.dropped_twin.push_back(twin);
    };
    const Eigen::Vector2d zb = observe(kPointB);
    if (i == 5) {
      drop(zb, 2);
    } else {
      add(kB, zb);
    }
    const bool both = i >= 10 && i < 30;
    std::size_t on_a = both ? static_cast<std::size_t>(i % 2) : (i < 10 ? 0 : 1);
    if (twin_case == TwinCase::kFirstKept) on_a = 0;
    d.of_twin[on_a].push_back(add(kA, observe(on_a == 0 ? kTwin0 : kTwin1)));
    if (!both) continue;
    const Eigen::Vector2d other = on_a == 0 ? kTwin1 : kTwin0;
    if (twin_case == TwinCase::kClutter) {
      const double cx = u(rng);
      const double cy = u(rng);
      drop(observe(Eigen::Vector2d(4.0 + cx, 1.3 + cy)), 3);
    } else {
      drop(observe(other), 1 - on_a);
    }
  }
  return d;
}

// Whether some pose has two enabled sightings of one landmark.
bool SomeScanSightsALandmarkTwice(const Graph& graph) {
  std::set<std::pair<Key, Key>> seen;
  for (const Factor& f : graph.factors()) {
    if (f.enabled && f.type == FactorType::kRangeBearing2 &&
        !seen.insert({f.keys[0], f.keys[1]}).second) {
      return true;
    }
  }
  return false;
}

// The split alone: the residual test is as good as off (the twins' blend
// fails it with this noise, and the per-scan pass would make copies first).
SightingReassociation::Options WithSplit(bool split = true) {
  SightingReassociation::Options o = Enabled();
  o.residual_significance = 1e-40;
  o.split.enabled = split;
  return o;
}

// Solves the drive, hands `r` its dropped observations and runs a pass
// whose new landmarks are numbered from *next.
Result<SightingReassociation::Summary> SolveAndPass(TwinDrive* d,
                                                    SightingReassociation* r,
                                                    Key* next) {
  EXPECT_TRUE(d->mapper.Solve().ok());
  for (const auto& o : d->dropped) EXPECT_TRUE(r->AddDropped(o).ok());
  return r->Pass(&d->mapper, [next] { return (*next)++; });
}

TEST(SightingReassociationTest, TwinsTheFilterBlendedAreSplitByTheObservationsItDropped) {
  TwinDrive d = MakeTwinDrive(TwinCase::kAlternating);
  SightingReassociation r(WithSplit());
  Key next = 3000;
  auto pass = SolveAndPass(&d, &r, &next);
  ASSERT_TRUE(pass.ok()) << pass.status().message();
  EXPECT_EQ(pass->splits, 1u);
  EXPECT_EQ(pass->splits_onto_existing, 0u);
  EXPECT_EQ(next, 3001u);  // One new landmark.
  // The twins' dropped observations, by the split: those inside the gate
  // of their centre as the split fitted it.
  EXPECT_GE(pass->dropped_adopted, 18u);
  // Solved again, the next pass examines the dropped observations near the
  // split landmarks: JCBB pairs kB's with kB, which its scan does not hold,
  // and the twins' the split left.
  ASSERT_TRUE(d.mapper.Solve().ok());
  auto second = r.Pass(&d.mapper, [&] { return next++; });
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(pass->dropped_adopted + second->dropped_adopted, 21u);
  EXPECT_EQ(second->splits, 0u);
  ASSERT_EQ(r.adopted().size(), 21u);
  const auto& factors = d.mapper.graph().factors();
  std::map<std::size_t, std::set<Key>> landmarks_of_twin;
  for (std::size_t t = 0; t < 2; ++t) {
    for (FactorId f : d.of_twin[t]) landmarks_of_twin[t].insert(factors[r.Current(f)].keys[1]);
  }
  for (const auto& [tag, factor] : r.adopted()) {
    EXPECT_TRUE(factors[factor].enabled);
    const Key l = factors[r.Current(factor)].keys[1];
    if (d.dropped_twin[tag] == 2) {
      EXPECT_EQ(l, kB);
    } else {
      landmarks_of_twin[d.dropped_twin[tag]].insert(l);
    }
  }
  // Each twin on one landmark of its own.
  ASSERT_EQ(landmarks_of_twin[0].size(), 1u);
  ASSERT_EQ(landmarks_of_twin[1].size(), 1u);
  const Key l0 = *landmarks_of_twin[0].begin(), l1 = *landmarks_of_twin[1].begin();
  EXPECT_NE(l0, l1);
  ASSERT_TRUE(d.mapper.Solve().ok());
  EXPECT_LT((*d.mapper.Point2Estimate(l0) - kTwin0).norm(), 0.05);
  EXPECT_LT((*d.mapper.Point2Estimate(l1) - kTwin1).norm(), 0.05);
  EXPECT_FALSE(SomeScanSightsALandmarkTwice(d.mapper.graph()));
  // Nothing is left to split or adopt.
  auto again = r.Pass(&d.mapper, [&] { return next++; });
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->splits + again->dropped_adopted + again->moved, 0u);
}

TEST(SightingReassociationTest, ASplitWhoseNewSideHoldsOnlyDroppedObservationsStays) {
  // The filter kept the first twin every time: nothing of the second is on
  // kA, so the split moves nothing and the new landmark is the adoptions'.
  TwinDrive d = MakeTwinDrive(TwinCase::kFirstKept);
  SightingReassociation r(WithSplit());
  Key next = 3000;
  auto pass = SolveAndPass(&d, &r, &next);
  ASSERT_TRUE(pass.ok()) << pass.status().message();
  EXPECT_EQ(pass->splits, 1u);
  EXPECT_EQ(pass->split_sightings_moved, 0u);
  EXPECT_GE(pass->dropped_adopted, 18u);
  EXPECT_EQ(pass->adoptions_revoked, 0u);
  const auto& factors = d.mapper.graph().factors();
  for (const auto& [tag, factor] : r.adopted()) {
    EXPECT_TRUE(factors[r.Current(factor)].enabled) << tag;
    if (d.dropped_twin[tag] == 1) {
      EXPECT_EQ(factors[r.Current(factor)].keys[1], Key{3000});
    }
  }
  for (FactorId f : d.of_twin[0]) EXPECT_EQ(factors[r.Current(f)].keys[1], kA);
  ASSERT_TRUE(d.mapper.Solve().ok());
  EXPECT_LT((*d.mapper.Point2Estimate(3000) - kTwin1).norm(), 0.05);
  EXPECT_LT((*d.mapper.Point2Estimate(kA) - kTwin0).norm(), 0.05);
  auto second = r.Pass(&d.mapper, [&] { return next++; });
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(second->adoptions_revoked, 0u);
  EXPECT_TRUE(factors[r.adopted().front().second].enabled);
  EXPECT_FALSE(SomeScanSightsALandmarkTwice(d.mapper.graph()));
}

TEST(SightingReassociationTest, ClutterBesideALandmarkDoesNotSplitIt) {
  TwinDrive d = MakeTwinDrive(TwinCase::kClutter);
  // The blend of the twins is what it is; what matters is that scattered
  // dropped points near a landmark make no second one.
  SightingReassociation r(WithSplit());
  Key next = 3000;
  auto pass = SolveAndPass(&d, &r, &next);
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ(pass->split_candidates, 1u);
  EXPECT_EQ(pass->splits, 0u);
  EXPECT_EQ(next, 3000u);
  // Without the split test the twins stay blended and nothing is adopted.
  TwinDrive plain = MakeTwinDrive(TwinCase::kAlternating);
  SightingReassociation off(WithSplit(false));
  auto p = SolveAndPass(&plain, &off, &next);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->splits + p->dropped_adopted, 0u);
  EXPECT_TRUE(off.adopted().empty());
  for (FactorId f : plain.of_twin[1]) {
    EXPECT_EQ(plain.mapper.graph().factors()[off.Current(f)].keys[1], kA);
  }
}

TEST(SightingReassociationTest, AnAdoptionLeftAloneOnItsLandmarkIsTakenBack) {
  TwinDrive d = MakeTwinDrive(TwinCase::kAlternating);
  SightingReassociation s(WithSplit());
  Key next = 3000;
  ASSERT_TRUE(SolveAndPass(&d, &s, &next).ok());  // The split.
  ASSERT_TRUE(d.mapper.Solve().ok());
  ASSERT_TRUE(s.Pass(&d.mapper, [&] { return next++; }).ok());  // kB's adoption.
  ASSERT_EQ(d.dropped_twin[0], 2u);  // Pose 5's sighting of kB, the first dropped.
  ASSERT_EQ(s.adopted().size(), 21u);
  const auto of_b = std::find_if(
      s.adopted().begin(), s.adopted().end(), [](const auto& a) { return a.first == 0; });
  ASSERT_NE(of_b, s.adopted().end());
  const FactorId adopted = of_b->second;
  EXPECT_EQ(d.mapper.graph().factors()[adopted].keys[1], kB);
  // kB loses every other sighting: the adoption goes back to the dropped list.
  const auto& factors = d.mapper.graph().factors();
  for (FactorId f = 0; f < factors.size(); ++f) {
    if (f != adopted && factors[f].enabled && factors[f].type == FactorType::kRangeBearing2 &&
        factors[f].keys[1] == kB) {
      ASSERT_TRUE(d.mapper.RemoveFactor(f).ok());
    }
  }
  auto again = s.Pass(&d.mapper, [&] { return next++; });
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->adoptions_revoked, 1u);
  EXPECT_FALSE(d.mapper.graph().factors()[adopted].enabled);
}

TEST(SightingReassociationTest, RefusesBadOptions) {
  Drive d = MakeDrive(-1);
  SightingReassociation::Options o = Enabled();
  o.residual_significance = 1.5;
  EXPECT_FALSE(o.Validate().ok());
  SightingReassociation r(o);
  const std::size_t factors = d.mapper.graph().factors().size();
  EXPECT_FALSE(r.Pass(&d.mapper, {}).ok());
  EXPECT_EQ(d.mapper.graph().factors().size(), factors);
  o = Enabled();
  o.gating_radius = std::nan("");
  EXPECT_FALSE(o.Validate().ok());
  o = Enabled();
  o.visibility.enabled = true;
  o.visibility.detection_probability = 1.0;
  EXPECT_FALSE(o.Validate().ok());
  o.visibility.detection_probability = 0.9;
  o.visibility.window = 0;
  EXPECT_FALSE(o.Validate().ok());
  o = WithIslands();
  o.islands.max_objects = 2;  // Below min_objects.
  EXPECT_FALSE(o.Validate().ok());
  o = WithIslands();
  o.islands.gap_heading_sigma = 0;
  EXPECT_FALSE(o.Validate().ok());
  o = WithIslands();
  o.islands.min_objects = 1;  // One pair defines no motion.
  EXPECT_FALSE(o.Validate().ok());
  o = WithIslands();
  o.islands.floor_sigma = std::nan("");
  EXPECT_FALSE(o.Validate().ok());
  o = WithSplit();
  o.split.min_pairs = 0;
  EXPECT_FALSE(o.Validate().ok());
  o = WithSplit();
  o.split.separation_probability = 1.0;
  EXPECT_FALSE(o.Validate().ok());
  o = WithSplit();
  o.split.floor_sigma = -1.0;
  EXPECT_FALSE(o.Validate().ok());
  // A dropped observation that is not finite is refused and not kept.
  SightingReassociation kept(WithSplit());
  SightingReassociation::Dropped bad;
  bad.range = std::nan("");
  EXPECT_FALSE(kept.AddDropped(bad).ok());
  bad.range = 1.0;
  bad.information = -Eigen::Matrix2d::Identity();
  EXPECT_FALSE(kept.AddDropped(bad).ok());
}

AssignedObservation On(int true_id, long long landmark) {
  AssignedObservation o;
  o.true_id = true_id;
  o.landmark = landmark;
  return o;
}

TEST(AssociationScoreTest, CountsCopiesAgainstRecallAndWrongOnesAgainstPrecision) {
  // True landmark 1: 4 observations on landmark 10, 2 on a copy 11.
  // True landmark 2: 3 on landmark 20, one of them wrongly on 10; 1 dropped.
  std::vector<AssignedObservation> obs = {On(1, 10),
                                          On(1, 10),
                                          On(1, 10),
                                          On(1, 10),
                                          On(1, 11),
                                          On(1, 11),
                                          On(2, 20),
                                          On(2, 20),
                                          On(2, 10)};
  AssignedObservation dropped;
  dropped.true_id = 2;
  obs.push_back(dropped);
  auto s = ScoreAssociation(obs);
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->assigned, 9u);
  EXPECT_EQ(s->correct, 8u);  // All but the 2 on 10.
  EXPECT_DOUBLE_EQ(s->precision, 8.0 / 9.0);
  EXPECT_EQ(s->of_true, 10u);
  EXPECT_EQ(s->recalled, 6u);  // 4 of 1 on 10, 2 of 2 on 20.
  EXPECT_DOUBLE_EQ(s->recall, 0.6);
  EXPECT_EQ(s->landmarks, 3u);
  EXPECT_EQ(s->true_landmarks, 2u);
  const auto identity = LandmarkIdentities(obs);
  EXPECT_EQ(identity.at(11), 1);
  EXPECT_EQ(identity.at(20), 2);
}

TEST(AssociationScoreTest, NoTrueIdsNoScoreAndFalseDetectionsAreNeverCorrect) {
  AssignedObservation unknown;
  unknown.landmark = 1;
  EXPECT_FALSE(ScoreAssociation({unknown}).has_value());
  EXPECT_FALSE(ScoreAssociation({}).has_value());
  auto s = ScoreAssociation({On(-1, 5), On(-1, 5), On(3, 5)});
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->correct, 0u);
  EXPECT_EQ(s->recalled, 0u);
  EXPECT_DOUBLE_EQ(s->precision, 0.0);
  EXPECT_DOUBLE_EQ(s->recall, 0.0);
}

}  // namespace
}  // namespace fullslam
