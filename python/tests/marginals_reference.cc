// The C++ side of test_marginals.py: reads a graph, initialises and solves
// it as `fullslam optimize` does (auto initialisation, default options), and
// prints the marginal covariance of each key given — by Optimizer::Marginals,
// by Mapper::FromGraph + Mapper::Marginal — and their joint marginal, every
// number in shortest round-trip form, so the Python bindings can be
// compared with it exactly.
//   fullslam_python_marginals_reference GRAPH KEY...
// Output lines: "optimizer KEY ROWS COLS v..." , "mapper KEY ...", "joint ...".
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "fullslam/backend/initialization.h"
#include "fullslam/backend/mapper.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/io/graph_io.h"

namespace {

using fullslam::FormatDouble;

void Print(const std::string& label, const std::string& key, const Eigen::MatrixXd& m) {
  std::printf("%s %s %ld %ld",
              label.c_str(),
              key.c_str(),
              static_cast<long>(m.rows()),
              static_cast<long>(m.cols()));
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) std::printf(" %s", FormatDouble(m(r, c)).c_str());
  }
  std::printf("\n");
}

int Fail(const fullslam::Status& s) {
  std::fprintf(stderr, "marginals_reference: %s\n", s.ToString().c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s GRAPH KEY...\n", argv[0]);
    return 2;
  }
  auto document = fullslam::ReadGraphFile(argv[1]);
  if (!document.ok()) return Fail(document.status());
  fullslam::Graph graph = document->graph;
  std::vector<fullslam::Key> keys;
  for (int i = 2; i < argc; ++i) keys.push_back(std::strtoll(argv[i], nullptr, 10));

  const fullslam::Optimizer optimizer;
  auto init =
      fullslam::Initialize(&graph, fullslam::InitMethod::kAuto, fullslam::ChooseGauge(graph, {}));
  if (!init.ok()) return Fail(init.status());
  const fullslam::Optimizer::Summary summary = optimizer.Optimize(&graph);
  if (!summary.ok()) return Fail(fullslam::Status::SolverFailure(summary.message));
  std::printf("final_chi2 %s\n", FormatDouble(summary.final_chi2).c_str());

  auto marginals = optimizer.Marginals(graph, keys);
  if (!marginals.ok()) return Fail(marginals.status());
  auto mapper = fullslam::Mapper::FromGraph(graph, fullslam::Mapper::Options());
  if (!mapper.ok()) return Fail(mapper.status());
  for (std::size_t i = 0; i < keys.size(); ++i) {
    Print("optimizer", std::to_string(keys[i]), (*marginals)[i]);
    auto m = mapper->Marginal(keys[i]);
    if (!m.ok()) return Fail(m.status());
    Print("mapper", std::to_string(keys[i]), *m);
  }
  auto joint = optimizer.JointMarginal(graph, keys);
  if (!joint.ok()) return Fail(joint.status());
  Print("joint", "all", *joint);
  return 0;
}
