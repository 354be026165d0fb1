// fullslam/io/graph_io.h
//
// Reading and writing factor graphs in g2o's text format and in the
// dialects the public datasets use. Every reader error names the file, the
// line, the token and what was expected; a failed read returns no graph.
//
// Read (tag: meaning):
//   VERTEX_SE2 id x y θ · VERTEX_XY id x y · VERTEX_SE3:QUAT id x y z qx qy qz qw
//   VERTEX_TRACKXYZ id x y z · FIX id… · PARAMS_SE3OFFSET id x y z qx qy qz qw
//   EDGE_SE2 i j dx dy dθ Ω(6, upper triangle row-major)
//   EDGE_SE2_XY i l x y Ω(3) · EDGE_SE3:QUAT i j x y z qx qy qz qw Ω(21)
//   EDGE_SE3_TRACKXYZ i l offset x y z Ω(6)
//   TORO:  VERTEX2 id x y θ · EDGE2 i j dx dy dθ Ixx Ixy Iyy Iθθ Ixθ Iyθ
//          (TORO's order; files whose first EDGE2 is only positive definite in
//          g2o's order — w20000, iSAM ground truth — are read in g2o's order,
//          and the document says so) · EQUIV i j (a zero-motion between factor
//          of information 1e6·I, the near-hard constraint TORO means)
//   TORO-3D: VERTEX3 id x y z roll pitch yaw · EDGE3 i j x y z roll pitch yaw
//          Ω(21) over (x, y, z, roll, pitch, yaw), converted to the quaternion
//          vector error (rotation block ×4, cross block ×2: δq ≈ δθ/2)
//   iSAM:  ODOMETRY i j dx dy dθ Σ(6) · LANDMARK i l x y Σ(3): covariances (as
//          GTSAM reads them), inverted to information
//   GTSAM: BR i l bearing range σ_bearing σ_range
//   CPL-SLAM: LANDMARK2 i l x y Ω(3); landmark ids live in their own name
//          space: when they collide with pose ids they are shifted by a power
//          of ten above every pose id (docs/formats.md) and the document says so
//   fullslam: EDGE_RANGE_BEARING_SE2_XY i l range bearing Ω(3),
//          EDGE_PRIOR_SE2 id x y θ Ω(6), EDGE_PRIOR_XY id x y Ω(3),
//          EDGE_PRIOR_SE3:QUAT id x y z qx qy qz qw Ω(21), EDGE_PRIOR_XYZ id x y z Ω(6)
// Factor roles (graph.h): these formats do not say what an edge is, so the
// reader applies one rule — a pose–pose edge (EDGE_SE2, EDGE_SE3:QUAT,
// EDGE2, EDGE3, EQUIV, ODOMETRY) between ids that differ by one is odometry,
// every other pose–pose edge a loop closure; pose–landmark edges are
// landmark sightings, EDGE_PRIOR_* priors, EDGE_XY_XY "other". A pipeline
// that knows better sets Factor::role itself (or adds through Mapper).
// Lines starting with '#' and blank lines are kept; CR line endings and
// trailing whitespace are accepted. Variables that only edges mention are
// created without an estimate (an initialiser gives them one).
//
// Written: standard g2o tags only (plus the fullslam tags above for factors
// g2o has none for), in the order of the source document; ids and every
// line the tool does not change are kept; numbers are printed in their
// shortest round-trip form, so read → write → read gives the same doubles.
//
// Thread-safety: stateless functions; safe to call concurrently on different
// streams, and on different paths for WriteG2oFile (its temporary file is
// per process: atomic_file.h).
#ifndef FULLSLAM_IO_GRAPH_IO_H_
#define FULLSLAM_IO_GRAPH_IO_H_

#include <cstddef>
#include <iosfwd>
#include <map>
#include <string>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

struct GraphReadOptions {
  // Unknown tags are an error; with this set they are skipped and counted.
  bool skip_unknown = false;
  // An edge from a vertex to itself is an error (it constrains nothing: its
  // error is a constant); with this set such edges are skipped and counted
  // (RRR's NewCollege graph has nine).
  bool skip_self_edges = false;
};

// A graph plus the layout of the file it came from, so that writing it back
// keeps the order, the comments and the FIX/PARAMS lines.
struct GraphDocument {
  enum class LineKind { kVariable, kFactor, kFix, kParams, kVerbatim };
  struct Line {
    LineKind kind;
    std::size_t index;  // Into graph variables / factors / fix_lines / verbatim.
  };

  Graph graph;
  std::vector<Line> lines;
  std::vector<std::vector<Key>> fix_lines;
  std::vector<std::string> verbatim;
  // What the reader decided that the user should know (one sentence each).
  std::vector<std::string> notes;
  std::size_t skipped_unknown = 0;
  std::size_t skipped_self_edges = 0;
  std::map<std::string, std::size_t> tag_counts;
  // Non-zero when LANDMARK2 landmark ids were shifted by this amount.
  Key landmark_id_shift = 0;
  // Number of variables that no vertex line gave an estimate.
  std::size_t variables_without_estimate = 0;
};

// `expected_lines` is a capacity hint (0: none).
Result<GraphDocument> ReadGraph(std::istream& in,
                                const std::string& name,
                                const GraphReadOptions& options = {},
                                std::size_t expected_lines = 0);
Result<GraphDocument> ReadGraphFile(const std::string& path, const GraphReadOptions& options = {});

// A document for a graph built in code: vertices in id order, then factors.
GraphDocument DocumentFromGraph(Graph graph);

Status WriteG2o(const GraphDocument& document, std::ostream& out);
// Writes atomically: a temporary file beside `path`, renamed on success.
Status WriteG2oFile(const GraphDocument& document, const std::string& path);

// Shortest decimal text that reads back as exactly `value`.
std::string FormatDouble(double value);

}  // namespace fullslam

#endif  // FULLSLAM_IO_GRAPH_IO_H_
