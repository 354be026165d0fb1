#include "fullslam/slam/online_slam.h"

#include <algorithm>
#include <exception>
#include <memory>
#include <optional>
#include <thread>
#include <unordered_map>
#include <utility>
#include <variant>

#include "fullslam/common/check.h"
#include "slam/bounded_queue.h"
#include "slam/run_records.h"

namespace fullslam {

Status OnlineSlam::Options::Validate() const {
  if (Status s = incremental.Validate(); !s.ok()) return s;
  if (solve_every < 0) {
    return Status::InvalidArgument("solve_every = " + std::to_string(solve_every) +
                                   " must be >= 0");
  }
  if (association_every < 1) {
    return Status::InvalidArgument("association_every = " + std::to_string(association_every) +
                                   " must be >= 1");
  }
  if (final_merge_rounds < 0) {
    return Status::InvalidArgument("final_merge_rounds = " + std::to_string(final_merge_rounds) +
                                   " must be >= 0");
  }
  if (Status s = merge.Validate(); !s.ok()) return s;
  if (Status s = reassociation.Validate(); !s.ok()) return s;
  return solver.Validate();
}

namespace {

Mapper::Options MapperOptions(const OnlineSlam::Options& options) {
  Mapper::Options m;
  m.solver = options.solver;
  m.solve_every = 0;  // OnlineSlam schedules the solves itself (in motion steps).
  m.keep_problem = options.keep_problem;
  m.merge = options.merge;
  m.merge.enabled = false;  // OnlineSlam runs the passes on its own schedule.
  m.incremental = options.incremental;
  return m;
}

// The increment of one motion record (ODOM or VEL), for dead reckoning.
Pose2 LastIncrement(const LogRecord& record) {
  MotionAccumulator one;
  one.Add(record);
  return one.increment();
}

TimedPose ToTimedPose(double time_s, const Pose2& pose) {
  return TimedPose2d(time_s, pose.x(), pose.y(), pose.theta());
}

}  // namespace

OnlineSlam::OnlineSlam(const SensorLog& log, Options options)
    : options_(std::move(options)),
      frontend_(log, options_.frontend),
      mapper_(MapperOptions(options_)),
      reassociation_(options_.reassociation) {
  while (landmark_offset_ <= static_cast<Key>(log.NumMotions()) + 1) landmark_offset_ *= 10;
  const Pose2 start = log.start.value_or(Pose2());
  (void)mapper_.AddPose(0, start);                // Held by the gauge (smallest id).
  filter_pose_ = filter_at_newest_pose_ = start;  // The filter starts there too.
  pose_times_.push_back(log.start_time_s.value_or(0.0));
  dead_reckoning_.push_back(start);
  dead_reckoning_motion_ = start;
}

Status OnlineSlam::Process(const LogRecord& record) {
  if (Status s = CheckUsable("Process"); !s.ok()) return s;
  return TakeStep(record, RunFrontEnd(record));
}

OnlineSlam::FrontEndStep OnlineSlam::RunFrontEnd(const LogRecord& record) {
  FrontEndStep step;
  step.status = frontend_.Process(record);
  if (step.status.ok()) step.filter_pose = frontend_.estimator().pose();
  if (!step.status.ok() || !std::holds_alternative<ScanRecord>(record)) return step;
  step.scan_index = static_cast<int>(frontend_.scans().size()) - 1;
  const auto& result = frontend_.scans().back();
  step.decisions.reserve(result.decisions.size());
  for (const auto& d : result.decisions) step.decisions.emplace_back(d.landmark_id, d.true_id);
  step.removed_ids = result.removed_ids;
  // The list changes only when a landmark is added, confirmed or dropped.
  const auto& landmarks = frontend_.landmarks();
  const auto same = [&landmarks](const std::vector<std::pair<int, bool>>& list) {
    return std::equal(
        list.begin(),
        list.end(),
        landmarks.begin(),
        landmarks.end(),
        [](const auto& a, const auto& b) { return a.first == b.id && a.second == b.confirmed; });
  };
  if (!last_landmarks_ || !same(*last_landmarks_)) {
    auto list = std::make_shared<std::vector<std::pair<int, bool>>>();
    list->reserve(landmarks.size());
    for (const auto& l : landmarks) list->emplace_back(l.id, l.confirmed);
    last_landmarks_ = std::move(list);
  }
  step.landmarks = last_landmarks_;
  return step;
}

Status OnlineSlam::TakeStep(const LogRecord& record, const FrontEndStep& step) {
  if (!step.status.ok()) return step.status;
  filter_pose_ = step.filter_pose;
  if (motion_.Add(record)) {
    dead_reckoning_motion_ = dead_reckoning_motion_ * LastIncrement(record);
    return options_.pose_per_motion ? FlushMotion() : Status::Ok();
  }
  if (const auto* scan = std::get_if<ScanRecord>(&record)) {
    // The pose is the robot's at the scan (logs whose odometry and scans are
    // not stamped together, e.g. CARMEN's, stamp it with the scan's time).
    if (motion_.pending()) motion_.set_time_s(std::max(motion_.time_s(), scan->time_s));
    if (Status s = FlushMotion(); !s.ok()) return s;
    return AddScanFactors(*scan, step);
  }
  return Status::Ok();
}

Status OnlineSlam::FlushMotion() {
  if (!motion_.pending()) return Status::Ok();
  if (options_.solve_every > 0 && steps_since_solve_ >= options_.solve_every) {
    if (Status s = SolveNow(); !s.ok()) return s;
  } else if (options_.incremental.enabled) {
    // A window that fails is solved in full by Mapper::Update: a local
    // summary is a successful one.
    Optimizer::Summary update = mapper_.Update();
    if (!update.local) {
      if (Status s = AfterFullSolve(std::move(update)); !s.ok()) return s;
    } else {
      ++window_updates_.count;
      window_updates_.time_s += update.time_s;
    }
  }
  const Key next = current_pose_ + 1;
  // The newest estimate is there: the mapper made it.
  const Pose2 newest = mapper_.Pose2Estimate(current_pose_).value();
  const Pose2 initial = options_.poses_from_filter
                            ? newest * (filter_at_newest_pose_.Inverse() * filter_pose_)
                            : newest * motion_.increment();
  auto added =
      mapper_.AddOdometry(current_pose_, next, motion_.increment(), motion_.Information(), initial);
  if (!added.ok()) return added.status();
  filter_at_newest_pose_ = filter_pose_;
  current_pose_ = next;
  pose_times_.push_back(motion_.time_s());
  dead_reckoning_.push_back(dead_reckoning_motion_);
  motion_.Clear();
  ++steps_since_solve_;
  return Status::Ok();
}

Status OnlineSlam::AddScanFactors(const ScanRecord& scan, const FrontEndStep& step) {
  for (std::size_t i = 0; i < step.decisions.size(); ++i) {
    const auto [id, true_id] = step.decisions[i];
    observations_.push_back({step.scan_index, static_cast<int>(i), true_id, std::nullopt});
    if (id < 0) {
      // The split test revisits what the filter left without a landmark.
      if (options_.reassociation.enabled && options_.reassociation.split.enabled) {
        SightingReassociation::Dropped d;
        d.pose = current_pose_;
        d.range = scan.observations[i].range;
        d.bearing_rad = scan.observations[i].bearing_rad;
        d.information = scan.Covariance(i).inverse();
        d.robust = options_.landmark_robust;
        d.tag = observations_.size() - 1;
        if (Status s = reassociation_.AddDropped(d); !s.ok()) return s;
      }
      continue;
    }
    pending_[id].push_back({observations_.size() - 1,
                            current_pose_,
                            scan.observations[i].range,
                            scan.observations[i].bearing_rad,
                            scan.Covariance(i).inverse(),
                            scan.observations[i].descriptor});
  }
  for (int id : step.removed_ids) pending_.erase(id);
  if (pending_.empty()) return Status::Ok();
  // Move the factors of confirmed landmarks into the graph.
  std::unordered_map<int, bool> confirmed(step.landmarks->begin(), step.landmarks->end());
  for (auto it = pending_.begin(); it != pending_.end();) {
    auto c = confirmed.find(it->first);
    if (c == confirmed.end()) {  // Gone from the filter without a removal note.
      it = pending_.erase(it);
      continue;
    }
    if (!c->second) {
      ++it;
      continue;
    }
    // A landmark merged away feeds the one it went into.
    const Key landmark = mapper_.MergedInto(landmark_offset_ + it->first);
    for (const PendingFactor& f : it->second) {
      auto added = mapper_.AddRangeBearing(
          f.pose, landmark, f.range, f.bearing, f.information, options_.landmark_robust);
      if (!added.ok()) return added.status();
      observations_[f.observation].factor = *added;
      if (f.descriptor) {
        if (Status s = mapper_.AddLandmarkDescriptor(landmark, *f.descriptor); !s.ok()) return s;
      }
    }
    in_graph_[it->first] = true;
    it = pending_.erase(it);
  }
  return Status::Ok();
}

Status OnlineSlam::SolveNow() { return AfterFullSolve(mapper_.Solve()); }

// Records a full solve and runs what follows one: the back-end
// association passes when due, the newest pose's marginal.
Status OnlineSlam::AfterFullSolve(Optimizer::Summary summary) {
  SolveRecord record;
  record.summary = std::move(summary);
  steps_since_solve_ = 0;
  if (!record.summary.ok()) {
    return Status::SolverFailure("solve at step " + std::to_string(current_pose_) +
                                 " failed: " + record.summary.BriefReport());
  }
  record.step = static_cast<int>(current_pose_);
  record.log_time_s = pose_times_.back();
  record.poses = static_cast<std::size_t>(current_pose_) + 1;
  // Back-end association on every association_every-th solve and on the
  // final ones (Finish sets finished_ first).
  const bool due =
      finished_ || (solves_.size() + 1) % static_cast<std::size_t>(options_.association_every) == 0;
  if (options_.merge.enabled && due) {
    // A failed pass changes nothing; its summary says why.
    auto pass = mapper_.MergeLandmarks();
    if (pass.ok()) {
      record.merge = *pass;
    } else {
      record.merge.message = pass.status().message();
    }
  }
  if (options_.reassociation.enabled && due) {
    const auto new_key = [this] {
      return landmark_offset_ + kGraphLandmarkIdBase + graph_landmarks_made_++;
    };
    auto pass = reassociation_.Pass(&mapper_, new_key);
    if (pass.ok()) {
      record.reassociation = *pass;
    } else {
      record.reassociation.message = pass.status().message();
    }
    // Dropped observations a split gave a sighting are scored from now on.
    for (const auto& [tag, factor] : reassociation_.adopted()) {
      observations_[tag].factor = factor;  // The latest adoption of a tag is the one.
    }
  }
  record.landmarks = GraphLandmarks().size();
  record.factors = record.summary.num_factors;
  record.newest_pose = current_pose_;
  record.newest_estimate = mapper_.Pose2Estimate(current_pose_).value();
  if (options_.marginals && current_pose_ > 0) {
    auto covariance = mapper_.Marginal(current_pose_);
    if (!covariance.ok()) return covariance.status();
    record.newest_covariance = Eigen::Matrix3d(covariance.value());
  }
  solves_.push_back(std::move(record));
  return Status::Ok();
}

Status OnlineSlam::Finish() {
  if (ran_ahead_) return CheckUsable("Finish");
  if (finished_) return Status::Ok();
  finished_ = true;
  if (Status s = FlushMotion(); !s.ok()) return s;
  if (Status s = SolveNow(); !s.ok()) return s;
  // Merges move estimates to fused guesses: solve again so the map ends at
  // an optimum (and merge what that solve makes testable).
  const auto changed = [this] {
    const SolveRecord& last = solves_.back();
    return last.merge.merged > 0 || last.reassociation.moved > 0 ||
           last.reassociation.new_landmarks > 0 || last.reassociation.switched_off > 0 ||
           last.reassociation.restored > 0 || last.reassociation.island_sightings_moved > 0 ||
           last.reassociation.splits > 0 || last.reassociation.dropped_adopted > 0 ||
           last.reassociation.adoptions_revoked > 0;
  };
  for (int round = 0; round < options_.final_merge_rounds && changed(); ++round) {
    if (Status s = SolveNow(); !s.ok()) return s;
  }
  return Status::Ok();
}

Status OnlineSlam::Run(const SensorLog& log, const Progress& progress) {
  if (Status s = CheckUsable("Run"); !s.ok()) return s;
  if (!options_.pipeline) return internal::RunRecords(this, log, progress);
  return RunPipelined(log, progress);
}

Status OnlineSlam::CheckUsable(const char* call) const {
  if (ran_ahead_) {
    return Status::InvalidArgument(std::string("OnlineSlam::") + call +
                                   " after a pipelined Run stopped early (its front end had "
                                   "run ahead of the graph): start a new OnlineSlam");
  }
  if (finished_)
    return Status::InvalidArgument(std::string("OnlineSlam::") + call + " after Finish");
  return Status::Ok();
}

// The front end on a thread of its own, the graph on this one. The front end
// touches only itself (it never reads the graph) and hands the graph a copy
// of what it decided; the graph takes the steps in log order, so the result
// is Process()'s. Whoever stops first closes the queue, which ends the other.
Status OnlineSlam::RunPipelined(const SensorLog& log, const Progress& progress) {
  // Enough records for the front end to run on through a full solve of a
  // long run (a second is ~25 000 Victoria Park records) while holding
  // little: a step is a status and a scan's decisions (the landmark lists
  // are shared).
  constexpr std::size_t kStepsAhead = std::size_t{1} << 15;
  internal::BoundedQueue<FrontEndStep> steps(kStepsAhead);
  std::exception_ptr front_end_error;  // What the front end threw, for this thread.
  std::thread front_end([this, &log, &steps, &front_end_error] {
    try {
      for (const LogRecord& record : log.records) {
        FrontEndStep step = RunFrontEnd(record);
        const bool failed = !step.status.ok();
        if (!steps.Push(std::move(step)) || failed) break;
      }
    } catch (...) {
      front_end_error = std::current_exception();
    }
    steps.Close();
  });
  // Closed and joined on every way out, exceptions included.
  struct Join {
    internal::BoundedQueue<FrontEndStep>& steps;
    std::thread& thread;
    ~Join() {
      steps.Close();
      thread.join();
    }
  };
  Status result;
  std::size_t taken = 0;
  {
    const Join join{steps, front_end};
    const std::size_t total = log.records.size();
    for (; taken < total && result.ok(); ++taken) {
      // A step per record up to and with the front end's first failure; none
      // only after it threw.
      std::optional<FrontEndStep> step = steps.Pop();
      if (!step) break;
      result = TakeStep(log.records[taken], *step);
      if (result.ok() && progress && !progress(taken + 1, total)) {
        result = Status::Cancelled("run stopped after record " + std::to_string(taken + 1));
      }
    }
  }
  // The front end may have failed past where the graph stopped: the
  // graph's status is what a run on one thread returns.
  if (taken < log.records.size()) ran_ahead_ = true;
  if (!result.ok()) return result;
  if (front_end_error) std::rethrow_exception(front_end_error);
  FULLSLAM_CHECK(taken == log.records.size()) << "front end stopped at record " << taken;
  return Finish();
}

std::vector<TimedPose> OnlineSlam::GraphTrajectory() const {
  std::vector<TimedPose> out;
  out.reserve(pose_times_.size());
  for (std::size_t k = 0; k < pose_times_.size(); ++k) {
    out.push_back(
        ToTimedPose(pose_times_[k], mapper_.graph().variable(static_cast<Key>(k)).AsPose2()));
  }
  return out;
}

std::vector<TimedPose> OnlineSlam::DeadReckoning() const {
  std::vector<TimedPose> out;
  out.reserve(pose_times_.size());
  for (std::size_t k = 0; k < pose_times_.size(); ++k) {
    out.push_back(ToTimedPose(pose_times_[k], dead_reckoning_[k]));
  }
  return out;
}

std::map<int, Eigen::Vector2d> OnlineSlam::GraphLandmarks() const {
  std::map<int, Eigen::Vector2d> out;
  const Graph& graph = mapper_.graph();
  for (const Factor& f : graph.factors()) {
    if (!f.enabled || f.type != FactorType::kRangeBearing2) continue;
    const Key key = f.keys[1];
    if (key < landmark_offset_) continue;
    out.emplace(static_cast<int>(key - landmark_offset_), graph.variable(key).AsPoint2());
  }
  return out;
}

std::optional<int> OnlineSlam::LandmarkOfSighting(
    FactorId factor, const std::map<FactorId, FactorId>& merge_copy) const {
  const auto& factors = mapper_.graph().factors();
  // Each step goes to a factor added later, so this ends.
  for (;;) {
    factor = reassociation_.Current(factor);
    if (factors[factor].enabled) break;
    auto copy = merge_copy.find(factor);
    if (copy == merge_copy.end()) return std::nullopt;  // Switched or taken off.
    factor = copy->second;
  }
  return static_cast<int>(mapper_.MergedInto(factors[factor].keys[1]) - landmark_offset_);
}

std::vector<OnlineSlam::Assignment> OnlineSlam::GraphAssignments() const {
  std::map<FactorId, FactorId> merge_copy;  // A merge's moved sighting → its copy.
  for (const auto& m : mapper_.merges()) {
    if (m.undone) continue;
    for (std::size_t i = 0; i < m.moved.size(); ++i) merge_copy[m.moved[i]] = m.copies[i];
  }
  std::vector<Assignment> out;
  out.reserve(observations_.size());
  for (const ObservationRecord& o : observations_) {
    Assignment a{o.scan, o.observation, o.true_id, std::nullopt};
    if (o.factor) a.landmark = LandmarkOfSighting(*o.factor, merge_copy);
    out.push_back(a);
  }
  return out;
}

Result<SensorLog> LogWithAssignedIds(const SensorLog& log,
                                     const std::vector<OnlineSlam::Assignment>& assignments) {
  SensorLog out = log;
  std::size_t next = 0;
  int scan = 0;
  for (LogRecord& record : out.records) {
    auto* s = std::get_if<ScanRecord>(&record);
    if (s == nullptr) continue;
    for (std::size_t i = 0; i < s->observations.size(); ++i, ++next) {
      if (next >= assignments.size() || assignments[next].scan != scan ||
          assignments[next].observation != static_cast<int>(i)) {
        return Status::InvalidArgument(
            "the assignments do not follow the log's observations: observation " +
            std::to_string(i) + " of scan " + std::to_string(scan) + " has none");
      }
      const std::optional<int>& landmark = assignments[next].landmark;
      s->observations[i].true_id = landmark ? *landmark : kFalseDetection;
    }
    ++scan;
  }
  if (next != assignments.size()) {
    return Status::InvalidArgument("the assignments name " + std::to_string(assignments.size()) +
                                   " observations; the log has " + std::to_string(next));
  }
  return out;
}

}  // namespace fullslam
