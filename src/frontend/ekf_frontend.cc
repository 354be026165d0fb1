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

Status EkfFrontEnd::ProcessScan(const ScanRecord& scan) {
  ekf_.BeginScan();
  const int scan_index = static_cast<int>(scans_.size());
  ScanResult result;
  result.time_s = scan.time_s;
  result.decisions.resize(scan.observations.size());
  std::vector<Eigen::Vector2d> z;
  std::vector<Eigen::Matrix2d> R;
  z.reserve(scan.observations.size());
  R.reserve(scan.observations.size());
  for (std::size_t i = 0; i < scan.observations.size(); ++i) {
    z.emplace_back(scan.observations[i].range, scan.observations[i].bearing_rad);
    R.push_back(scan.Covariance(i));
    const int true_id = scan.observations[i].true_id;
    result.decisions[i].true_id = true_id;
    if (true_id >= 0) {
      result.decisions[i].truth_in_map =
          std::any_of(landmarks_.begin(), landmarks_.end(), [true_id](const Landmark& l) {
            return l.true_id == true_id;
          });
    }
  }
  // Decide: a state index, kNewLandmark, or dropped.
  std::vector<int> decision(z.size(), kNewLandmark);
  if (options_.association == AssociationMethod::kKnown) {
    for (std::size_t i = 0; i < z.size(); ++i) {
      const int id = scan.observations[i].true_id;
      if (id == kUnknownId) {
        return Status::InvalidArgument(
            "known-correspondence mode needs true ids; the scan at t = " +
            std::to_string(scan.time_s) + " s has an observation without one");
      }
      if (id == kFalseDetection) {
        decision[i] = kAmbiguous;
        result.decisions[i].ignored = true;
        continue;
      }
      auto it = index_of_true_id_.find(id);
      decision[i] = it == index_of_true_id_.end() ? kNewLandmark : it->second;
    }
    // Two sightings of one new landmark in one scan: the first creates it.
  } else {
    std::vector<int> candidates(landmarks_.size());
    for (std::size_t k = 0; k < candidates.size(); ++k) candidates[k] = static_cast<int>(k);
    const AssociationResult a =
        Associate(ekf_, z, R, candidates, options_.association, options_.gates);
    jcbb_exhaustions_ += a.jcbb_budget_exhausted ? 1 : 0;
    unsupported_ += a.unsupported;
    decision = a.landmark;
  }
  // Correct with the associated observations.
  std::vector<int> update_landmarks;
  std::vector<Eigen::Vector2d> update_z;
  std::vector<Eigen::Matrix2d> update_noise;
  for (std::size_t i = 0; i < z.size(); ++i) {
    if (decision[i] >= 0) {
      update_landmarks.push_back(decision[i]);
      update_z.push_back(z[i]);
      update_noise.push_back(R[i]);
      Landmark& l = landmarks_[static_cast<std::size_t>(decision[i])];
      result.decisions[i].landmark_id = l.id;
      ++l.sightings;
      if (!l.confirmed && l.sightings >= options_.confirm_sightings) l.confirmed = true;
    } else if (decision[i] == kAmbiguous) {
      result.decisions[i].ambiguous = !result.decisions[i].ignored;
    }
  }
  for (std::size_t k = 0; k < update_landmarks.size(); ++k) {
    result.nis.push_back(
        ekf_.ComputeInnovation(update_landmarks[k], update_z[k], update_noise[k]).mahalanobis2);
  }
  if (options_.batch_update) {
    ekf_.UpdateBatch(update_landmarks, update_z, update_noise);
  } else {
    for (std::size_t k = 0; k < update_landmarks.size(); ++k) {
      ekf_.Update(update_landmarks[k], update_z[k], update_noise[k]);
    }
  }
  // Insert new landmarks.
  for (std::size_t i = 0; i < z.size(); ++i) {
    if (decision[i] != kNewLandmark) continue;
    const int true_id = scan.observations[i].true_id;
    if (options_.association == AssociationMethod::kKnown) {
      auto it = index_of_true_id_.find(true_id);
      if (it != index_of_true_id_.end()) {  // Seen twice in this scan.
        result.decisions[i].ambiguous = true;
        continue;
      }
    }
    const int index = ekf_.AddLandmark(z[i], R[i]);
    Landmark l;
    l.id = options_.association == AssociationMethod::kKnown ? true_id : next_id_++;
    l.true_id = true_id;
    l.sightings = 1;
    l.created_scan = scan_index;
    l.confirmed =
        options_.association == AssociationMethod::kKnown || options_.confirm_sightings <= 1;
    landmarks_.push_back(l);
    if (options_.association == AssociationMethod::kKnown) index_of_true_id_[true_id] = index;
    result.decisions[i].landmark_id = l.id;
    result.decisions[i].created = true;
  }
  // Drop tentative landmarks whose window has passed.
  for (int k = static_cast<int>(landmarks_.size()) - 1; k >= 0; --k) {
    const Landmark& l = landmarks_[static_cast<std::size_t>(k)];
    if (!l.confirmed && scan_index - l.created_scan >= options_.confirm_window_scans) {
      result.removed_ids.push_back(l.id);
      ekf_.RemoveLandmark(k);
      landmarks_.erase(landmarks_.begin() + k);
    }
  }
  scans_.push_back(std::move(result));
  return Status::Ok();
}

}  // namespace fullslam
