#include "fullslam/frontend/ekf_frontend.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <Eigen/Cholesky>

namespace fullslam {

namespace {

// "%g" of each value, blank-separated: enough to recognise the log's numbers.
std::string Join(std::initializer_list<double> values) {
  std::string out;
  for (double v : values) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%g", v);
    out += (out.empty() ? "" : " ") + std::string(buffer);
  }
  return out;
}

std::string JoinMatrix(const Eigen::Ref<const Eigen::MatrixXd>& m) {
  std::string out;
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    for (Eigen::Index j = 0; j < m.cols(); ++j) out += (out.empty() ? "" : " ") + Join({m(i, j)});
  }
  return out;
}

}  // namespace

Status CheckFinite(std::initializer_list<double> values, const std::string& what) {
  for (double v : values) {
    if (!std::isfinite(v))
      return Status::InvalidArgument(what + " (" + Join(values) + ") is not finite");
  }
  return Status::Ok();
}

Status CheckNoiseCovariance(const Eigen::Ref<const Eigen::MatrixXd>& covariance,
                            bool definite,
                            const std::string& what) {
  const std::string shown = what + " (" + JoinMatrix(covariance) + ")";
  if (!covariance.allFinite()) return Status::InvalidArgument(shown + " is not finite");
  const double scale = covariance.cwiseAbs().maxCoeff();
  if ((covariance - covariance.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) {
    return Status::InvalidArgument(shown + " is not symmetric");
  }
  const auto n = covariance.rows();
  const double floor = definite ? 0.0 : 1e-12;
  const Eigen::LLT<Eigen::MatrixXd> llt(covariance + floor * Eigen::MatrixXd::Identity(n, n));
  if (llt.info() != Eigen::Success || (definite && !(covariance.diagonal().minCoeff() > 0.0))) {
    return Status::InvalidArgument(
        shown + (definite ? " is not positive definite" : " is not positive semi-definite"));
  }
  return Status::Ok();
}

EkfFrontEnd::EkfFrontEnd(const SensorLog& log, Options options)
    : options_(std::move(options)),
      ekf_(MakeEstimator(
          options_.estimator, log.start.value_or(Pose2()), options_.start_covariance)) {
  RecordPose(log.start_time_s.value_or(0.0));
}

int EkfFrontEnd::num_confirmed() const {
  return static_cast<int>(std::count_if(
      landmarks_.begin(), landmarks_.end(), [](const Landmark& l) { return l.confirmed; }));
}

void EkfFrontEnd::RecordPose(double time_s) {
  PoseEstimate e{time_s, ekf_->pose(), ekf_->pose_covariance()};
  if (!trajectory_.empty() && trajectory_.back().time_s == time_s) {
    trajectory_.back() = e;
  } else {
    trajectory_.push_back(e);
  }
}

std::string EkfFrontEnd::MotionWhere(const char* tag, double time_s) const {
  return "step " + std::to_string(motion_steps_) + " (" + tag + " at t = " + Join({time_s}) + " s)";
}

std::string EkfFrontEnd::ScanWhere(double time_s) const {
  return "scan " + std::to_string(scans_.size()) + " (t = " + Join({time_s}) + " s)";
}

// A motion record: its numbers checked, then the prediction, then the state.
Status EkfFrontEnd::ProcessMotion(const LogRecord& record) {
  ++motion_steps_;
  std::string where, input;
  Status s;
  if (const auto* o = std::get_if<OdometryRecord>(&record)) {
    where = MotionWhere("ODOM", o->time_s);
    input = "odometry " + Join({o->increment.x(), o->increment.y(), o->increment.theta()});
    s = CheckFinite({o->increment.x(), o->increment.y(), o->increment.theta()}, "odometry");
    if (s.ok()) s = CheckNoiseCovariance(o->covariance, false, "odometry covariance");
    if (s.ok()) ekf_->PredictOdometry(o->increment, o->covariance);
  } else {
    const auto& v = std::get<VelocityRecord>(record);
    where = MotionWhere("VEL", v.time_s);
    input = "velocity v, omega, dt " + Join({v.v, v.omega, v.dt_s});
    s = CheckFinite({v.v, v.omega, v.dt_s}, "velocity v, omega, dt");
    if (s.ok()) {
      s = CheckNoiseCovariance(Eigen::Vector2d(v.var_v, v.var_omega).asDiagonal().toDenseMatrix(),
                               false,
                               "velocity covariance diag(var_v, var_omega)");
    }
    if (s.ok()) ekf_->PredictVelocity(v.v, v.omega, v.dt_s, v.var_v, v.var_omega);
  }
  if (!s.ok()) return Status(s.code(), where + ": " + s.message());
  if (!ekf_->IsFinite()) {
    return Status::SolverFailure(where + ": the EKF state is not finite after the motion " +
                                 "prediction (" + input + ")");
  }
  RecordPose(RecordTime(record));
  return Status::Ok();
}

Status EkfFrontEnd::Process(const LogRecord& record) {
  if (std::holds_alternative<OdometryRecord>(record) ||
      std::holds_alternative<VelocityRecord>(record)) {
    return ProcessMotion(record);
  }
  if (const auto* s = std::get_if<ScanRecord>(&record)) {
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

// Every observation's (range, bearing) finite and its R positive definite.
Status EkfFrontEnd::CheckScan(const ScanRecord& scan) const {
  for (std::size_t i = 0; i < scan.observations.size(); ++i) {
    const Observation& o = scan.observations[i];
    Status s = CheckFinite({o.range, o.bearing_rad}, "range, bearing");
    if (s.ok()) s = CheckNoiseCovariance(scan.Covariance(i), true, "measurement covariance");
    if (!s.ok()) {
      return Status(
          s.code(),
          ScanWhere(scan.time_s) + ", observation " + std::to_string(i + 1) + ": " + s.message());
    }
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

std::vector<int> EkfFrontEnd::AllLandmarkIndices() const {
  std::vector<int> all(landmarks_.size());
  for (std::size_t k = 0; k < all.size(); ++k) all[k] = static_cast<int>(k);
  return all;
}

EkfFrontEnd::Landmark& EkfFrontEnd::RecordSighting(int index) {
  Landmark& l = landmarks_[static_cast<std::size_t>(index)];
  ++l.sightings;
  if (!l.confirmed && l.sightings >= options_.confirm_sightings) l.confirmed = true;
  return l;
}

// Data association against every landmark in the state (association.h).
std::vector<int> EkfFrontEnd::DecideByAssociation(const Measurements& m, ScanResult* result) {
  const AssociationResult a =
      Associate(*ekf_, m.z, m.R, AllLandmarkIndices(), options_.association, options_.gates);
  jcbb_exhaustions_ += a.jcbb_budget_exhausted ? 1 : 0;
  unsupported_ += a.unsupported;
  new_by_exclusion_ += a.new_by_exclusion;
  result->note = a.note;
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
      result->decisions[i].landmark_id = RecordSighting(decision[i]).id;
    } else if (decision[i] == kAmbiguous) {
      result->decisions[i].ambiguous = !result->decisions[i].ignored;
    }
  }
  for (std::size_t k = 0; k < update_landmarks.size(); ++k) {
    result->nis.push_back(
        ekf_->ComputeInnovation(update_landmarks[k], update_z[k], update_noise[k]).mahalanobis2);
  }
  if (options_.batch_update) {
    ekf_->UpdateBatch(update_landmarks, update_z, update_noise);
  } else {
    for (std::size_t k = 0; k < update_landmarks.size(); ++k) {
      ekf_->Update(update_landmarks[k], update_z[k], update_noise[k]);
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
  int created = 0, capped = 0;
  for (std::size_t i = 0; i < decision.size(); ++i) {
    if (decision[i] != kNewLandmark) continue;
    if (created >= options_.max_new_landmarks_per_scan) {
      result->decisions[i].capped = true;
      ++capped;
      continue;
    }
    const int true_id = scan.observations[i].true_id;
    if (known) {
      auto it = index_of_true_id_.find(true_id);
      if (it != index_of_true_id_.end()) {  // Seen twice in this scan.
        result->decisions[i].ambiguous = true;
        continue;
      }
    }
    const int index = ekf_->AddLandmark(m.z[i], m.R[i]);
    Landmark l;
    l.id = known ? true_id : next_id_++;
    l.true_id = true_id;
    l.sightings = 1;
    l.created_scan = scan_index;
    l.confirmed = known || options_.confirm_sightings <= 1;
    landmarks_.push_back(l);
    result->started.emplace_back(l.id, true_id);
    if (known) index_of_true_id_[true_id] = index;
    result->decisions[i].landmark_id = l.id;
    result->decisions[i].created = true;
    ++created;
  }
  if (capped > 0) {
    result->note += std::string(result->note.empty() ? "" : "; ") + "scan with " +
                    std::to_string(decision.size()) + " observations: " + std::to_string(created) +
                    " new landmarks added, " + std::to_string(capped) + " more dropped (at most " +
                    std::to_string(options_.max_new_landmarks_per_scan) + " per scan)";
  }
}

// The estimator decides (OnlineEstimator::AssociatesItself): it chooses
// among the landmarks inside the new-landmark gate of its moments, and its
// decisions are recorded as the association's would be — a landmark it
// starts is tentative until the representative hypothesis has sighted it
// `confirm_sightings` times — and the landmarks it lost are removed.
void EkfFrontEnd::CorrectInEstimator(const ScanRecord& scan,
                                     int scan_index,
                                     const Measurements& m,
                                     ScanResult* result) {
  const std::vector<std::vector<int>> candidates = GatedCandidates(
      *ekf_, m.z, m.R, AllLandmarkIndices(), options_.gates.new_landmark_probability);
  const OnlineEstimator::OwnAssociation own =
      ekf_->CorrectAssociating(m.z, m.R, candidates, options_.max_new_landmarks_per_scan);
  for (std::size_t k = 0; k < own.new_landmarks.size(); ++k) {
    Landmark l;
    l.id = next_id_++;
    l.true_id = scan.observations[static_cast<std::size_t>(own.created_by[k])].true_id;
    l.created_scan = scan_index;
    landmarks_.push_back(l);
    result->started.emplace_back(l.id, l.true_id);
  }
  int capped = 0;
  for (std::size_t i = 0; i < own.landmark.size(); ++i) {
    if (own.landmark[i] < 0) {
      result->decisions[i].capped = true;
      ++capped;
      continue;
    }
    const Landmark& l = RecordSighting(own.landmark[i]);
    result->decisions[i].landmark_id = l.id;
    result->decisions[i].created = own.created[i];
  }
  result->nis = own.nis;
  for (auto it = own.orphaned.rbegin(); it != own.orphaned.rend(); ++it) {
    result->removed_ids.push_back(landmarks_[static_cast<std::size_t>(*it)].id);
    ekf_->RemoveLandmark(*it);
    landmarks_.erase(landmarks_.begin() + *it);
  }
  if (capped > 0) {
    result->note = "scan with " + std::to_string(own.landmark.size()) +
                   " observations: " + std::to_string(capped) + " dropped past " +
                   std::to_string(options_.max_new_landmarks_per_scan) + " new landmarks";
  }
}

// Drops tentative landmarks whose confirmation window has passed, from the
// back so that the state indices still to visit stay valid.
void EkfFrontEnd::DropExpiredTentative(int scan_index, ScanResult* result) {
  for (int k = static_cast<int>(landmarks_.size()) - 1; k >= 0; --k) {
    const Landmark& l = landmarks_[static_cast<std::size_t>(k)];
    if (!l.confirmed && scan_index - l.created_scan >= options_.confirm_window_scans) {
      result->removed_ids.push_back(l.id);
      ekf_->RemoveLandmark(k);
      landmarks_.erase(landmarks_.begin() + k);
    }
  }
}

Status EkfFrontEnd::ProcessScan(const ScanRecord& scan) {
  if (Status s = CheckScan(scan); !s.ok()) return s;
  ekf_->BeginScan();
  const int scan_index = static_cast<int>(scans_.size());
  ScanResult result;
  const Measurements m = ReadObservations(scan, &result);
  // Decide: a state index, kNewLandmark, or dropped (kAmbiguous).
  std::vector<int> decision(m.z.size(), kNewLandmark);
  const bool own = options_.association != AssociationMethod::kKnown && ekf_->AssociatesItself();
  if (own) {
    CorrectInEstimator(scan, scan_index, m, &result);
  } else {
    if (options_.association == AssociationMethod::kKnown) {
      Status s = DecideKnown(scan, &decision, &result);
      if (!s.ok()) return s;
    } else {
      decision = DecideByAssociation(m, &result);
    }
    CorrectAssociated(decision, m, &result);
  }
  for (double nis : result.nis) {
    // S = H P Hᵀ + R with R positive definite can only lose definiteness
    // when P did: every estimate after this would be noise.
    if (!(nis >= 0.0)) {
      return Status::SolverFailure(
          ScanWhere(scan.time_s) + ": an innovation covariance is not positive definite (NIS " +
          std::to_string(nis) +
          "): the EKF covariance lost its definiteness; the noise model is far from the data");
    }
  }
  if (!ekf_->IsFinite()) {
    return Status::SolverFailure(ScanWhere(scan.time_s) +
                                 ": the EKF state is not finite after the correction");
  }
  if (!own) InsertNewLandmarks(scan, scan_index, decision, m, &result);
  if (!ekf_->IsFinite()) {
    return Status::SolverFailure(ScanWhere(scan.time_s) +
                                 ": the EKF state is not finite after the map insertion");
  }
  DropExpiredTentative(scan_index, &result);
  if (!result.note.empty()) notes_.push_back(ScanWhere(scan.time_s) + ": " + result.note);
  scans_.push_back(std::move(result));
  return Status::Ok();
}

}  // namespace fullslam
