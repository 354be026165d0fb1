// fullslam/eval/association_score.h
//
// How right a final set of association decisions is, against true ids: one
// definition for the filter's decisions and the graph's, so the two can be
// set side by side. Each observation ends on a landmark (a cluster) or on
// none. A landmark's identity is the true id most of its observations carry
// (ties: the smaller id; false detections, true id −1, are an identity of
// their own that no true landmark shares). Then
//  - precision = observations on a landmark whose true id (≥ 0) is that
//    landmark's identity / observations on a landmark;
//  - recall = observations of true landmark t on t's principal landmark (of
//    the landmarks with identity t, the one holding most of t) /
//    observations of a true landmark (true id ≥ 0): an observation on a
//    copy, or on none, is not recalled;
//  - landmarks: how many held an observation; true_landmarks: how many true
//    ids were observed.
// Unlike the filter's decision-time figures (run_metrics.h), this scores
// where observations ended, so a merge or a re-association that fixes an
// early mistake counts.
// Thread-safety: a pure function; safe to call concurrently.
#ifndef FULLSLAM_EVAL_ASSOCIATION_SCORE_H_
#define FULLSLAM_EVAL_ASSOCIATION_SCORE_H_

#include <cstddef>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "fullslam/frontend/ekf_frontend.h"

namespace fullslam {

struct AssignedObservation {
  int true_id = -2;                   // kUnknownId (sensor_log.h) when the log has none.
  std::optional<long long> landmark;  // The cluster it ended on, if any.
};

struct AssociationScore {
  double precision = 0.0, recall = 0.0;
  std::size_t observations = 0;  // With a true id (≥ 0, or −1: a false detection).
  std::size_t assigned = 0, correct = 0, of_true = 0, recalled = 0;
  std::size_t landmarks = 0, true_landmarks = 0;
  // {"precision", "recall", "observations", "assigned", "correct", "recalled",
  //  "landmarks", "true_landmarks"}; precision is null when nothing was assigned,
  // recall when no true landmark was observed.
  std::string ToJson() const;
};

// The front end's final decisions: every observation of every scan, on its
// landmark when that landmark is confirmed at the end (a tentative one that
// was dropped holds nothing).
std::vector<AssignedObservation> FrontEndAssignments(const EkfFrontEnd& frontend);

// Each landmark's identity as defined above: the true id (≥ −1) most of its
// observations carry, the smaller on ties.
std::map<long long, int> LandmarkIdentities(const std::vector<AssignedObservation>& observations);

// None when no observation has a true id (≥ −1).
std::optional<AssociationScore> ScoreAssociation(
    const std::vector<AssignedObservation>& observations);

}  // namespace fullslam

#endif  // FULLSLAM_EVAL_ASSOCIATION_SCORE_H_
