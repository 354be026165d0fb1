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
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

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
    double covariance_time_s = 0.0;  // Of time_s: the joint marginals.
    double time_s = 0.0;
    std::string message;  // Why a pass failed (OnlineSlam records it); empty if not.
  };

  // One sighting's factor replaced by another (a move or a new landmark).
  struct Move {
    FactorId from = 0, to = 0;
    Key from_landmark = 0, to_landmark = 0;
  };

  explicit SightingReassociation(Options options);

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

  Options options_;
  std::vector<Summary> passes_;
  std::vector<Move> moves_;
  std::unordered_map<FactorId, FactorId> moved_to_;
  std::set<FactorId> switched_off_;
};

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_GRAPH_ASSOCIATION_H_
