#include "fullslam/slam/laser_slam.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <utility>

#include <Eigen/Dense>

#include "fullslam/frontend/association.h"
#include "slam/run_records.h"

namespace fullslam {

Optimizer::Options LaserSlam::Options::DefaultSolver() {
  Optimizer::Options o;
  o.outliers = OutlierMethod::kGnc;
  return o;
}

Status LaserSlam::Options::Validate() const {
  const auto positive = [](double v) { return v > 0 && std::isfinite(v); };
  if (!positive(keyframe_distance) || !positive(keyframe_angle) || !positive(overlap_radius) ||
      !positive(loop_max_window_xy) || !positive(loop_max_window_theta)) {
    return Status::InvalidArgument(
        "laser slam: keyframe_distance, keyframe_angle, overlap_radius and the loop windows must "
        "be finite and > 0");
  }
  if (!positive(recovery_window_xy) || !positive(recovery_window_theta) || loop_search_every < 1) {
    return Status::InvalidArgument(
        "laser slam: recovery windows must be finite and > 0, loop_search_every >= 1");
  }
  if (loop_consistency_window < 0 ||
      !(loop_consistency_probability > 0 && loop_consistency_probability < 1)) {
    return Status::InvalidArgument(
        "laser slam: loop_consistency_window must be >= 0, loop_consistency_probability in (0, 1)");
  }
  if (local_map_keyframes < 1 || solve_every < 1 || loop_min_separation < 1 ||
      loop_max_candidates < 1 || loop_local_map < 0) {
    return Status::InvalidArgument(
        "laser slam: local_map_keyframes, solve_every, loop_min_separation and "
        "loop_max_candidates must be >= 1, loop_local_map >= 0");
  }
  for (double p : {min_match_score, loop_min_score, override_gain, override_min_score}) {
    if (!(p >= 0 && p <= 1)) return Status::InvalidArgument("laser slam: scores must be in [0, 1]");
  }
  if (!(loop_gate_probability > 0 && loop_gate_probability < 1)) {
    return Status::InvalidArgument("laser slam: loop_gate_probability must be in (0, 1)");
  }
  if (!(odometry_gate_probability > 0 && odometry_gate_probability <= 1)) {
    return Status::InvalidArgument("laser slam: odometry_gate_probability must be in (0, 1]");
  }
  if (!(min_match_sigma.array() > 0).all() || !min_match_sigma.allFinite()) {
    return Status::InvalidArgument("laser slam: min_match_sigma must be finite and > 0");
  }
  if (Status s = icp.Validate(); !s.ok()) return s;
  if (Status s = loop_search.Validate(); !s.ok()) return s;
  CorrelativeOptions loop_window = loop_search;
  loop_window.ambiguity_radius = loop_ambiguity_radius;
  loop_window.ambiguity_ratio = loop_ambiguity_ratio;
  if (Status s = loop_window.Validate(); !s.ok())
    return Status::InvalidArgument("loop_" + s.message());
  return solver.Validate();
}

namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

Mapper::Options MapperOptions(const LaserSlam::Options& o) {
  Mapper::Options m;
  m.solver = o.solver;
  m.solve_every = 0;  // LaserSlam schedules its solves.
  return m;
}

// A match's covariance, symmetrised, with the floor (σ per axis) added: a
// scan's own covariance ignores the map's errors.
Eigen::Matrix3d FlooredCovariance(const Eigen::Matrix3d& covariance, const Eigen::Vector3d& floor) {
  return 0.5 * (covariance + covariance.transpose()) +
         floor.cwiseAbs2().asDiagonal().toDenseMatrix();
}

}  // namespace

LaserSlam::LaserSlam(const SensorLog& log, Options options)
    : options_(std::move(options)), status_(options_.Validate()), mapper_(MapperOptions(options_)) {
  dead_reckoning_ = log.start.value_or(Pose2());
}

Status LaserSlam::Process(const LogRecord& record) {
  if (finished_) return Status::InvalidArgument("LaserSlam::Process after Finish");
  if (!status_.ok()) return status_;
  if (motion_.Add(record)) return Status::Ok();
  const auto* scan = std::get_if<LaserScanRecord>(&record);
  if (scan == nullptr) return Status::Ok();
  ++scans_seen_;
  if (!times_.empty()) {
    const Pose2& m = motion_.increment();
    const bool moved =
        motion_.pending() && (std::hypot(m.x(), m.y()) >= options_.keyframe_distance ||
                              std::abs(m.theta()) >= options_.keyframe_angle);
    if (!moved) return Status::Ok();  // Not a keyframe: the motion keeps accumulating.
  }
  return AddKeyframe(*scan);
}

MatchReference LaserSlam::LocalMap(Key first, Key last, Key frame) const {
  std::vector<Pose2> poses;
  std::vector<std::vector<Eigen::Vector2d>> scans;
  const Pose2 to_frame = mapper_.Pose2Estimate(frame).value().Inverse();
  for (Key k = std::max<Key>(first, 0); k <= last; ++k) {
    poses.push_back(to_frame * mapper_.Pose2Estimate(k).value());
    scans.push_back(points_[static_cast<std::size_t>(k)]);
  }
  return MatchReference::FromScans(poses, scans);
}

double LaserSlam::OdometryDisagreement(const ScanMatch& match, const Pose2& increment) const {
  const Eigen::Vector2d d = match.relative.translation() - increment.translation();
  const Eigen::Matrix2d S =
      (motion_.covariance() + FlooredCovariance(match.covariance, options_.min_match_sigma))
          .topLeftCorner<2, 2>();
  return d.dot(S.ldlt().solve(d));
}

bool LaserSlam::AgreesWithOdometry(const ScanMatch& match, const Pose2& increment) const {
  if (!motion_.pending() || options_.odometry_gate_probability >= 1.0) return true;
  return OdometryDisagreement(match, increment) <=
         ChiSquareQuantile(options_.odometry_gate_probability, 2);
}

std::optional<ScanMatch> LaserSlam::OverrulingMatch(const MatchReference& reference,
                                                    const std::vector<Eigen::Vector2d>& points,
                                                    const Pose2& increment,
                                                    const ScanMatch& icp,
                                                    const ScanMatch& correlative) const {
  if (options_.override_gain >= 1.0) return std::nullopt;
  const ScanMatch* best = nullptr;
  for (const ScanMatch* m : {&icp, &correlative}) {
    if (m->ok && m->score >= options_.override_min_score && (!best || m->score > best->score)) {
      best = m;
    }
  }
  if (!best) return std::nullopt;
  // The odometry's pose scored as the match was, at the same distance.
  const double inlier_distance =
      best == &icp ? options_.icp.inlier_distance : options_.loop_search.inlier_distance;
  const double at_odometry = ScoreAt(reference, points, increment, inlier_distance);
  if (best->score - at_odometry < options_.override_gain) return std::nullopt;
  return *best;
}

LaserSlam::IncrementMatch LaserSlam::MatchIncrement(const MatchReference& reference,
                                                    const std::vector<Eigen::Vector2d>& points,
                                                    const Pose2& increment) {
  IncrementMatch result;
  const auto usable = [&](const ScanMatch& m) {
    return m.ok && m.score >= options_.min_match_score;
  };
  const auto note_refused = [&](const ScanMatch& m) {
    if (!result.refused && usable(m)) result.refused = m;
  };
  ScanMatch icp = MatchPointToLine(reference, points, increment, options_.icp);
  const bool icp_used = usable(icp) && AgreesWithOdometry(icp, increment);
  if (icp_used && !options_.correlative_every_keyframe) {
    result.used = icp;
    return result;
  }
  if (!icp_used) note_refused(icp);
  // ICP is local: after a turn the odometry got wrong it converges to the
  // nearest fit, and it may slide along a corridor to a pose the odometry
  // rules out. The correlative search covers a window around the odometry.
  CorrelativeOptions window = options_.loop_search;
  window.search_xy = options_.recovery_window_xy;
  window.search_theta = options_.recovery_window_theta;
  // Below min_match_score a match is not usable, but it may still overrule
  // the odometry (OverrulingMatch) from override_min_score on.
  window.min_score = options_.override_gain < 1.0
                         ? std::min(options_.min_match_score, options_.override_min_score)
                         : options_.min_match_score;
  ScanMatch correlative = MatchCorrelative(reference, points, increment, window);
  const bool correlative_used = usable(correlative) && AgreesWithOdometry(correlative, increment);
  // Both are ICP optima (the correlative one refined from the grid's best);
  // a tie goes to the one started at the odometry.
  constexpr double kTie = 0.02;
  if (correlative_used && (!icp_used || correlative.score > icp.score + kTie)) {
    if (!icp_used) ++matches_recovered_;
    result.used = correlative;
    result.refused.reset();  // ICP's refused match was replaced by a used one.
    return result;
  }
  if (icp_used) {
    result.used = icp;
    return result;
  }
  note_refused(correlative);
  result.used = OverrulingMatch(reference, points, increment, icp, correlative);
  if (result.used) {
    ++matches_overriding_odometry_;
    result.overrules_odometry = true;
    result.refused.reset();
    return result;
  }
  if (result.refused) {
    ++matches_refused_;
    refused_matches_.emplace_back(static_cast<Key>(times_.size()), result.refused->relative);
  }
  ++matches_failed_;
  return result;
}

namespace {
// Scan matches are not odometry: the role keeps them out of what reads the
// odometry chain (noise calibration's odometry channels, log_noise.h).
constexpr FactorRole kScanMatchRole = FactorRole::kOther;
}  // namespace

Status LaserSlam::AddKeyframeFactors(Key last,
                                     Key k,
                                     const Pose2& increment,
                                     const IncrementMatch& matched) {
  const std::optional<ScanMatch>& match = matched.used;
  const std::optional<ScanMatch>& refused = matched.refused;
  // The odometry of a step the scan overruled understated its error: its
  // covariance (all of it: a wrong turn is as likely as slip) is inflated
  // by the factor d²/gate by which the match exceeded the gate, so that the
  // match decides where it constrains and the odometry still speaks where
  // the scan cannot (along a wall it slides on).
  double weight = 1.0;
  if (matched.overrules_odometry && motion_.pending() && options_.odometry_gate_probability < 1.0) {
    const double d2 = OdometryDisagreement(*match, increment);
    const double gate = ChiSquareQuantile(options_.odometry_gate_probability, 2);
    if (d2 > gate) weight = gate / d2;
  }
  auto odometry = mapper_.AddFactor(Factor::BetweenPose2(
      last,
      k,
      increment,
      weight * (motion_.pending() ? motion_.Information() : 1e6 * Eigen::Matrix3d::Identity())));
  if (!odometry.ok()) return odometry.status();
  if (match) {
    auto f = mapper_.AddFactor(Factor::BetweenPose2(
        last,
        k,
        match->relative,
        FlooredCovariance(match->covariance, options_.min_match_sigma).inverse(),
        kScanMatchRole));
    return f.status();
  }
  if (!refused || !options_.keep_refused_heading) return Status::Ok();
  // The refused match's turn around the odometry's translation: the
  // translation's information is negligible (σ 100 m) but keeps Ω positive
  // definite, as every factor's must be.
  Eigen::Matrix3d information = 1e-4 * Eigen::Matrix3d::Identity();
  information(2, 2) = 1.0 / FlooredCovariance(refused->covariance, options_.min_match_sigma)(2, 2);
  auto f = mapper_.AddFactor(
      Factor::BetweenPose2(last,
                           k,
                           Pose2(increment.x(), increment.y(), refused->relative.theta()),
                           information,
                           kScanMatchRole));
  return f.status();
}

Status LaserSlam::AddKeyframe(const LaserScanRecord& scan) {
  const Key k = static_cast<Key>(times_.size());
  std::vector<Eigen::Vector2d> points = ScanToPoints(scan);
  const Pose2 increment = motion_.pending() ? motion_.increment() : Pose2();
  dead_reckoning_ = dead_reckoning_ * increment;
  if (k == 0) {
    if (Status s = mapper_.AddPose(0, dead_reckoning_); !s.ok()) return s;
  } else {
    const Key last = k - 1;
    const auto start = std::chrono::steady_clock::now();
    const MatchReference reference = LocalMap(last - options_.local_map_keyframes + 1, last, last);
    const IncrementMatch match = MatchIncrement(reference, points, increment);
    match_time_s_ += Seconds(start);
    const Pose2 base = mapper_.Pose2Estimate(last).value();
    if (Status s = mapper_.AddPose(k, base * (match.used ? match.used->relative : increment));
        !s.ok()) {
      return s;
    }
    if (Status s = AddKeyframeFactors(last, k, increment, match); !s.ok()) return s;
  }
  motion_.Clear();
  times_.push_back(scan.time_s);
  scans_.push_back(scan);
  points_.push_back(std::move(points));
  dead_reckoning_at_keyframe_.push_back(dead_reckoning_);
  ++since_solve_;
  if (options_.loop_closures && k % options_.loop_search_every == 0) {
    if (Status s = SearchLoops(k); !s.ok()) return s;
  }
  if (since_solve_ >= options_.solve_every) return SolveNow();
  return Status::Ok();
}

namespace {

// A loop candidate inside the gate: its keyframe, d², and the sums of the
// two poses' marginal covariances of position (x, y) and heading — a bound
// on the uncertainty of their difference, which sizes the search window
// (the gate's overlap radius does not: it says which keyframes may see the
// same place, not how far the estimate may be off).
struct LoopCandidate {
  Key keyframe;
  double d2;
  Eigen::Matrix2d position_covariance;
  double heading_variance;
};

// The old keyframes whose position difference to `current` passes the
// χ²₂ gate under Σ_current + Σ_candidate + r² I (marginals from one
// factorisation), nearest first.
Result<std::vector<LoopCandidate>> GateLoopCandidates(Mapper* mapper,
                                                      Key current,
                                                      Key newest_candidate,
                                                      const LaserSlam::Options& o) {
  const Pose2 x = mapper->Pose2Estimate(current).value();
  // A first cut by distance: beyond 3σ of twice the current pose's
  // position uncertainty plus 3 overlap radii nothing can pass.
  auto own = mapper->Marginal(current);
  if (!own.ok()) return own.status();
  const Eigen::Matrix2d sc = own->topLeftCorner<2, 2>();
  const double reach =
      3.0 * std::sqrt(2.0 * sc.eigenvalues().real().maxCoeff()) + 3.0 * o.overlap_radius;
  std::vector<Key> near;
  for (Key j = 0; j <= newest_candidate; ++j) {
    const Pose2 y = mapper->Pose2Estimate(j).value();
    if (std::hypot(y.x() - x.x(), y.y() - x.y()) <= reach) near.push_back(j);
  }
  std::vector<LoopCandidate> out;
  if (near.empty()) return out;
  auto marginals = mapper->Marginals(near);
  if (!marginals.ok()) return marginals.status();
  const double gate = ChiSquareQuantile(o.loop_gate_probability, 2);
  for (std::size_t i = 0; i < near.size(); ++i) {
    const Pose2 y = mapper->Pose2Estimate(near[i]).value();
    const Eigen::Matrix2d sum = sc + (*marginals)[i].topLeftCorner<2, 2>();
    const Eigen::Matrix2d S =
        sum + o.overlap_radius * o.overlap_radius * Eigen::Matrix2d::Identity();
    const Eigen::Vector2d d(y.x() - x.x(), y.y() - x.y());
    const double d2 = d.dot(S.ldlt().solve(d));
    if (d2 <= gate) out.push_back({near[i], d2, sum, (*own)(2, 2) + (*marginals)[i](2, 2)});
  }
  std::sort(out.begin(), out.end(), [](const LoopCandidate& a, const LoopCandidate& b) {
    return a.d2 < b.d2 || (a.d2 == b.d2 && a.keyframe < b.keyframe);
  });
  return out;
}

}  // namespace

std::optional<ScanMatch> LaserSlam::VerifyLoop(Key candidate,
                                               Key current,
                                               const Pose2& predicted,
                                               double window_xy,
                                               double window_theta) const {
  const Key keyframes = static_cast<Key>(times_.size());
  if (candidate < 0 || current < 0 || candidate >= keyframes || current >= keyframes ||
      !(window_xy > 0) || !(window_theta > 0)) {
    return std::nullopt;
  }
  CorrelativeOptions window = options_.loop_search;
  window.ambiguity_radius = options_.loop_ambiguity_radius;
  window.ambiguity_ratio = options_.loop_ambiguity_ratio;
  window.search_xy = std::min(window_xy, options_.loop_max_window_xy);
  window.search_theta = std::min(window_theta, options_.loop_max_window_theta);
  // The candidate's neighbours, none of them closer to `current` than the
  // separation (they would be the local map's own scans).
  const Key newest = std::max(candidate, current - options_.loop_min_separation);
  const Key first = std::max<Key>(0, candidate - options_.loop_local_map);
  const Key last = std::min<Key>(newest, candidate + options_.loop_local_map);
  const MatchReference reference = LocalMap(first, last, candidate);
  // Refined by ICP inside (window.refine): the result carries its covariance.
  const ScanMatch match =
      MatchCorrelative(reference, points_[static_cast<std::size_t>(current)], predicted, window);
  if (!match.ok || match.score < options_.loop_min_score) return std::nullopt;
  return match;
}

Status LaserSlam::SearchLoops(Key current) {
  const Key newest = current - options_.loop_min_separation;
  if (newest < 0) return Status::Ok();
  const auto start = std::chrono::steady_clock::now();
  ++loops_.searches;
  auto candidates = GateLoopCandidates(&mapper_, current, newest, options_);
  if (!candidates.ok()) return candidates.status();
  loops_.candidates += candidates->size();
  const auto verify = [&](const LoopCandidate& c) {
    const Pose2 predicted = mapper_.Pose2Estimate(c.keyframe).value().Inverse() *
                            mapper_.Pose2Estimate(current).value();
    const double sxy =
        std::sqrt(std::max(c.position_covariance.eigenvalues().real().maxCoeff(), 0.0));
    return VerifyLoop(c.keyframe,
                      current,
                      predicted,
                      std::max(3.0 * sxy, options_.loop_min_window_xy),
                      3.0 * std::sqrt(std::max(c.heading_variance, 0.0)) + 0.05);
  };
  const std::size_t tries =
      std::min(candidates->size(), static_cast<std::size_t>(options_.loop_max_candidates));
  for (std::size_t i = 0; i < tries; ++i) {
    const LoopCandidate& c = (*candidates)[i];
    ++loops_.verified;
    const std::optional<ScanMatch> match = verify(c);
    if (!match) {
      ++loops_.rejected;
      continue;
    }
    const Eigen::Matrix3d covariance =
        FlooredCovariance(match->covariance, options_.min_match_sigma);
    auto admitted = AdmitLoop({c.keyframe, current, match->relative, covariance});
    loop_time_s_ += Seconds(start);
    if (!admitted.ok()) return admitted.status();
    // One closure per keyframe: the next search sees it solved.
    return *admitted ? SolveNow() : Status::Ok();
  }
  loop_time_s_ += Seconds(start);
  return Status::Ok();
}

namespace {

// Between(a, b) = a⁻¹ b of the estimates and its Jacobians (a first).
Pose2 BetweenOf(const Mapper& mapper, Key a, Key b, Eigen::Matrix<double, 3, 6>* J) {
  Pose2::Jacobian J_a, J_b;
  const Pose2 relative =
      mapper.Pose2Estimate(a).value().Between(mapper.Pose2Estimate(b).value(), &J_a, &J_b);
  *J << J_a, J_b;
  return relative;
}

double Mahalanobis2(const Eigen::Vector3d& e, const Eigen::Matrix3d& covariance) {
  return e.dot(covariance.ldlt().solve(e));
}

}  // namespace

Status LaserSlam::EnterLoop(const LoopHypothesis& loop) {
  auto f = mapper_.AddLoopClosure(
      loop.candidate, loop.current, loop.relative, loop.covariance.inverse());
  if (!f.ok()) return f.status();
  loop_factors_.push_back(*f);
  admitted_loops_.push_back(loop);
  admitted_loops_.back().factor = *f;
  ++loops_.accepted;
  return Status::Ok();
}

Result<bool> LaserSlam::AdmitLoop(const LoopHypothesis& loop) {
  const int window = options_.loop_consistency_window;
  if (window == 0) {
    if (Status s = EnterLoop(loop); !s.ok()) return s;
    return true;
  }
  // Pending loops no later one confirmed within the window are dropped.
  const auto expired = [&](const LoopHypothesis& p) { return loop.current - p.current > window; };
  loops_.unconfirmed += static_cast<std::size_t>(
      std::count_if(pending_loops_.begin(), pending_loops_.end(), expired));
  pending_loops_.erase(std::remove_if(pending_loops_.begin(), pending_loops_.end(), expired),
                       pending_loops_.end());
  // Partners have both ends within the window of this loop's, so the
  // cycle through them is short.
  const auto near = [&](const LoopHypothesis& p) {
    return std::abs(loop.current - p.current) <= window &&
           std::abs(loop.candidate - p.candidate) <= window;
  };
  std::vector<std::size_t> partners;
  for (std::size_t i = 0; i < pending_loops_.size(); ++i) {
    if (near(pending_loops_[i])) partners.push_back(i);
  }
  auto confirmed = ConsistentPartners(loop, partners);
  if (!confirmed.ok()) return confirmed.status();
  // A loop near one the graph holds (and the outlier method kept) is
  // checked against the graph itself, which that loop has already corrected.
  bool agrees = false;
  for (const LoopHypothesis& a : admitted_loops_) {
    if (near(a) && outlier_factors_.count(a.factor) == 0) {
      auto test = AgreesWithGraph(loop);
      if (!test.ok()) return test.status();
      agrees = *test;
      break;
    }
  }
  if (confirmed->empty() && !agrees) {
    pending_loops_.push_back(loop);
    return false;
  }
  if (Status s = EnterLoop(loop); !s.ok()) return s;
  std::sort(confirmed->rbegin(), confirmed->rend());
  for (std::size_t i : *confirmed) {
    if (Status s = EnterLoop(pending_loops_[i]); !s.ok()) return s;
    pending_loops_.erase(pending_loops_.begin() + static_cast<std::ptrdiff_t>(i));
  }
  return true;
}

Status LaserSlam::ConfirmPendingAtTheEnd() {
  // No later loop will come: a pending loop may still be confirmed by a
  // neighbouring scan matched to the same place (weaker evidence — under
  // aliasing a neighbour shifts with it — so only here, where the last
  // stretch of a log would otherwise keep its drift).
  std::vector<LoopHypothesis> pending;
  pending.swap(pending_loops_);
  for (const LoopHypothesis& loop : pending) {
    auto partner = NeighbourPartner(loop);
    if (!partner.ok()) return partner.status();
    if (!partner->has_value()) {
      ++loops_.unconfirmed;
      continue;
    }
    for (const LoopHypothesis& h : {loop, **partner}) {
      if (Status s = EnterLoop(h); !s.ok()) return s;
    }
  }
  return Status::Ok();
}

Result<std::optional<LaserSlam::LoopHypothesis>> LaserSlam::NeighbourPartner(
    const LoopHypothesis& loop) {
  const Pose2 at = mapper_.Pose2Estimate(loop.current).value();
  for (Key back = 1; back <= 2; ++back) {
    const Key neighbour = loop.current - back;
    if (neighbour - loop.candidate < options_.loop_min_separation) break;
    const Pose2 predicted = loop.relative * at.Between(mapper_.Pose2Estimate(neighbour).value());
    const std::optional<ScanMatch> match =
        VerifyLoop(loop.candidate, neighbour, predicted, options_.loop_min_window_xy, 0.2);
    if (!match) continue;
    const Eigen::Matrix3d covariance =
        FlooredCovariance(match->covariance, options_.min_match_sigma);
    pending_loops_.push_back({loop.candidate, neighbour, match->relative, covariance});
    auto consistent = ConsistentPartners(loop, {pending_loops_.size() - 1});
    const LoopHypothesis candidate = pending_loops_.back();
    pending_loops_.pop_back();
    if (!consistent.ok()) return consistent.status();
    if (!consistent->empty()) return std::optional<LoopHypothesis>(candidate);
  }
  return std::optional<LoopHypothesis>();
}

Result<std::vector<std::size_t>> LaserSlam::ConsistentPartners(
    const LoopHypothesis& loop, const std::vector<std::size_t>& partners) {
  std::vector<std::size_t> out;
  if (partners.empty()) return out;
  // The cycle candidate → current (this loop) → other's current (the graph)
  // → other's candidate (the other loop, inverted) → candidate (the graph)
  // is the identity when both loops are right. The two graph chains are
  // correlated (earlier loops tie the places together): one joint marginal
  // of the four poses per partner.
  std::vector<std::vector<Key>> groups;
  for (std::size_t i : partners) {
    const LoopHypothesis& other = pending_loops_[i];
    groups.push_back({loop.current, other.current, other.candidate, loop.candidate});
  }
  auto joints = mapper_.JointMarginals(groups);
  if (!joints.ok()) return joints.status();
  const double gate = ChiSquareQuantile(options_.loop_consistency_probability, 3);
  for (std::size_t n = 0; n < partners.size(); ++n) {
    const LoopHypothesis& other = pending_loops_[partners[n]];
    Eigen::Matrix<double, 3, 6> J_near, J_far;
    const Pose2 near_chain = BetweenOf(mapper_, loop.current, other.current, &J_near);
    const Pose2 far_chain = BetweenOf(mapper_, other.candidate, loop.candidate, &J_far);
    // c1 = loop ⊕ near, c2 = c1 ⊕ other⁻¹, cycle = c2 ⊕ far; J_x_y = ∂x/∂y.
    Pose2::Jacobian J_inv, J_c1_loop, J_c1_near, J_c2_c1, J_c2_other, J_cycle_c2, J_cycle_far;
    const Pose2 other_inverse = other.relative.Inverse(&J_inv);
    const Pose2 c1 = loop.relative.Compose(near_chain, &J_c1_loop, &J_c1_near);
    const Pose2 c2 = c1.Compose(other_inverse, &J_c2_c1, &J_c2_other);
    const Pose2 cycle = c2.Compose(far_chain, &J_cycle_c2, &J_cycle_far);
    const Eigen::Matrix3d J_loop = J_cycle_c2 * J_c2_c1 * J_c1_loop;
    const Eigen::Matrix3d J_other = J_cycle_c2 * J_c2_other * J_inv;
    Eigen::Matrix<double, 3, 12> J_graph;
    J_graph << J_cycle_c2 * J_c2_c1 * J_c1_near * J_near, J_cycle_far * J_far;
    const Eigen::Matrix3d covariance = J_loop * loop.covariance * J_loop.transpose() +
                                       J_other * other.covariance * J_other.transpose() +
                                       J_graph * (*joints)[n] * J_graph.transpose();
    if (Mahalanobis2(cycle.ToVector(), covariance) <= gate) out.push_back(partners[n]);
  }
  return out;
}

Result<bool> LaserSlam::AgreesWithGraph(const LoopHypothesis& loop) {
  auto joint = mapper_.JointMarginal({loop.candidate, loop.current});
  if (!joint.ok()) return joint.status();
  Eigen::Matrix<double, 3, 6> J;
  const Pose2 predicted = BetweenOf(mapper_, loop.candidate, loop.current, &J);
  const Eigen::Matrix3d covariance = loop.covariance + J * (*joint) * J.transpose();
  return Mahalanobis2(loop.relative.Minus(predicted), covariance) <=
         ChiSquareQuantile(options_.loop_consistency_probability, 3);
}

namespace {

Status CheckLoopCovariance(const Eigen::Matrix3d& covariance) {
  if (!covariance.allFinite() || covariance.determinant() <= 0) {
    return Status::InvalidArgument(
        "laser slam: a loop closure's covariance must be positive definite");
  }
  return Status::Ok();
}

}  // namespace

Result<bool> LaserSlam::ProposeLoopClosure(Key candidate,
                                           Key current,
                                           const Pose2& relative,
                                           const Eigen::Matrix3d& covariance) {
  if (Status s = CheckLoopCovariance(covariance); !s.ok()) return s;
  if (finished_ && options_.loop_consistency_window > 0) {
    return Status::InvalidArgument(
        "laser slam: ProposeLoopClosure after Finish: no later loop could confirm it (use "
        "AddLoopClosure)");
  }
  const Key keyframes = static_cast<Key>(times_.size());
  if (candidate < 0 || current < 0 || candidate >= keyframes || current >= keyframes) {
    return Status::InvalidArgument("laser slam: a loop closure between unknown keyframes");
  }
  auto admitted = AdmitLoop(
      {candidate, current, relative, FlooredCovariance(covariance, options_.min_match_sigma)});
  if (!admitted.ok()) return admitted.status();
  if (*admitted) {
    if (Status s = SolveNow(); !s.ok()) return s;
  }
  return *admitted;
}

Status LaserSlam::AddLoopClosure(Key candidate,
                                 Key current,
                                 const Pose2& relative,
                                 const Eigen::Matrix3d& covariance) {
  if (Status s = CheckLoopCovariance(covariance); !s.ok()) return s;
  if (Status s = EnterLoop(
          {candidate, current, relative, FlooredCovariance(covariance, options_.min_match_sigma)});
      !s.ok()) {
    return s;
  }
  return SolveNow();
}

Status LaserSlam::SolveNow() {
  const auto start = std::chrono::steady_clock::now();
  const Optimizer::Summary summary = mapper_.Solve();
  solve_time_s_ += Seconds(start);
  since_solve_ = 0;
  if (!summary.ok()) {
    return Status::SolverFailure("laser slam: solve at keyframe " +
                                 std::to_string(times_.size() - 1) +
                                 " failed: " + summary.BriefReport());
  }
  loops_.outliers = summary.num_outliers;
  outlier_factors_.clear();
  for (const auto& loop : summary.loop_closures) {
    if (!loop.inlier) outlier_factors_.insert(loop.factor);
  }
  return Status::Ok();
}

Status LaserSlam::Finish() {
  if (finished_) return finish_status_;
  finished_ = true;
  if (times_.empty()) {
    finish_status_ = Status::InvalidArgument("laser slam: the log has no LASER scan");
  } else if (finish_status_ = ConfirmPendingAtTheEnd(); finish_status_.ok()) {
    finish_status_ = SolveNow();
  }
  return finish_status_;
}

Status LaserSlam::Run(const SensorLog& log,
                      const std::function<bool(std::size_t, std::size_t)>& progress) {
  return internal::RunRecords(this, log, progress);
}

std::vector<Pose2> LaserSlam::KeyframePoses() const {
  std::vector<Pose2> out;
  out.reserve(times_.size());
  for (std::size_t k = 0; k < times_.size(); ++k) {
    out.push_back(mapper_.Pose2Estimate(static_cast<Key>(k)).value());
  }
  return out;
}

std::vector<TimedPose> LaserSlam::GraphTrajectory() const {
  std::vector<TimedPose> out;
  const std::vector<Pose2> poses = KeyframePoses();
  for (std::size_t k = 0; k < poses.size(); ++k) {
    out.push_back(TimedPose2d(times_[k], poses[k].x(), poses[k].y(), poses[k].theta()));
  }
  return out;
}

std::vector<TimedPose> LaserSlam::DeadReckoning() const {
  std::vector<TimedPose> out;
  for (std::size_t k = 0; k < times_.size(); ++k) {
    const Pose2& p = dead_reckoning_at_keyframe_[k];
    out.push_back(TimedPose2d(times_[k], p.x(), p.y(), p.theta()));
  }
  return out;
}

}  // namespace fullslam
