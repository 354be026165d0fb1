// Setting a variable from a neighbour through one factor, shared by the
// spanning-tree and chordal initialisations.
#ifndef FULLSLAM_SRC_BACKEND_PROPAGATE_H_
#define FULLSLAM_SRC_BACKEND_PROPAGATE_H_

#include "fullslam/graph/graph.h"

namespace fullslam::internal {

// Sets `target` from `source` through factor `f` when f determines it
// (between factors both ways; sensor factors from the pose to the point).
bool Propagate(const Factor& f, const Graph& graph, const Variable& source, Variable* target);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_PROPAGATE_H_
