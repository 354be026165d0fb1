#include "fullslam/frontend/ekf_frontend.h"

#include <algorithm>

namespace fullslam {

EkfFrontEnd::EkfFrontEnd(const SensorLog& log, Options options)
    : options_(std::move(options)),
      ekf_(log.start.value_or(Pose2()), options_.start_covariance, options_.ekf) {
  RecordPose(log.start_time_s.value_or(0.0));
}

int EkfFrontEnd::num_confirmed() const {
  return static_cast<int>(std::count_if(
      landmarks_.begin(), landmarks_.end(), [](const Landmark& l) { return l.confirmed; }));
}

void EkfFrontEnd::RecordPose(double time_s) {
  PoseEstimate e{time_s, ekf_.pose(), ekf_.pose_covariance()};
  if (!trajectory_.empty() && trajectory_.back().time_s == time_s) {
    trajectory_.back() = e;
  } else {
    trajectory_.push_back(e);
  }
}

Status EkfFrontEnd::Process(const LogRecord& record) {
  if (const auto* o = std::get_if<OdometryRecord>(&record)) {
    ekf_.PredictOdometry(o->increment, o->covariance);
    RecordPose(o->time_s);
  } else if (const auto* v = std::get_if<VelocityRecord>(&record)) {
    ekf_.PredictVelocity(v->v, v->omega, v->dt_s, v->var_v, v->var_omega);
    RecordPose(v->time_s);
  } else if (const auto* s = std::get_if<ScanRecord>(&record)) {
    Status status = ProcessScan(*s);
    if (!status.ok()) return status;
    RecordPose(s->time_s);
  }
  return Status::Ok();
}

Status EkfFrontEnd::Run(const SensorLog& log) {
  for (const auto& record : log.records) {
    Status s = Process(record);
    if (!s.ok()) return s;
  }
  return Status::Ok();
}

// The scan's observations as measurements; starts its result with each
// observation's true id (and, for evaluation only, whether that landmark is
// already mapped) before anything is decided.
EkfFrontEnd::Measurements EkfFrontEnd::ReadObservations(const ScanRecord& scan,
                                                        ScanResult* result) const {
  result->time_s = scan.time_s;
  result->decisions.resize(scan.observations.size());
  Measurements m;
  m.z.reserve(scan.observations.size());
  m.R.reserve(scan.observations.size());
  for (std::size_t i = 0; i < scan.observations.size(); ++i) {
    m.z.emplace_back(scan.observations[i].range, scan.observations[i].bearing_rad);
    m.R.push_back(scan.Covariance(i));
    const int true_id = scan.observations[i].true_id;
    result->decisions[i].true_id = true_id;
    if (true_id >= 0) {
      result->decisions[i].truth_in_map =
          std::any_of(landmarks_.begin(), landmarks_.end(), [true_id](const Landmark& l) {
            return l.true_id == true_id;
          });
    }
  }
  return m;
}

// Known correspondences: the landmark with the observation's true id, a new
// one, or none for a known false detection. Two sightings of one new
// landmark in one scan both say kNewLandmark: InsertNewLandmarks lets the
// first create it.
Status EkfFrontEnd::DecideKnown(const ScanRecord& scan,
                                std::vector<int>* decision,
                                ScanResult* result) const {
  for (std::size_t i = 0; i < decision->size(); ++i) {
    const int id = scan.observations[i].true_id;
    if (id == kUnknownId) {
      return Status::InvalidArgument("known-correspondence mode needs true ids; the scan at t = " +
                                     std::to_string(scan.time_s) +
                                     " s has an observation without one");
    }
    if (id == kFalseDetection) {
      (*decision)[i] = kAmbiguous;
      result->decisions[i].ignored = true;
      continue;
    }
    auto it = index_of_true_id_.find(id);
    (*decision)[i] = it == index_of_true_id_.end() ? kNewLandmark : it->second;
  }
  return Status::Ok();
}

// Data association against every landmark in the state (association.h).
std::vector<int> EkfFrontEnd::DecideByAssociation(const Measurements& m) {
  std::vector<int> candidates(landmarks_.size());
  for (std::size_t k = 0; k < candidates.size(); ++k) candidates[k] = static_cast<int>(k);
  const AssociationResult a =
      Associate(ekf_, m.z, m.R, candidates, options_.association, options_.gates);
  jcbb_exhaustions_ += a.jcbb_budget_exhausted ? 1 : 0;
  unsupported_ += a.unsupported;
  return a.landmark;
}

// Counts the sightings of the associated landmarks (confirming those seen
// often enough), records each correction's NIS before any of them, and
// corrects the state with them: jointly or one at a time.
void EkfFrontEnd::CorrectAssociated(const std::vector<int>& decision,
                                    const Measurements& m,
                                    ScanResult* result) {
  std::vector<int> update_landmarks;
  std::vector<Eigen::Vector2d> update_z;
  std::vector<Eigen::Matrix2d> update_noise;
  for (std::size_t i = 0; i < decision.size(); ++i) {
    if (decision[i] >= 0) {
      update_landmarks.push_back(decision[i]);
      update_z.push_back(m.z[i]);
      update_noise.push_back(m.R[i]);
      Landmark& l = landmarks_[static_cast<std::size_t>(decision[i])];
      result->decisions[i].landmark_id = l.id;
      ++l.sightings;
      if (!l.confirmed && l.sightings >= options_.confirm_sightings) l.confirmed = true;
    } else if (decision[i] == kAmbiguous) {
      result->decisions[i].ambiguous = !result->decisions[i].ignored;
    }
  }
  for (std::size_t k = 0; k < update_landmarks.size(); ++k) {
    result->nis.push_back(
        ekf_.ComputeInnovation(update_landmarks[k], update_z[k], update_noise[k]).mahalanobis2);
  }
  if (options_.batch_update) {
    ekf_.UpdateBatch(update_landmarks, update_z, update_noise);
  } else {
    for (std::size_t k = 0; k < update_landmarks.size(); ++k) {
      ekf_.Update(update_landmarks[k], update_z[k], update_noise[k]);
    }
  }
}

// Adds a landmark for every observation decided new: with known
// correspondences under its true id, confirmed at once (a second sighting
// in the same scan is marked ambiguous instead); otherwise under the next
// id, tentative unless one sighting confirms.
void EkfFrontEnd::InsertNewLandmarks(const ScanRecord& scan,
                                     int scan_index,
                                     const std::vector<int>& decision,
                                     const Measurements& m,
                                     ScanResult* result) {
  const bool known = options_.association == AssociationMethod::kKnown;
  for (std::size_t i = 0; i < decision.size(); ++i) {
    if (decision[i] != kNewLandmark) continue;
    const int true_id = scan.observations[i].true_id;
    if (known) {
      auto it = index_of_true_id_.find(true_id);
      if (it != index_of_true_id_.end()) {  // Seen twice in this scan.
        result->decisions[i].ambiguous = true;
        continue;
      }
    }
    const int index = ekf_.AddLandmark(m.z[i], m.R[i]);
    Landmark l;
    l.id = known ? true_id : next_id_++;
    l.true_id = true_id;
    l.sightings = 1;
    l.created_scan = scan_index;
    l.confirmed = known || options_.confirm_sightings <= 1;
    landmarks_.push_back(l);
    if (known) index_of_true_id_[true_id] = index;
    result->decisions[i].landmark_id = l.id;
    result->decisions[i].created = true;
  }
}

// Drops tentative landmarks whose confirmation window has passed, from the
// back so that the state indices still to visit stay valid.
void EkfFrontEnd::DropExpiredTentative(int scan_index, ScanResult* result) {
  for (int k = static_cast<int>(landmarks_.size()) - 1; k >= 0; --k) {
    const Landmark& l = landmarks_[static_cast<std::size_t>(k)];
    if (!l.confirmed && scan_index - l.created_scan >= options_.confirm_window_scans) {
      result->removed_ids.push_back(l.id);
      ekf_.RemoveLandmark(k);
      landmarks_.erase(landmarks_.begin() + k);
    }
  }
}

Status EkfFrontEnd::ProcessScan(const ScanRecord& scan) {
  ekf_.BeginScan();
  const int scan_index = static_cast<int>(scans_.size());
  ScanResult result;
  const Measurements m = ReadObservations(scan, &result);
  // Decide: a state index, kNewLandmark, or dropped (kAmbiguous).
  std::vector<int> decision(m.z.size(), kNewLandmark);
  if (options_.association == AssociationMethod::kKnown) {
    Status s = DecideKnown(scan, &decision, &result);
    if (!s.ok()) return s;
  } else {
    decision = DecideByAssociation(m);
  }
  CorrectAssociated(decision, m, &result);
  InsertNewLandmarks(scan, scan_index, decision, m, &result);
  DropExpiredTentative(scan_index, &result);
  scans_.push_back(std::move(result));
  return Status::Ok();
}

}  // namespace fullslam
