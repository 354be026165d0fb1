// fullslam/backend/initialization.h
//
// Initial guesses for a graph before it is solved.
//  - kFile: the values the file gave (fails if some variable has none).
//  - kSpanningTree: breadth-first over the between factors from each gauge
//    variable (in factor order, as g2o's -guess), composing measurements
//    (x_j = x_i ⊕ z forwards, x_i = x_j ⊕ z⁻¹ backwards); each landmark from
//    its first observation by a reached pose (inverse sensor model); a
//    variable with a prior and no estimate starts at the prior.
//  - kAuto: the one of the two with the lower χ² (spanning tree when the file
//    lacks values).
#ifndef FULLSLAM_BACKEND_INITIALIZATION_H_
#define FULLSLAM_BACKEND_INITIALIZATION_H_

#include <string>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

enum class InitMethod { kAuto, kFile, kSpanningTree };
const char* ToString(InitMethod method);
Result<InitMethod> InitMethodFromString(const std::string& name);

struct InitReport {
  InitMethod chosen = InitMethod::kFile;
  double file_chi2 = -1.0;           // −1 when the file lacked values.
  double spanning_tree_chi2 = -1.0;  // −1 when not computed.
  std::size_t unreached = 0;         // Variables the tree did not reach.
  std::string BriefReport() const;
};

// Sets every variable's estimate by `method`; `gauge` roots the tree
// (ChooseGauge in optimizer.h).
Result<InitReport> Initialize(Graph* graph, InitMethod method, const std::vector<Key>& gauge);

// The spanning-tree guess alone, overwriting estimates of all non-root
// variables it reaches. Returns the number of variables it could not reach.
std::size_t InitializeSpanningTree(Graph* graph, const std::vector<Key>& roots);

}  // namespace fullslam

#endif  // FULLSLAM_BACKEND_INITIALIZATION_H_
