// fullslam/slam/online_slam.h
//
// OnlineSlam: the whole data flow of docs/design.md ("One observation, from a log line
// to an estimate") in one running system.
// For each log record the EKF front end predicts, associates and corrects
// (ekf_frontend.h); every decision also becomes a factor in a pose–landmark
// graph that a Mapper (mapper.h) solves every `solve_every` motion steps and
// at the end, warm-started. What it promises:
//  - one pose per scan (pose 0 at the log's START): the motion records
//    (ODOM or VEL) since the last pose are composed into one SE2 odometry
//    factor, with the EKF's own increments and covariances (VEL: the
//    unicycle increment, J diag(σ²v, σ²ω) Jᵀ) propagated through the
//    composition; motion after the last scan gets a pose of its own at the
//    end. Logs with a scan after every motion (the simulator's) get a pose
//    per motion record. Options::pose_per_motion gives that for any log;
//  - every observation the front end associated with a landmark becomes a
//    range–bearing factor on the pose current at the scan, with
//    R = diag(σ²r, σ²φ) of the scan; a landmark's factors enter the graph
//    when the front end confirms it (those of its tentative sightings are
//    kept until then) and are dropped with it if it is removed;
//  - the graph uses exactly the front end's associations, so the EKF and
//    graph estimates are comparable; the EKF runs on untouched by the graph;
//    except with Options::merge.enabled: after every solve the graph merges
//    landmarks that are one object (Mapper::MergeOptions, the GraphSLAM
//    correspondence test); a front-end landmark merged away keeps feeding
//    the landmark it went into, and GraphLandmarks() leaves it out. The
//    final solve is repeated (up to final_merge_rounds times) while its
//    pass merged something, so the map ends solved after its last merge;
//  - with Options::reassociation.enabled, after every solve (and merge
//    pass) the graph re-associates the sightings whose residual fails its
//    test (graph_association.h): moved to another landmark, to a new one
//    (ids from kGraphLandmarkIdBase up) or switched off. The front end keeps
//    its own decisions: the EKF is the baseline. With its split test on
//    (reassociation.split.enabled) every observation the front end's
//    decision left without a landmark (ambiguous, capped, …; not the
//    sightings of a tentative landmark the filter later removed) is kept
//    (SightingReassociation::AddDropped) for the test; one the graph later
//    adopts is scored where it ended;
//  - GraphAssignments() says where every observation of the log ended up in
//    the graph, to score it beside the front end's (association_score.h);
//  - a new pose starts at the graph's newest pose composed with the
//    filter's motion since that pose, the filter's corrections included
//    (Options::poses_from_filter; else at the odometry chained off it):
//    after a long gap without sightings the filter's first update pulls
//    the pose back onto the map, and the solve starts from there instead of
//    from the drift (with pose_per_motion the pose at a scan exists before
//    the scan's correction, which then enters the next pose's start).
// Pose ids are step numbers; landmark ids are landmark_id_offset() + the
// front end's stable landmark id.
// Thread-safety: none; one OnlineSlam, one thread at a time (Run may use a
// second thread for the front end, a solve Options::solver.num_threads). The const methods are safe
// concurrently while no thread calls Process, Finish or Run; different
// instances are independent.
#ifndef FULLSLAM_SLAM_ONLINE_SLAM_H_
#define FULLSLAM_SLAM_ONLINE_SLAM_H_

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "fullslam/backend/mapper.h"
#include "fullslam/common/status.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/frontend/ekf_frontend.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/slam/graph_association.h"
#include "fullslam/slam/motion_accumulator.h"

namespace fullslam {

class OnlineSlam {
 public:
  struct Options {
    EkfFrontEnd::Options frontend;
    // Minimiser, linear solver, tolerances for each periodic solve.
    Optimizer::Options solver;
    // Solve the graph every this many new poses (0: only at the end).
    int solve_every = 100;
    // Incremental solving (Mapper::IncrementalOptions): with `enabled`, a
    // Mapper::Update() before every new pose — a window solve, or a full
    // one when the Mapper's rule asks (a re-sighting that disagrees with
    // the estimate, a changed graph). A full one is a solve like the
    // periodic ones (solves(), merges, re-association, the newest pose's
    // marginal); solve_every > 0 still solves in full on its schedule too.
    Mapper::IncrementalOptions incremental;
    // A pose per motion record instead of per scan (Victoria Park has 10
    // motion records per scan: 69k poses instead of 7k).
    bool pose_per_motion = false;
    // New poses start where the filter's motion puts them (the header's
    // promise); false: at the odometry chained off the newest estimate.
    bool poses_from_filter = true;
    // Keep the Ceres problem between solves (see Mapper::Options).
    bool keep_problem = true;
    // After every solve, the marginal covariance of the newest pose (for
    // NEES against the truth); costs a covariance computation per solve.
    bool marginals = false;
    // Kernel on every range–bearing factor (none by default): bounds what a
    // wrong association of the front end can pull on the graph.
    RobustLoss landmark_robust;
    // Landmark merging after every solve (off by default); observations'
    // descriptors (e.g. tree diameters) feed its descriptor test.
    Mapper::MergeOptions merge;
    // Sighting re-association after every solve (off by default).
    SightingReassociation::Options reassociation;
    // The merge and re-association passes run after every this many-th
    // periodic solve (and after the final ones): each costs a factorisation
    // for its marginals.
    int association_every = 1;
    // Most extra solve rounds at Finish() while a pass merges or moves.
    int final_merge_rounds = 5;
    // Run() runs the front end on a second thread, a bounded number of
    // records ahead of the graph (the front end never reads the graph), so
    // the filter and the solves overlap on two cores; the results are those
    // of Process() record by record, bit for bit. False: one thread.
    bool pipeline = true;

    Status Validate() const;
  };

  // One periodic (or the final) solve.
  struct SolveRecord {
    int step = 0;  // Motion steps processed.
    double log_time_s = 0.0;
    std::size_t poses = 0, landmarks = 0, factors = 0;
    Optimizer::Summary summary;
    Key newest_pose = 0;
    Pose2 newest_estimate;
    std::optional<Eigen::Matrix3d> newest_covariance;  // With Options::marginals.
    // The merge pass after this solve (all zero without Options::merge).
    Mapper::MergeSummary merge;
    // The re-association pass after it (all zero without it).
    SightingReassociation::Summary reassociation;
  };

  // Where one observation of the log went: the landmark holding it (a
  // front-end id, or kGraphLandmarkIdBase + n for one the graph created),
  // or none (dropped by the front end, switched off by the graph).
  struct Assignment {
    int scan = 0, observation = 0;
    int true_id = kUnknownId;
    std::optional<int> landmark;
  };
  // Landmarks the graph creates get ids from here up.
  static constexpr int kGraphLandmarkIdBase = 1000000000;

  OnlineSlam(const SensorLog& log, Options options);

  // Processes one record, in log order; solves when one is due.
  Status Process(const LogRecord& record);
  // The final solve (call once, after the last record).
  Status Finish();
  // Called after each record the graph has taken (done of total); false
  // stops the run. With Options::pipeline it runs while the front end works
  // ahead on its own thread: it may read the graph's side (mapper(),
  // solves(), …), not frontend().
  using Progress = std::function<bool(std::size_t done, std::size_t total)>;
  // Every record, then Finish() (on two threads with Options::pipeline).
  // A progress that returns false ends it with Status::Cancelled, unfinished.
  // A pipelined run that stops early (cancelled, a solve or the front end
  // failed) leaves its front end ahead of the graph: the accessors still
  // read what was done, but Process, Finish and Run then refuse.
  Status Run(const SensorLog& log, const Progress& progress = {});

  const EkfFrontEnd& frontend() const { return frontend_; }
  const Mapper& mapper() const { return mapper_; }
  Mapper& mutable_mapper() { return mapper_; }
  const std::vector<SolveRecord>& solves() const { return solves_; }
  // Options::incremental: the window updates between the full solves.
  struct WindowUpdates {
    std::size_t count = 0;
    double time_s = 0.0;
  };
  const WindowUpdates& window_updates() const { return window_updates_; }
  Key landmark_id_offset() const { return landmark_offset_; }

  // The graph's trajectory (time of each pose's motion record) and the
  // odometry-only one, and the graph's landmarks by front-end id.
  std::vector<TimedPose> GraphTrajectory() const;
  std::vector<TimedPose> DeadReckoning() const;
  // The landmarks holding an enabled sighting (those merged away, or whose
  // sightings all moved, are left out), by id (front-end or graph-made).
  std::map<int, Eigen::Vector2d> GraphLandmarks() const;
  // Every observation of every scan, in log order, with the graph's final
  // landmark for it (the front end's: FrontEndAssignments, association_score.h).
  std::vector<Assignment> GraphAssignments() const;
  const SightingReassociation& reassociation() const { return reassociation_; }

 private:
  struct PendingFactor {
    std::size_t observation;  // Into observations_.
    Key pose;
    double range, bearing;
    Eigen::Matrix2d information;
    std::optional<double> descriptor;
  };

  // What the graph takes from the front end after one record: a copy, so
  // the front end may run ahead on another thread.
  struct FrontEndStep {
    Status status;
    int scan_index = -1;  // For a scan: its index among the front end's.
    // Per observation: (the landmark it went to or -1, its true id).
    std::vector<std::pair<int, int>> decisions;
    std::vector<int> removed_ids;
    // Every landmark of the front end after the record: (id, confirmed);
    // one list shared by the steps after which it did not change.
    std::shared_ptr<const std::vector<std::pair<int, bool>>> landmarks;
    Pose2 filter_pose;  // The filter's pose after the record.
  };
  FrontEndStep RunFrontEnd(const LogRecord& record);
  // The graph's part of Process.
  Status TakeStep(const LogRecord& record, const FrontEndStep& step);
  Status RunPipelined(const SensorLog& log, const Progress& progress);
  // Why `call` may not run now (after Finish, or a pipelined run that
  // stopped early); OK otherwise.
  Status CheckUsable(const char* call) const;

  // Adds the composed motion since the last pose as a new pose, if any.
  Status FlushMotion();
  Status AddScanFactors(const ScanRecord& scan, const FrontEndStep& step);
  Status SolveNow();
  Status AfterFullSolve(Optimizer::Summary summary);
  // The landmark a factor carries now, following re-association moves and
  // merges; none when switched off.
  std::optional<int> LandmarkOfSighting(FactorId factor,
                                        const std::map<FactorId, FactorId>& merge_copy) const;

  Options options_;
  EkfFrontEnd frontend_;
  Mapper mapper_;
  Key landmark_offset_ = 10;
  Key current_pose_ = 0;
  int steps_since_solve_ = 0;
  // Motion since the newest pose, composed (src/slam/motion_accumulator.h).
  MotionAccumulator motion_;
  std::vector<double> pose_times_;
  std::vector<Pose2> dead_reckoning_;  // Per pose.
  Pose2 dead_reckoning_motion_;        // After every motion record.
  // The filter's pose after the newest record, and when the newest graph
  // pose was added (Options::poses_from_filter).
  Pose2 filter_pose_;
  Pose2 filter_at_newest_pose_;
  // Landmarks in the graph, and factors of landmarks not yet confirmed.
  std::map<int, bool> in_graph_;
  std::map<int, std::vector<PendingFactor>> pending_;
  std::vector<SolveRecord> solves_;
  WindowUpdates window_updates_;
  SightingReassociation reassociation_;
  int graph_landmarks_made_ = 0;
  // Every observation: where it was, its true id, its first graph factor.
  struct ObservationRecord {
    int scan, observation, true_id;
    std::optional<FactorId> factor;
  };
  std::vector<ObservationRecord> observations_;
  bool finished_ = false;
  bool ran_ahead_ = false;  // A pipelined Run stopped before the graph took every record.
  // The front end's side: the landmark list of its last scan step.
  std::shared_ptr<const std::vector<std::pair<int, bool>>> last_landmarks_;
};

// `log` with the decisions of a run on it as its ids: each observation's
// true id replaced by the landmark `assignments` (that run's
// GraphAssignments) put it on, and one without a landmark marked a false
// detection (kFalseDetection), so that a known-association run on the
// result repeats those decisions. Noise calibration checks its noise on
// them (the filter's NIS with the associations fixed). An error when the
// assignments are not one per observation of the log, in log order.
Result<SensorLog> LogWithAssignedIds(const SensorLog& log,
                                     const std::vector<OnlineSlam::Assignment>& assignments);

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_ONLINE_SLAM_H_
