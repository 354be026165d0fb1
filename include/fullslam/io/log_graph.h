// fullslam/io/log_graph.h
//
// A sensor log as a pose–landmark graph with the log's true associations:
// one Pose2 per motion record (ODOM, or VEL integrated as a unicycle), an
// EDGE_SE2 between consecutive poses with the odometry's information, and
// for every observation of a known landmark an EDGE_SE2_XY from the pose at
// the scan's time: the observation in Cartesian robot-frame coordinates,
// (r cos φ, r sin φ), with the range–bearing covariance carried through that
// map's Jacobian. The initial guess chains odometry from START (or the
// origin); each landmark starts at its first sighting. The first pose is
// fixed. Poses have ids 0…N−1, landmarks `landmark_id_offset` + their id.
// Thread-safety: a stateless function; safe to call concurrently.
#ifndef FULLSLAM_IO_LOG_GRAPH_H_
#define FULLSLAM_IO_LOG_GRAPH_H_

#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

struct LogGraph {
  Graph graph;
  Key landmark_id_offset = 0;
  std::vector<Pose2> true_poses;  // Per pose, where the log has TRUTH at its time.
};

// Observations without a true landmark id (false or unknown) are left out;
// variances are floored at 1e-12 so that the information stays finite.
Result<LogGraph> GraphFromLog(const SensorLog& log);

}  // namespace fullslam

#endif  // FULLSLAM_IO_LOG_GRAPH_H_
