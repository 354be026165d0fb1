// fullslam/slam/graph_association.h
//
// Back-end sighting re-association: after a solve, the graph revisits the
// associations the front end made. What a pass promises:
//  - a range–bearing sighting is examined when its residual at the solved
//    estimate fails its χ² test: eᵀ Ω e > χ²₂⁻¹(1 − residual_significance)
//    (e the residual, Ω the sighting's information; no kernel), and so is
//    every sighting an earlier pass switched off;
//  - the examined sightings of one scan (one pose) are re-assigned jointly
//    by the front end's own association (association.h: the gate, JCBB and
//    the support test; its mutual_exclusion is not used: the candidates
//    already leave out what the scan holds, and the rule below decides
//    what is new) on the graph's joint marginal of that pose and the
//    candidate landmarks: ν = z − h(x, l), S = H Σ Hᵀ + R with Σ the joint
//    covariance of (x, l₀ … l_k) from one factorisation per pass. The
//    candidates of a sighting are the landmarks with an enabled sighting
//    within gating_radius of where the sighting puts its landmark, less
//    those the scan's other (unexamined) sightings hold: one scan sees an
//    object once;
//  - an examined sighting with no other candidate, within the
//    new-landmark gate of its own landmark by its χ², is kept at once: its
//    D² under S ⪰ R is no larger, so the joint test could only keep it;
//  - the outcome per examined sighting: kept (the same landmark; a
//    switched-off one is enabled again), moved (to another landmark: the
//    factor is removed for good and a copy added on the new landmark, the
//    same measurement, information and kernel), a new landmark (beyond the
//    new-landmark gate of every candidate, when a key is given for it), or
//    switched off (between the gates: neither is certain, so it pulls on
//    nothing until a later pass decides);
//  - visibility (negative information), when on: a candidate landmark is
//    refused for the scan at pose p when, from the poses p − window …
//    p + window other than p, it was predicted inside max_range and the
//    field of view (at the estimates) m times and never sighted, with
//    (1 − detection_probability)^m < significance: a landmark there should
//    have been seen. The landmarks the scan's examined sightings are on are
//    never refused (keeping is not a new match);
//  - Σ includes the sighting under test (the marginals come from the solve
//    it took part in): S is slightly small, which makes keeping a sighting
//    harder, not easier. A kernel on the sightings (OnlineSlam's
//    landmark_robust) bounds how far a wrong one pulled the estimate;
//  - an error in the options or the marginals changes nothing (applying
//    the decisions adds factors on variables that exist: it cannot fail).
// Mapper::UndoMerge after a pass moved one of that merge's copies would
// enable the original sighting beside the move: OnlineSlam never undoes.
// Thread-safety: none; one SightingReassociation per Mapper, one thread.
#ifndef FULLSLAM_SLAM_GRAPH_ASSOCIATION_H_
#define FULLSLAM_SLAM_GRAPH_ASSOCIATION_H_

#include <cstddef>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "fullslam/backend/mapper.h"
#include "fullslam/common/status.h"
#include "fullslam/frontend/association.h"

namespace fullslam {

class SightingReassociation {
 public:
  struct Options {
    // Run a pass after every solve (OnlineSlam); Pass() works either way.
    bool enabled = false;
    // α of a sighting's residual test: the chance that a right sighting is
    // examined (χ²₂ bound −2 ln α: 9.21 at 0.01).
    double residual_significance = 0.01;
    // The joint association's gates, JCBB budget and support test.
    AssociationOptions gates;
    // Most distance [m] between where a sighting puts its landmark and a
    // candidate landmark's estimate; bounds the work, not the decision.
    double gating_radius = 3.0;
    // The visibility test (negative information); off by default.
    struct Visibility {
      bool enabled = false;
      double max_range = 15.0;                   // The sensor's [m].
      double field_of_view = 6.283185307179586;  // Full width [rad], centred ahead.
      double detection_probability = 0.9;        // Of a visible landmark.
      double significance = 0.05;
      int window = 5;  // Poses (scans) each side.
    } visibility;

    // The island test, after the per-scan decisions (off by default; it
    // needs a key for new landmarks). An island starts at a sighted pose
    // whose odometry chain from the previous sighted pose leaves a heading
    // σ above gap_heading_sigma (the chain's covariance at the estimates)
    // and runs to the next such pose; the stretch from the first pose is
    // the map's frame, never an island. An island with min_objects to
    // max_objects objects (its landmarks with at least min_sightings
    // sightings from it, each fitted to those alone, poses held) is
    // matched as a whole onto the landmarks outside it (each fitted to its
    // outside sightings; a landmark the island sights without it being an
    // object is left out, since an object moved onto it would share a
    // scan with that sighting). Each object's candidates are the
    // max_candidates nearest within 3σ of what the gap's covariance lets
    // it move (plus 3 floor_sigma). Every rigid motion that two
    // object–candidate pairs define (objects at least 4 floor_sigma apart,
    // the two segments' lengths within 3 floor_sigma) and that the gap's
    // covariance allows (its correction at the island's first pose inside
    // χ²₃ at the new-landmark probability) is scored by how many objects
    // then lie inside the association gate of a distinct candidate (under
    // the two fits' covariances plus floor_sigma²). When the best motion
    // pairs more objects than the island's own decisions do (objects on
    // outside landmarks), at least min_objects and at least half its
    // objects, the island's sightings move: a paired object to its
    // landmark, an unpaired one that sat on an outside landmark to a new
    // one. What undoes a filter that, after a long blind stretch, matched
    // the first landmarks it saw in a wrong frame and mapped the rest of
    // the stretch there. Islands are taken in log order and a pass moves
    // at most one: the motion is not applied to the island's poses, so
    // they keep the old frame until the next solve pulls them over (and
    // the next island's match would see that frame in the fits). Later
    // sightings the front end adds to a copy the test emptied go to that
    // copy. Cost per island: O(objects² · max_candidates² · objects ·
    // max_candidates).
    struct Islands {
      bool enabled = false;
      double gap_heading_sigma = 0.15;  // [rad]
      int min_objects = 3;
      int max_objects = 30;
      int min_sightings = 3;
      // Added to both points' covariances in the match: what the fits with
      // the poses held leave out (the island's own drift) [m].
      double floor_sigma = 0.1;
      int max_candidates = 20;
    } islands;

    // The split test, after the islands (off by default; it needs a key for
    // new landmarks and the front end's dropped observations, AddDropped).
    // Two observations in one scan are two objects: a dropped observation
    // whose point (at its pose's estimate) lies nearer landmark A than any
    // other landmark, within gating_radius, from a scan that sights A, is a
    // pair with that sighting, evidence that A blends two objects the
    // filter could not tell apart when it decided. With at least min_pairs
    // pairs, A's sightings and the pairs' dropped points are split into two
    // clusters by a two-centre fit in which a pair's members always go to
    // different centres (each sighting's point with its measurement
    // covariance plus floor_sigma² per axis, the poses held). The split is
    // made when the centres are apart, as the pairs measure it (their
    // difference's D² under 2/n times the pairs' mean point covariance, n
    // pairs, reaches χ²₂ at separation_probability) and as one sighting
    // sees it (at least min_separation_sigma under the mean point
    // covariance: twins that one sighting cannot tell apart stay one
    // landmark, since their single sightings would be split by chance; at
    // 2σ about one in six goes to the wrong side), and when at
    // least fit_fraction of the pairs have both members inside the
    // association gate (χ²₂ at gates.gate_probability) of their
    // centre (the fit starts from the principal axis of the pairs'
    // differences, which the poses' errors do not move). The centre
    // holding more of A's sightings keeps A; the other
    // becomes a landmark, or is an existing one when its centre is inside
    // the gate of a landmark no pair's scan sights (then one pair is
    // enough: each dropped point must pass that landmark's gate). A's
    // sightings on the other side, inside its gate and from scans that do
    // not sight it, move there; the pairs' dropped observations inside
    // their centre's gate get a sighting factor there (adopted()); no pose
    // ends with two sightings of one landmark. A landmark is split once.
    // At the passes after a split, the per-scan JCBB also examines, once
    // each, the sightings the split landmarks gain and the dropped
    // observations within gating_radius of them (one may be given a
    // landmark its scan does not hold). An adoption whose landmark (not a
    // split's) is left with nothing but adoptions, the sightings beside it
    // having moved away, goes back to the dropped list. floor_sigma > 0.
    struct Split {
      bool enabled = false;
      int min_pairs = 5;
      double separation_probability = 0.999;
      double min_separation_sigma = 2.0;
      double fit_fraction = 0.75;
      double floor_sigma = 0.05;  // [m]
    } split;

    // 0 < residual_significance < 1; gating_radius finite and > 0; the
    // gates' probabilities in (0, 1); visibility: max_range and
    // field_of_view (≤ 2π) > 0, detection_probability and significance in
    // (0, 1), window ≥ 1.
    Status Validate() const;
  };

  struct Summary {
    std::size_t sightings = 0;     // Range–bearing sightings looked at.
    std::size_t flagged = 0;       // Enabled ones whose residual test failed.
    std::size_t reconsidered = 0;  // Switched off by an earlier pass, examined again.
    std::size_t scans = 0;         // Scans (poses) with an examined sighting.
    std::size_t kept = 0, moved = 0, new_landmarks = 0, switched_off = 0, restored = 0;
    // Of kept: examined sightings with no rival landmark near them and
    // within the new-landmark gate of their own, kept without marginals.
    std::size_t settled = 0;
    // Candidate landmarks the visibility test refused (per scan).
    std::size_t refused_by_visibility = 0;
    // The island test: islands found, tested, re-associated, sightings moved.
    std::size_t islands = 0, islands_tested = 0, islands_reassociated = 0;
    std::size_t island_sightings_moved = 0;
    // The split test: landmarks with a dropped observation paired to one of
    // their sightings, splits made (onto a new landmark, onto an existing
    // one), sightings moved, dropped observations given a sighting.
    std::size_t split_candidates = 0, splits = 0, splits_onto_existing = 0;
    std::size_t split_sightings_moved = 0, dropped_adopted = 0;
    // Sightings of split landmarks examined though their residual passed.
    std::size_t split_examined = 0;
    // Adoptions taken back: their landmark held nothing else.
    std::size_t adoptions_revoked = 0;
    double covariance_time_s = 0.0;  // Of time_s: the joint marginals.
    double time_s = 0.0;
    std::string message;  // Why a pass failed (OnlineSlam records it); empty if not.
  };

  // One sighting's factor replaced by another (a move or a new landmark).
  struct Move {
    FactorId from = 0, to = 0;
    Key from_landmark = 0, to_landmark = 0;
  };

  // An observation the front end left without a landmark (ambiguous,
  // capped, …), kept for the split test; `tag` is the caller's.
  struct Dropped {
    Key pose = 0;
    double range = 0.0, bearing_rad = 0.0;
    Eigen::Matrix2d information = Eigen::Matrix2d::Identity();
    RobustLoss robust;
    std::size_t tag = 0;
  };

  explicit SightingReassociation(Options options);

  // Keeps a dropped observation of pose `d.pose` (a pose of the graph by
  // the next pass); refused when not finite or the information is not
  // positive definite.
  Status AddDropped(const Dropped& d);
  // (tag, factor) of every adoption of a dropped observation (a split's,
  // or a pass's JCBB pairing it with a landmark its scan does not hold), in
  // order: a tag adopted again later appears again (the last is current);
  // the factor may have moved since (Current()), or been removed when its
  // adoption was taken back (RevokeLoneAdoptions).
  const std::vector<std::pair<std::size_t, FactorId>>& adopted() const { return adopted_; }

  // One pass at the mapper's current estimates (call after a solve).
  // `new_landmark_key` gives the key of each landmark a pass creates (keys
  // not in the graph); empty: a sighting that matches nothing is switched
  // off instead.
  Result<Summary> Pass(Mapper* mapper, const std::function<Key()>& new_landmark_key);

  const Options& options() const { return options_; }
  const std::vector<Summary>& passes() const { return passes_; }
  const std::vector<Move>& moves() const { return moves_; }
  // The factor that now carries the sighting added as `factor` (itself if
  // no pass moved it), and whether a pass has it switched off.
  FactorId Current(FactorId factor) const;
  bool SwitchedOff(FactorId factor) const { return switched_off_.count(factor) != 0; }

 private:
  Status MoveSighting(Mapper* mapper, FactorId factor, Key to);
  Status ReassociateIslands(Mapper* mapper,
                            const std::function<Key()>& new_landmark_key,
                            Summary* summary);

  Status SplitLandmarks(Mapper* mapper,
                        const std::function<Key()>& new_landmark_key,
                        Summary* summary);
  // Dropped observation d as a sighting of `landmark`, recorded.
  Status Adopt(Mapper* mapper, std::size_t d, Key landmark, Summary* summary);
  // Drops the dropped observations flagged in `adopted` (same indexing).
  void ForgetAdopted(const std::vector<bool>& adopted);
  Status RevokeLoneAdoptions(Mapper* mapper, Summary* summary);

  Options options_;
  std::vector<Dropped> dropped_;  // Not yet adopted.
  // Per dropped observation: whether a pass may examine it (once after it
  // is added, and again after a split).
  std::vector<char> dropped_due_;
  // Sightings of split landmarks from this factor on are examined (each
  // once, at the first pass after it was added).
  FactorId split_examined_from_ = 0;
  std::vector<std::pair<std::size_t, FactorId>> adopted_;
  // Landmarks a split made or cut: each sighting they gain afterwards is
  // examined once (split_examined_from_), and so is each due dropped
  // observation near them; they are not split again, and their adoptions
  // are never taken back.
  std::set<Key> split_landmarks_;
  // The adopted sightings (factor → the dropped observation it was).
  std::map<FactorId, Dropped> adoption_of_;
  std::vector<Summary> passes_;
  std::vector<Move> moves_;
  std::unordered_map<FactorId, FactorId> moved_to_;
  std::set<FactorId> switched_off_;
};

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_GRAPH_ASSOCIATION_H_
