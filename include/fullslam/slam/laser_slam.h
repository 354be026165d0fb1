// fullslam/slam/laser_slam.h
//
// LaserSlam: full SLAM from raw laser scans (LASER records) in the same
// graph engine as every other pipeline (Mapper). What it promises:
//  - keyframes: a scan becomes a pose when the odometry moved at least
//    keyframe_distance or keyframe_angle since the last keyframe (the first
//    scan is pose 0, at the log's START); other scans are skipped;
//  - each new keyframe is matched against a local map — the points of the
//    last local_map_keyframes keyframes, in the last keyframe's frame at the
//    current estimates — by point-to-line ICP (frontend/scan_matching.h)
//    started at the odometry increment; a match of score ≥ min_match_score
//    becomes a pose–pose factor with the matcher's covariance (floored at
//    min_match_sigma), beside the odometry factor of the composed motion
//    (MotionAccumulator); a match must agree with the odometry — the
//    difference of the translations passes a χ²₂ gate at
//    odometry_gate_probability under the sum of the two covariances (the
//    matcher's floored) — so that ICP sliding
//    along a corridor is caught; the correlative matcher searches a window
//    around the odometry (recovery_window_*) on every keyframe
//    (correlative_every_keyframe; else only where ICP fails or disagrees),
//    under the same test, and the better-scoring of the two usable matches
//    is kept; where both fail, the better one is still used when the scan
//    overrules the odometry — it explains override_gain more of the scan
//    than the odometry's pose does; otherwise a match that scored but
//    disagreed still gives its heading (keep_refused_heading: a pose–pose factor informative
//    in rotation only — along a corridor the translation slides, the turn
//    does not), and the odometry factor gives the rest;
//  - loop closures: every loop_search_every keyframes, older keyframes (at least
//    loop_min_separation keyframes back) are candidates when the difference
//    of the two positions passes a χ²₂ gate at loop_gate_probability under
//    Σ = Σ_current + Σ_candidate + overlap_radius² I, the two marginals from
//    the graph (one factorisation per search) — the search region grows and
//    shrinks with the graph's own uncertainty, not a fixed radius. The
//    nearest candidates (by that distance) are verified by the correlative
//    matcher in a window of 3σ of the predicted relative pose (capped by the
//    options), refined by ICP, and kept when the score passes; a kept one is
//    a loop-closure factor, which the solver's outlier method (GNC by
//    default) may still reject;
//  - the graph is solved every solve_every keyframes, after each loop
//    closure, and at Finish().
// Thread-safety: none; one LaserSlam, one thread at a time.
#ifndef FULLSLAM_SLAM_LASER_SLAM_H_
#define FULLSLAM_SLAM_LASER_SLAM_H_

#include <cstddef>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "fullslam/backend/mapper.h"
#include "fullslam/common/status.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/frontend/scan_matching.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/slam/motion_accumulator.h"

namespace fullslam {

class LaserSlam {
 public:
  struct Options {
    // Minimiser and outlier method (GNC on loop closures by default).
    Optimizer::Options solver = DefaultSolver();
    IcpOptions icp;
    CorrelativeOptions loop_search;
    double keyframe_distance = 0.2;  // [m]
    double keyframe_angle = 0.2;     // [rad]
    int local_map_keyframes = 3;
    double min_match_score = 0.5;
    // The correlative matcher's window around the odometry for a new
    // keyframe. CSAIL's odometry is off by up to 0.5 rad between two scans:
    // 0.5 m / 0.35 rad left those turns to the odometry (ATE 2.9–4.3 m),
    // 0.8–1.2 m / 0.6–0.9 rad gave 0.16–0.29 m.
    double recovery_window_xy = 1.0;     // [m]
    double recovery_window_theta = 0.7;  // [rad]
    // Search that window on every keyframe, not only where ICP fails, and
    // keep whichever usable match scores higher (ICP on a tie, within
    // 0.02): ICP from the odometry converges to the nearest fit, which is
    // not the best one after a turn the odometry got wrong. Costs one
    // correlative search per keyframe (Intel: ~5 ms).
    bool correlative_every_keyframe = true;
    // A keyframe whose matches all disagree with the odometry keeps the
    // heading of the first that scored (its rotation variance plus the
    // floor's, as a used match's), as a factor with information 1e-4 in
    // translation around the odometry's. Such a factor adds 3 residuals of
    // which one constrains: the graph's χ²/dof reads a little low.
    bool keep_refused_heading = true;
    // A match whose translation's difference to the odometry's fails χ²₂
    // at this is not used (1: no test). The odometry's covariance is the log's (its
    // noise model should be realistic: CARMEN imports are fitted to Intel).
    double odometry_gate_probability = 0.99999;
    // Where every match fails (the gate, or min_match_score), the scan may
    // still overrule the odometry: the better-scoring match, if it scores at
    // least override_min_score, is used when it explains at least
    // override_gain more of the scan than the odometry's pose does (ScoreAt
    // on the same local map, at that matcher's inlier distance). A match
    // that slid along a corridor explains about as much as the odometry's
    // pose, both lying on the corridor's walls; after wheel slip or a wrong
    // turn the odometry's pose explains little. Where the match exceeded
    // the gate, the overruled odometry factor's covariance is inflated by
    // d²/gate. On CSAIL the refused
    // matches the reference calls right gained 0.20–0.76 over the
    // odometry's pose, the one clearly wrong 0.04 (ATE 0.188 → 0.147 m, RPE
    // 0.0372 → 0.0331 m); Intel overrules 3 times, the simulated worlds never.
    // 1 turns the override off. No ambiguity test guards it: a match that
    // slid along a wall while the odometry is off the wall is taken, and
    // only the odometry speaks along that wall.
    double override_gain = 0.2;
    double override_min_score = 0.4;
    // Floor under the matcher's σ (x, y [m], θ [rad]): a scan's own
    // covariance ignores the map's errors.
    Eigen::Vector3d min_match_sigma = Eigen::Vector3d(0.01, 0.01, 0.003);
    int solve_every = 10;  // Keyframes.
    bool loop_closures = true;
    int loop_search_every = 3;     // Keyframes between loop searches.
    int loop_min_separation = 30;  // Keyframes.
    double loop_gate_probability = 0.99;
    double overlap_radius = 2.0;  // [m]
    int loop_max_candidates = 2;  // Verified per keyframe.
    int loop_local_map = 2;       // Keyframes each side of a candidate.
    // Of the verified match (Intel: 0.6 gave 1.31 m ATE, 0.75 0.91, 0.85 1.25).
    double loop_min_score = 0.75;
    // The correlative window: ±3σ of the two poses' summed position
    // marginals, no less than the floor, no more than the cap [m].
    double loop_min_window_xy = 0.5;
    double loop_max_window_xy = 3.0;
    double loop_max_window_theta = 0.6;  // [rad]
    // A loop match is refused when a pose farther than this [m] from the
    // best in its window correlates at least loop_ambiguity_ratio as well
    // (CorrelativeOptions::ambiguity_radius): two places fit, as along a
    // corridor or in a periodic world; 0 turns the test off.
    double loop_ambiguity_radius = 1.0;
    double loop_ambiguity_ratio = 0.9;
    // Pairwise consistency of the loop set (off at 0): a verified loop
    // enters the graph only with a partner — another verified loop whose two
    // ends are both within this many keyframes of its own — such that the
    // cycle through the two loops and the graph's chains between their ends
    // closes (χ²₃ at loop_consistency_probability under the loops'
    // covariances and the chains' from one joint marginal of the four
    // poses), or — near a loop the graph holds and the outlier method kept —
    // when it agrees with the graph's own relative pose of its keyframes.
    // Until then it waits; at Finish a waiting loop may still be confirmed by a
    // neighbouring scan matched to the same place; one never confirmed is
    // dropped (`unconfirmed`). Off by default: on Intel it keeps every false
    // loop out (4 of 109 accepted without it, 0 of 90 with window 30) but
    // loses true ones where a place is seen once, and GNC already rejects
    // the false ones there (ATE 0.085 m off, 0.128 m at 30, 0.132 m at 100).
    int loop_consistency_window = 0;
    double loop_consistency_probability = 0.9999;

    static Optimizer::Options DefaultSolver();
    Status Validate() const;
  };

  struct LoopCounts {
    std::size_t searches = 0;     // Keyframes whose candidates were looked at.
    std::size_t candidates = 0;   // Inside the gate.
    std::size_t verified = 0;     // Put to the matchers.
    std::size_t accepted = 0;     // Passed both scores: a factor.
    std::size_t rejected = 0;     // Failed a score.
    std::size_t outliers = 0;     // Accepted, then rejected by the outlier method.
    std::size_t unconfirmed = 0;  // Verified, but no consistent partner came.
  };

  LaserSlam(const SensorLog& log, Options options);

  Status Process(const LogRecord& record);
  Status Finish();
  Status Run(const SensorLog& log,
             const std::function<bool(std::size_t, std::size_t)>& progress = {});

  // The loop check of one candidate pair of keyframes: the correlative
  // matcher of `current`'s scan against `candidate`'s local map (its
  // neighbours within loop_local_map), in a window of ±window_xy [m] and
  // ±window_theta [rad] (capped by the options) around `predicted` (current
  // in candidate's frame), refined by ICP. The match when its score passes
  // loop_min_score; none otherwise (or for unknown keyframes). For pipelines
  // that propose their own candidates, and for the search.
  std::optional<ScanMatch> VerifyLoop(Key candidate,
                                      Key current,
                                      const Pose2& predicted,
                                      double window_xy,
                                      double window_theta) const;

  // A loop from a pipeline's own place recognition put to the consistency
  // test (Options::loop_consistency_window; with 0 it enters at once): true
  // when it entered the graph — with the waiting loops it confirms — and the
  // graph was solved; false while it waits for a partner. Errors as
  // AddLoopClosure.
  Result<bool> ProposeLoopClosure(Key candidate,
                                  Key current,
                                  const Pose2& relative,
                                  const Eigen::Matrix3d& covariance);
  // A loop closure from a pipeline's own place recognition: `relative` is
  // `current` in `candidate`'s frame with its covariance; added as a loop
  // closure (the outlier method may reject it) and solved at once.
  Status AddLoopClosure(Key candidate,
                        Key current,
                        const Pose2& relative,
                        const Eigen::Matrix3d& covariance);

  // The graph's keyframe poses and the odometry's, at the keyframes' times.
  std::vector<TimedPose> GraphTrajectory() const;
  std::vector<TimedPose> DeadReckoning() const;
  // Every keyframe's scan (for maps), by pose id.
  const std::vector<LaserScanRecord>& keyframe_scans() const { return scans_; }
  // Their points (ScanToPoints), robot frame, as the matchers used them.
  const std::vector<std::vector<Eigen::Vector2d>>& keyframe_points() const { return points_; }
  std::vector<Pose2> KeyframePoses() const;
  const Mapper& mapper() const { return mapper_; }
  const LoopCounts& loops() const { return loops_; }
  std::size_t scans_seen() const { return scans_seen_; }
  // Keyframes without a match factor (the odometry's alone, or with a
  // refused match's heading), and of those, the ones whose match scored
  // well but disagreed with the odometry (each keeps that match's heading
  // with keep_refused_heading).
  std::size_t matches_failed() const { return matches_failed_; }
  std::size_t matches_refused() const { return matches_refused_; }
  // Those refused matches: the keyframe and the relative pose (from the
  // keyframe before) the matcher claimed.
  const std::vector<std::pair<Key, Pose2>>& refused_matches() const { return refused_matches_; }
  // Keyframes where ICP failed or was refused and the correlative search's
  // match was used.
  std::size_t matches_recovered() const { return matches_recovered_; }
  // Keyframes whose matches all failed (the odometry gate, or a score
  // below min_match_score) and whose better match was used because the
  // scan overruled the odometry (Options::override_gain).
  std::size_t matches_overriding_odometry() const { return matches_overriding_odometry_; }
  double match_time_s() const { return match_time_s_; }
  double loop_time_s() const { return loop_time_s_; }
  double solve_time_s() const { return solve_time_s_; }

 private:
  Status AddKeyframe(const LaserScanRecord& scan);
  // What the new keyframe's scan said about its motion from the last one.
  struct IncrementMatch {
    std::optional<ScanMatch> used;     // A match factor.
    std::optional<ScanMatch> refused;  // Without `used`: the first that scored.
    bool overrules_odometry = false;   // `used` failed the gate or the score.
  };
  // The new keyframe's match against the local map: ICP from the odometry
  // and (always, or where ICP fails) the correlative search around it, the
  // better usable one; where neither scores and agrees with the odometry,
  // the one that overrules it (OverrulingMatch), else none.
  IncrementMatch MatchIncrement(const MatchReference& reference,
                                const std::vector<Eigen::Vector2d>& points,
                                const Pose2& increment);
  // The factors of keyframe k after `last`: the odometry's (its covariance
  // inflated where the scan overruled it), then the match's or the refused
  // match's heading.
  Status AddKeyframeFactors(Key last, Key k, const Pose2& increment, const IncrementMatch& match);
  // d² of the match's translation from the odometry's under the sum of the
  // two covariances (the matcher's floored).
  double OdometryDisagreement(const ScanMatch& match, const Pose2& increment) const;
  bool AgreesWithOdometry(const ScanMatch& match, const Pose2& increment) const;
  // Of two matches that failed (score or gate), the better-scoring one when
  // the scan overrules the odometry with it (Options::override_gain).
  std::optional<ScanMatch> OverrulingMatch(const MatchReference& reference,
                                           const std::vector<Eigen::Vector2d>& points,
                                           const Pose2& increment,
                                           const ScanMatch& icp,
                                           const ScanMatch& correlative) const;
  // Keyframes [first, last] as one reference in keyframe `frame`'s frame.
  MatchReference LocalMap(Key first, Key last, Key frame) const;
  Status SearchLoops(Key current);
  // A verified loop: `current` in `candidate`'s frame with its covariance
  // (the floored matcher's); its factor once in the graph.
  struct LoopHypothesis {
    Key candidate;
    Key current;
    Pose2 relative;
    Eigen::Matrix3d covariance;
    FactorId factor = 0;
  };
  // The consistency test (Options::loop_consistency_window): true when the
  // loop, and the pending ones it confirms, entered the graph.
  Result<bool> AdmitLoop(const LoopHypothesis& loop);
  // A loop-closure factor for it (the outlier method may still reject it).
  Status EnterLoop(const LoopHypothesis& loop);
  // Verifies one of the two keyframes before loop.current against the same
  // place at the pose the loop predicts: that loop when it closes the cycle
  // with `loop`.
  Result<std::optional<LoopHypothesis>> NeighbourPartner(const LoopHypothesis& loop);
  // At Finish: each pending loop a neighbour confirms enters the graph.
  Status ConfirmPendingAtTheEnd();
  // Of the pending loops (indices into pending_loops_), those whose cycle
  // with `loop` through the graph closes.
  Result<std::vector<std::size_t>> ConsistentPartners(const LoopHypothesis& loop,
                                                      const std::vector<std::size_t>& partners);
  // The loop against the graph's own relative pose of its two keyframes.
  Result<bool> AgreesWithGraph(const LoopHypothesis& loop);
  Status SolveNow();

  Options options_;
  Status status_;  // Of the options, checked once; Process refuses while not ok.
  Mapper mapper_;
  MotionAccumulator motion_;
  Pose2 dead_reckoning_;
  std::vector<Pose2> dead_reckoning_at_keyframe_;
  std::vector<double> times_;
  std::vector<LaserScanRecord> scans_;
  std::vector<std::vector<Eigen::Vector2d>> points_;  // Per keyframe, robot frame.
  int since_solve_ = 0;
  LoopCounts loops_;
  std::vector<FactorId> loop_factors_;
  std::vector<std::pair<Key, Pose2>> refused_matches_;
  std::vector<LoopHypothesis> pending_loops_;   // Verified, waiting for a partner.
  std::vector<LoopHypothesis> admitted_loops_;  // In the graph.
  std::set<FactorId> outlier_factors_;          // Loops the last solve rejected.
  Status finish_status_;
  std::size_t scans_seen_ = 0, matches_failed_ = 0, matches_recovered_ = 0, matches_refused_ = 0;
  std::size_t matches_overriding_odometry_ = 0;
  double match_time_s_ = 0.0, loop_time_s_ = 0.0, solve_time_s_ = 0.0;
  bool finished_ = false;
};

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_LASER_SLAM_H_
