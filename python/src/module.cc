// python/src/module.cc: the extension module fullslam._fullslam, which
// python/fullslam/__init__.py re-exports as `fullslam`.
#include <pybind11/pybind11.h>

#include "common.h"

PYBIND11_MODULE(_fullslam, m) {
  namespace fp = fullslam::python;
  m.doc() =
      "fullslam: graph SLAM (Ceres + CHOLMOD) — graphs, the Optimizer, the Mapper, custom "
      "factors, the simulator, the online estimators and the evaluation metrics.";
  fp::RegisterExceptions(m);
  fp::BindGeometry(m);
  fp::BindGraph(m);
  fp::BindCustomFactor(m);
  fp::BindIo(m);
  fp::BindOptimizer(m);
  fp::BindMapper(m);
  fp::BindSimulation(m);
  fp::BindEstimators(m);
  fp::BindEval(m);
}
