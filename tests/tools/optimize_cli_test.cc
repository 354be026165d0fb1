// End-to-end tests of `fullslam optimize`: exit codes, messages, outputs.
#include <sys/stat.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>
#include <variant>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "fullslam/backend/initialization.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/io/sensor_log.h"
#include "testing/cli_commands.h"
#include "testing/datasets.h"

namespace {

using ::testing::HasSubstr;
using ::testing::Not;

struct RunResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together.
};

// Runs the CLI; `redirect` says which streams come back ("2>&1": both,
// "2>/dev/null": stdout only, "2>&1 >/dev/null": stderr only).
RunResult RunCli(const std::string& args, const std::string& redirect = "2>&1") {
  const std::string command = std::string(FULLSLAM_CLI) + " " + args + " " + redirect;
  RunResult result;
  FILE* pipe = ::popen(command.c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  while (std::fgets(buffer, sizeof(buffer), pipe) != nullptr) result.output += buffer;
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

std::string Fixture(const std::string& name) {
  return std::string(FULLSLAM_TEST_DATA_DIR) + "/" + name;
}

bool Exists(const std::string& path) {
  struct stat info {};
  return ::stat(path.c_str(), &info) == 0;
}

std::string TempPath(const std::string& name) { return ::testing::TempDir() + "/cli_" + name; }

TEST(OptimizeCli, WritesOutputAndJsonSummary) {
  const std::string out = TempPath("loop.g2o"), json = TempPath("loop.json");
  std::remove(out.c_str());
  std::remove(json.c_str());
  const RunResult r =
      RunCli("optimize " + Fixture("loop2d.g2o") + " -o " + out + " --json " + json);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("iteration"));
  EXPECT_THAT(r.output, HasSubstr("converged: chi2"));
  ASSERT_TRUE(Exists(out));
  std::ifstream in(json);
  const nlohmann::json j = nlohmann::json::parse(in);
  for (const char* key : {"initial_chi2",
                          "final_chi2",
                          "iterations",
                          "time_s",
                          "termination",
                          "num_poses",
                          "num_landmarks",
                          "num_edges"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["num_poses"], 4);
  EXPECT_EQ(j["num_landmarks"], 1);
  EXPECT_EQ(j["num_edges"], 8);
  EXPECT_LT(j["final_chi2"].get<double>(), 1e-10);
  EXPECT_EQ(j["termination"], "converged");
}

struct BadCase {
  std::string fixture;
  std::string expected;  // Substring of the message, with file:line.
};

class OptimizeCliBadInput : public ::testing::TestWithParam<BadCase> {};

TEST_P(OptimizeCliBadInput, FailsClearlyAndWritesNothing) {
  const BadCase& c = GetParam();
  const std::string out = TempPath(c.fixture + ".out");
  std::remove(out.c_str());
  const RunResult r = RunCli("optimize " + Fixture(c.fixture) + " -o " + out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("error: "));
  EXPECT_THAT(r.output, HasSubstr(c.expected));
  EXPECT_FALSE(Exists(out)) << "no output may be written on error";
  EXPECT_FALSE(Exists(out + ".tmp")) << "no temporary file may be left";
}

INSTANTIATE_TEST_SUITE_P(
    Table,
    OptimizeCliBadInput,
    ::testing::Values(
        BadCase{"empty.g2o", "empty.g2o: file is empty"},
        BadCase{"truncated.g2o", "truncated.g2o:3: EDGE_SE2 needs 11 values"},
        BadCase{"non_numeric.g2o", "non_numeric.g2o:3: token 5 'zero'"},
        BadCase{"nan.g2o", "nan.g2o:2: token 3 'nan'"},
        BadCase{"missing_vertex.g2o", "missing_vertex.g2o:4: edge refers to vertex 7"},
        BadCase{"duplicate_vertex.g2o", "duplicate_vertex.g2o:3: duplicate vertex id 1"},
        BadCase{"not_positive_definite.g2o", "not_positive_definite.g2o:3: information matrix"},
        BadCase{"unknown_tag.g2o", "unknown_tag.g2o:3: unknown tag 'EDGE_SE2X'"},
        BadCase{"self_edge.g2o", "self_edge.g2o:8: an edge from vertex 1 to itself"}),
    [](const ::testing::TestParamInfo<BadCase>& info) {
      return info.param.fixture.substr(0, info.param.fixture.find('.'));
    });

TEST(OptimizeCli, SkipUnknownSkipsAndSays) {
  const std::string out = TempPath("skip.g2o");
  const RunResult r =
      RunCli("optimize " + Fixture("unknown_tag.g2o") + " -o " + out + " --skip-unknown");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("skipped 1 lines with unknown tags"));
}

TEST(OptimizeCli, SkipSelfEdgesSkipsAndSays) {
  const std::string out = TempPath("self_edge.out.g2o");
  const RunResult r =
      RunCli("optimize " + Fixture("self_edge.g2o") + " -o " + out + " --skip-self-edges");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("skipped 1 edges from a vertex to itself"));
  EXPECT_TRUE(Exists(out));
}

TEST(OptimizeCli, UnwritableOutputFailsBeforeAnyWork) {
  const RunResult r = RunCli("optimize " + Fixture("loop2d.g2o") + " -o /nonexistent-dir/out.g2o");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("cannot write '/nonexistent-dir/out.g2o'"));
  EXPECT_THAT(r.output, ::testing::Not(HasSubstr("iteration")));
}

TEST(OptimizeCli, RefusesToOverwriteTheInput) {
  const RunResult r = RunCli("optimize " + Fixture("loop2d.g2o") + " -o " + Fixture("loop2d.g2o"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("is the same file as the input"));
}

TEST(OptimizeCli, BadFlagValuesAreErrors) {
  EXPECT_NE(RunCli("optimize " + Fixture("loop2d.g2o") + " -o x.g2o --solver newton").exit_code, 0);
  EXPECT_NE(RunCli("optimize " + Fixture("loop2d.g2o") + " -o x.g2o --init magic").exit_code, 0);
  const RunResult r =
      RunCli("optimize " + Fixture("loop2d.g2o") + " -o " + TempPath("f.g2o") + " --fix 77");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("--fix 77: no such vertex"));
  EXPECT_FALSE(Exists(TempPath("f.g2o")));
}

TEST(EvalCli, AlignsIn3dWhereTheTrajectoryLeavesThePlane) {
  // The estimate is the truth rolled by 0.3 rad and moved: an SE(3)
  // alignment undoes it exactly, an SE(2) one cannot.
  const std::string truth = TempPath("eval3d_truth.tum");
  const std::string estimate = TempPath("eval3d_estimate.tum");
  std::ofstream t(truth), e(estimate);
  const double c = std::cos(0.3), s = std::sin(0.3);
  for (int i = 0; i < 20; ++i) {
    const double x = i, y = std::sin(0.5 * i), z = 0.1 * i;
    t << i << ' ' << x << ' ' << y << ' ' << z << " 0 0 0 1\n";
    e << i << ' ' << x + 1 << ' ' << c * y - s * z << ' ' << s * y + c * z + 2 << " 0 0 0 1\n";
  }
  t.close();
  e.close();
  auto ate = [&](const std::string& flags) {
    const std::string json = TempPath("eval3d.json");
    const RunResult r = RunCli("eval " + estimate + " " + truth + " --json " + json + flags);
    EXPECT_EQ(r.exit_code, 0) << r.output;
    std::ifstream in(json);
    const nlohmann::json j = nlohmann::json::parse(in);
    return std::make_pair(j["align"].get<std::string>(), j["ate_rmse"].get<double>());
  };
  const auto [mode, error] = ate("");
  EXPECT_EQ(mode, "se3");
  EXPECT_LT(error, 1e-5);  // The files' 6-digit precision.
  const auto [mode2d, error2d] = ate(" --align se2");
  EXPECT_EQ(mode2d, "se2");
  EXPECT_GT(error2d, 0.1);
  RunResult r;
  r = RunCli("eval " + Fixture("loop2d.g2o") + " " + Fixture("loop2d.g2o"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("alignment se2"));
}

TEST(OptimizeCli, MissingInputIsAnError) {
  const RunResult r = RunCli("optimize /nonexistent/in.g2o -o " + TempPath("m.g2o"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("cannot open '/nonexistent/in.g2o'"));
  EXPECT_FALSE(Exists(TempPath("m.g2o")));
}

}  // namespace

namespace {

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = TempPath(name);
  std::ofstream(path) << text;
  return path;
}

TEST(OptimizeCliHostile, NonFiniteCostFailsAndWritesNothing) {
  // Information so large that chi2 overflows to infinity.
  const std::string in = WriteFile("overflow.g2o",
                                   "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1e200 0 0\n"
                                   "EDGE_SE2 0 1 1 0 0 1e300 0 0 1e300 0 1e300\n");
  const std::string out = TempPath("overflow.out.g2o");
  std::remove(out.c_str());
  const RunResult r = RunCli("optimize " + in + " -o " + out + " --init file");
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("no output written"));
  EXPECT_FALSE(Exists(out));
}

TEST(OptimizeCliHostile, HugeCoordinatesOptimise) {
  // The loop of loop2d.g2o moved 1e9 m away: still solved to chi2 ~ 0.
  const std::string in = WriteFile(
      "huge.g2o",
      "VERTEX_SE2 0 1e9 1e9 0\nVERTEX_SE2 1 1000000001.1 1e9 1.5\n"
      "VERTEX_SE2 2 1000000001 1000000001.2 3.0\nVERTEX_SE2 3 999999999.9 1000000000.9 -1.6\n"
      "EDGE_SE2 0 1 1 0 1.5707963267948966 100 0 0 100 0 400\n"
      "EDGE_SE2 1 2 1 0 1.5707963267948966 100 0 0 100 0 400\n"
      "EDGE_SE2 2 3 1 0 1.5707963267948966 100 0 0 100 0 400\n"
      "EDGE_SE2 3 0 1 0 1.5707963267948966 100 0 0 100 0 400\n");
  const std::string out = TempPath("huge.out.g2o"), json = TempPath("huge.json");
  const RunResult r = RunCli("optimize " + in + " -o " + out + " --json " + json + " --init file");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream j(json);
  const nlohmann::json summary = nlohmann::json::parse(j);
  // Positions near 1e9 carry ~1e-7 m of rounding: chi2 stays far below 1.
  EXPECT_LT(summary["final_chi2"].get<double>(), 1e-3);
}

TEST(OptimizeCliHostile, DisconnectedPartsEachGetAGauge) {
  const std::string in =
      WriteFile("two_parts.g2o",
                "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n"
                "EDGE_SE2 10 11 1 0 0 1 0 0 1 0 1\n");
  const RunResult r = RunCli("optimize " + in + " -o " + TempPath("two_parts.out.g2o"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("2 disconnected parts; each has its own gauge"));
}

TEST(OptimizeCliHostile, LandmarkSeenOnceIsDeterminedByItsObservation) {
  const std::string in =
      WriteFile("seen_once.g2o",
                "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_XY 5 2 3\n"
                "EDGE_SE2 0 1 1 0 0 100 0 0 100 0 100\nEDGE_SE2_XY 1 5 1 1 10 0 10\n");
  const std::string out = TempPath("seen_once.out.g2o");
  const RunResult r = RunCli("optimize " + in + " -o " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream o(out);
  std::stringstream text;
  text << o.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("VERTEX_XY 5 2 1"));
}

TEST(OptimizeCliHostile, ZeroInformationIsAnError) {
  const std::string in = WriteFile("zero_info.g2o", "EDGE_SE2 0 1 1 0 0 0 0 0 0 0 0\n");
  const RunResult r = RunCli("optimize " + in + " -o " + TempPath("zero_info.out.g2o"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("zero_info.g2o:1: information matrix"));
}

TEST(OptimizeCliHostile, InterruptLeavesCompleteOutputOrNone) {
  // A long chain with loop closures; SIGINT shortly after the start. Either
  // the run finished first (complete output, exit 0) or it stopped (no
  // output, no temporary file, exit non-zero) — never a partial file.
  std::string text;
  const int n = 60000;
  for (int i = 0; i + 1 < n; ++i) {
    text += "EDGE_SE2 " + std::to_string(i) + " " + std::to_string(i + 1) +
            " 1 0 0.01 100 0 0 100 0 1000\n";
    if (i > 100 && i % 50 == 0) {
      text += "EDGE_SE2 " + std::to_string(i) + " " + std::to_string(i - 100) +
              " -99 3 0.2 1 0 0 1 0 10\n";
    }
  }
  const std::string in = WriteFile("long.g2o", text);
  const std::string out = TempPath("long.out.g2o");
  std::remove(out.c_str());
  // SIGINT once the solve has started (its first iteration line): a fixed
  // delay could land before the handler is installed, where a background
  // job ignores SIGINT, and the run would go on to its 1000 iterations.
  const std::string log = TempPath("long.log");
  const std::string command = "( " + std::string(FULLSLAM_CLI) + " optimize " + in + " -o " + out +
                              " --max-iterations 1000 2> " + log +
                              " & pid=$!; for i in $(seq 1200); do grep -q '^iteration' " + log +
                              " && break; sleep 0.05; done; kill -INT $pid; wait $pid; "
                              "echo exit=$?; cat " +
                              log + " ) 2>&1";
  FILE* pipe = ::popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string output;
  char buffer[4096];
  while (std::fgets(buffer, sizeof(buffer), pipe) != nullptr) output += buffer;
  ::pclose(pipe);
  const bool finished = output.find("exit=0") != std::string::npos;
  if (finished) {
    std::ifstream o(out);
    std::size_t vertices = 0;
    std::string line;
    while (std::getline(o, line)) vertices += line.rfind("VERTEX_SE2", 0) == 0;
    EXPECT_EQ(vertices, static_cast<std::size_t>(n)) << "complete output\n" << output;
  } else {
    EXPECT_THAT(output, HasSubstr("interrupted; no output written")) << output;
    EXPECT_THAT(output, HasSubstr("exit=130")) << output;  // 128 + SIGINT.
    EXPECT_FALSE(Exists(out)) << output;
  }
  // No temporary file is ever left behind.
  const std::string leftovers =
      "ls " + ::testing::TempDir() + "/cli_long.out.g2o.tmp.* 2>/dev/null | wc -l";
  FILE* ls = ::popen(leftovers.c_str(), "r");
  ASSERT_NE(ls, nullptr);
  int count = -1;
  EXPECT_EQ(std::fscanf(ls, "%d", &count), 1);
  ::pclose(ls);
  EXPECT_EQ(count, 0);
}

}  // namespace

namespace {

TEST(EkfCli, WritesOutputsThatEvalAndPlotRead) {
  const std::string dir = TempPath("ekf_out");
  const std::string log = std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_uniform.log";
  RunResult r = RunCli("ekf " + log + " -o " + dir + " --association jcbb");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream s(dir + "/summary.json");
  const nlohmann::json j = nlohmann::json::parse(s);
  for (const char* key :
       {"ate_rmse", "landmarks", "nees_pose_mean", "nis_mean", "precision", "recall", "time_s"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_LT(j["ate_rmse"].get<double>(), 0.5);
  EXPECT_GT(j["precision"].get<double>(), 0.99);
  r = RunCli("eval " + dir + "/trajectory.tum " + dir + "/truth.tum --json " + dir + "/eval.json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream e(dir + "/eval.json");
  const nlohmann::json ev = nlohmann::json::parse(e);
  EXPECT_NEAR(ev["ate_rmse"].get<double>(), j["ate_rmse"].get<double>(), 1e-9);
  r = RunCli("plot " + dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Exists(dir + "/trajectory.svg"));
  EXPECT_TRUE(Exists(dir + "/nees.svg"));
}

TEST(EkfCli, BadLogIsAClearError) {
  const std::string bad = WriteFile("bad.log", "FULLSLAM_LOG 1\nTRUTH 2 0 0 0\nTRUTH 1 0 0 0\n");
  const RunResult r = RunCli("ekf " + bad + " -o " + TempPath("ekf_bad"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("bad.log:3: time goes backwards"));
}

}  // namespace

namespace {

nlohmann::json ReadJsonFile(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

TEST(RunCli, WritesBothEstimatesTheGraphAndASummary) {
  const std::string dir = TempPath("run_out");
  const std::string log = std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_uniform.log";
  RunResult r = RunCli("run " + log + " -o " + dir + " --association jcbb --solve-every 100");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("ATE vs truth"));
  EXPECT_THAT(r.output, HasSubstr("100%"));  // Progress lines (not a terminal).
  const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
  for (const char* key : {"solves", "time_s", "realtime_factor", "log_duration_s"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  const double graph_ate = j["graph"]["ate_rmse"].get<double>();
  const double ekf_ate = j["ekf"]["ate_rmse"].get<double>();
  EXPECT_LE(graph_ate, ekf_ate);
  EXPECT_LT(ekf_ate, j["odometry"]["ate_rmse"].get<double>());
  EXPECT_EQ(j["graph"]["landmarks"].get<int>(), j["ekf"]["landmarks"].get<int>());
  EXPECT_EQ(j["solves"].get<int>(), 5);  // Every 100 of 500 steps, the last one at the end.
  EXPECT_TRUE(j["solve_time_s"].contains("total"));
  EXPECT_TRUE(j["solve_time_s"].contains("last"));
  // The graph file is a g2o file the optimiser reads; the trajectory evaluates.
  r = RunCli("optimize " + dir + "/graph.g2o -o " + dir + "/reopt.g2o --quiet");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = RunCli("eval " + dir + "/graph_trajectory.tum " + dir + "/truth.tum --json " + dir +
             "/eval.json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NEAR(ReadJsonFile(dir + "/eval.json")["ate_rmse"].get<double>(), graph_ate, 1e-9);
  r = RunCli("plot " + dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* svg : {"trajectory.svg", "nees.svg", "solve_time.svg", "report.html"}) {
    EXPECT_TRUE(Exists(dir + "/" + svg)) << svg;
  }
  std::ifstream t(dir + "/trajectory.svg");
  std::stringstream text;
  text << t.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("graph (full SLAM)"));
  EXPECT_THAT(text.str(), HasSubstr("odometry only"));
}

// Precision as association_score.h defines it, from one column of
// associations.csv: each landmark's identity is the true id most of its
// rows carry (the smaller on ties); rows without a true id (−2) do not count.
double PrecisionOfColumn(const std::vector<std::vector<std::string>>& rows, std::size_t column) {
  std::map<std::string, std::map<int, int>> counts;
  for (const auto& row : rows) {
    if (!row[column].empty() && std::stoi(row[3]) >= -1) ++counts[row[column]][std::stoi(row[3])];
  }
  int assigned = 0, correct = 0;
  for (const auto& [landmark, by_id] : counts) {
    int identity = 0, most = -1;
    for (const auto& [id, n] : by_id) {
      if (n > most) std::tie(identity, most) = std::pair(id, n);
      assigned += n;
    }
    if (identity >= 0) correct += most;
  }
  return assigned > 0 ? static_cast<double>(correct) / assigned : 0.0;
}

TEST(RunCli, AssociationsFileHoldsBothDecisionSetsAsTheSummaryScoresThem) {
  // The back end's passes make the graph's decisions differ from the filter's.
  const std::string dir = TempPath("run_associations");
  const std::string log = std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_victoria.log";
  RunResult r = RunCli("run " + log + " -o " + dir +
                       " --association jcbb --solve-every 100 --merge-landmarks --reassociate "
                       "--quiet");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(dir + "/associations.csv");
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "scan,time_s,observation,true_id,ekf_decision,ekf_landmark,graph_landmark");
  std::vector<std::vector<std::string>> rows;
  std::map<std::string, int> decisions;
  while (std::getline(in, line)) {
    std::vector<std::string> fields;
    std::stringstream cells(line);
    for (std::string cell; std::getline(cells, cell, ',');) fields.push_back(cell);
    if (fields.size() == 6) fields.emplace_back();  // An empty last column.
    ASSERT_EQ(fields.size(), 7u) << line;
    ++decisions[fields[4]];
    rows.push_back(std::move(fields));
  }
  std::ifstream log_in(log);
  std::size_t observations = 0;
  while (std::getline(log_in, line)) observations += line.rfind("OBS ", 0) == 0 ? 1 : 0;
  EXPECT_EQ(rows.size(), observations);
  EXPECT_GT(decisions["matched"], 0);
  EXPECT_GT(decisions["new"], 0);
  EXPECT_GT(decisions["ambiguous"], 0);
  std::size_t differ = 0, made_by_graph = 0;
  for (const auto& row : rows) {
    differ += row[5] != row[6] ? 1 : 0;
    made_by_graph += row[6].size() == 10 && row[6][0] == '1' ? 1 : 0;  // Ids from 1000000000.
  }
  EXPECT_GT(differ, 100u);
  EXPECT_GT(made_by_graph, 0u);
  const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
  EXPECT_NEAR(PrecisionOfColumn(rows, 5), j["ekf"]["precision"].get<double>(), 1e-12);
  EXPECT_NEAR(PrecisionOfColumn(rows, 6), j["graph"]["precision"].get<double>(), 1e-12);
  EXPECT_EQ(j["config"]["mutual_exclusion"].get<bool>(), false);
}

TEST(RunCli, SplitLandmarksIsAStepOfReassociationAndReportsItsCounts) {
  const std::string log = std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_ambiguous.log";
  const std::string alone = TempPath("run_split_alone");
  const RunResult refused =
      RunCli("run " + log + " -o " + alone + " --association jcbb --split-landmarks --quiet");
  EXPECT_EQ(refused.exit_code, 2) << refused.output;
  EXPECT_THAT(refused.output, HasSubstr("--split-landmarks is a step of the re-association pass"));
  EXPECT_FALSE(std::filesystem::exists(alone + "/summary.json"));
  const std::string dir = TempPath("run_split");
  const RunResult r = RunCli("run " + log + " -o " + dir +
                             " --association jcbb --reassociate --split-landmarks --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json split = ReadJsonFile(dir + "/summary.json")["reassociation"]["split"];
  EXPECT_TRUE(split["enabled"].get<bool>());
  for (const char* key : {"candidates_most",
                          "splits",
                          "onto_existing",
                          "sightings_moved",
                          "dropped_adopted",
                          "adoptions_revoked",
                          "examined"}) {
    EXPECT_TRUE(split.contains(key)) << key;
  }
  // The 500-step world's dropped observations sit beside landmarks its scans
  // sight (the twins 0.5 m apart, clutter): some pair, none splits.
  EXPECT_GE(split["candidates_most"].get<int>(), 1);
  EXPECT_EQ(split["splits"].get<int>(), 0);
}

TEST(RunCli, BackEndPassesRunByDefaultWhereTheFrontEndAssociates) {
  const std::string log = std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_ambiguous.log";
  struct Case {
    const char* flags;
    const char* passes;  // config.back_end_passes
    bool merge, reassociate, islands, split;
  };
  const Case cases[] = {
      {"--association jcbb", "default", true, true, true, true},
      {"--association nn", "default", true, true, true, true},
      {"--association known", "none", false, false, false, false},
      {"--association jcbb --no-back-end-association", "off", false, false, false, false},
      {"--association jcbb --merge-landmarks", "chosen", true, false, false, false},
      {"--association known --reassociate", "chosen", false, true, false, false},
  };
  int index = 0;
  for (const Case& c : cases) {
    const std::string dir = TempPath("run_default_passes_" + std::to_string(index++));
    const RunResult r =
        RunCli("run " + log + " -o " + dir + " --solve-every 100 --quiet " + c.flags);
    ASSERT_EQ(r.exit_code, 0) << c.flags << "\n" << r.output;
    const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
    EXPECT_EQ(j["config"]["back_end_passes"].get<std::string>(), c.passes) << c.flags;
    EXPECT_EQ(j["merge"]["enabled"].get<bool>(), c.merge) << c.flags;
    EXPECT_EQ(j["reassociation"]["enabled"].get<bool>(), c.reassociate) << c.flags;
    EXPECT_EQ(j["reassociation"]["islands"]["enabled"].get<bool>(), c.islands) << c.flags;
    EXPECT_EQ(j["reassociation"]["split"]["enabled"].get<bool>(), c.split) << c.flags;
  }
  const std::string refused_dir = TempPath("run_passes_refused");
  const RunResult refused = RunCli("run " + log + " -o " + refused_dir +
                                   " --no-back-end-association --reassociate --quiet");
  EXPECT_EQ(refused.exit_code, 2) << refused.output;
  EXPECT_THAT(refused.output, HasSubstr("--no-back-end-association keeps every back-end pass"));
  EXPECT_FALSE(std::filesystem::exists(refused_dir + "/summary.json"));
}

// Issue-level figures on real data: UTIAS MR.CLAM 1, unknown ids, the
// default run (docs/run.md: 15 and 17 landmarks, precision 0.968 and
// 0.978, recall 0.931 and 0.933, map error over every landmark 0.115 and
// 0.132 m; on the filter's decisions alone neither robot meets them).
TEST(RunCli, UtiasRobotsMeetTheMapTargetsWithTheDefaultBackEndPasses) {
  const std::string data = fullslam::testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(data);
  for (int robot : {1, 2}) {
    const std::string log = TempPath("utias" + std::to_string(robot) + ".log");
    const std::string dir = TempPath("run_utias" + std::to_string(robot));
    const RunResult imported =
        RunCli("import utias " + data + "/range_bearing/mrclam/MRCLAM_Dataset1 --robot " +
               std::to_string(robot) + " -q -o " + log);
    ASSERT_EQ(imported.exit_code, 0) << imported.output;
    const RunResult r = RunCli("run " + log + " -o " + dir + " --association jcbb --quiet");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
    const nlohmann::json& graph = j["graph"];
    EXPECT_LE(graph["landmarks"].get<int>(), 18) << robot;
    EXPECT_GE(graph["precision"].get<double>(), 0.95) << robot;
    EXPECT_GE(graph["recall"].get<double>(), 0.90) << robot;
    EXPECT_LE(graph["map_error_all"]["rmse"].get<double>(), 0.30) << robot;
    EXPECT_GT(graph["precision"].get<double>(), j["ekf"]["precision"].get<double>()) << robot;
    EXPECT_GT(graph["recall"].get<double>(), j["ekf"]["recall"].get<double>()) << robot;
  }
}

TEST(RunCli, MutualExclusionTurnsUnpairedObservationsOfTakenLandmarksIntoNewOnes) {
  const std::string log = std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_ambiguous.log";
  long made_new[2] = {0, 0};
  for (int on = 0; on < 2; ++on) {
    const std::string dir = TempPath(on ? "run_exclusion_on" : "run_exclusion_off");
    const RunResult r = RunCli("run " + log + " -o " + dir + " --association jcbb --quiet" +
                               (on ? " --mutual-exclusion" : ""));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
    EXPECT_EQ(j["config"]["mutual_exclusion"].get<bool>(), on == 1);
    made_new[on] = j["ekf"]["new_by_exclusion"].get<long>();
  }
  EXPECT_EQ(made_new[0], 0);
  EXPECT_GT(made_new[1], 0);
  // Known ids decide by themselves: the flag would do nothing, so it is refused.
  const RunResult known = RunCli("run " + log + " -o " + TempPath("run_exclusion_known") +
                                 " --association known --mutual-exclusion --quiet");
  EXPECT_NE(known.exit_code, 0);
  EXPECT_THAT(known.output, HasSubstr("--mutual-exclusion: is a rule of nn and jcbb"));
}

// sim_uniform.log with its TRUTH poses turned into GPS-like POSITION fixes
// 0.1 s later (between two poses of the run, written before the next
// motion), the 100th of them 137 m off.
std::string GpsLog() {
  std::ifstream in(std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_uniform.log");
  std::ostringstream out, fix;
  out << std::setprecision(17);
  std::string line;
  int fixes = 0;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string tag;
    double t = 0, x = 0, y = 0;
    fields >> tag;
    if (tag == "ODOM") out << std::exchange(fix, std::ostringstream()).str();
    if (tag == "TRUTH" && fields >> t >> x >> y) {
      if (++fixes == 100) x += 137.0;
      fix << std::setprecision(17) << "POSITION " << t + 0.1 << ' ' << x << ' ' << y << '\n';
    } else {
      out << line << '\n';
    }
  }
  out << fix.str();
  return WriteFile("gps.log", out.str());
}

// `run`'s summary and `eval` of its trajectories pair, reject and score alike.
TEST(RunCli, EvalOfTheTrajectoriesGivesTheSummaryFiguresAgainstGps) {
  const std::string dir = TempPath("run_gps");
  RunResult r = RunCli("run " + GpsLog() + " -o " + dir + " --association jcbb -q");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("ATE vs position"));
  EXPECT_THAT(r.output, HasSubstr("robust"));
  const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
  const nlohmann::json& graph = j["graph"]["ate"];
  EXPECT_EQ(graph["count"].get<int>(), 500);  // The fix after the last pose is left out.
  EXPECT_EQ(graph["unpaired"].get<int>(), 1);
  ASSERT_TRUE(graph["robust"].is_object());
  EXPECT_EQ(graph["robust"]["rejected"].get<int>(), 1);
  EXPECT_GT(graph["rmse"].get<double>(), 5.0);            // 137 m / √500.
  EXPECT_LT(graph["robust"]["rmse"].get<double>(), 0.2);  // Back to the graph's error.
  r = RunCli("eval " + dir + "/graph_trajectory.tum " + dir + "/truth.tum -q --json " + dir +
             "/eval.json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  nlohmann::json e = ReadJsonFile(dir + "/eval.json");
  EXPECT_EQ(e["reference"], "position");
  EXPECT_EQ(e["ate"], graph);
  r = RunCli("eval " + dir + "/ekf_trajectory.tum " + dir + "/truth.tum -q --json " + dir +
             "/eval.json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadJsonFile(dir + "/eval.json")["ate"], j["ekf"]["ate_all_poses"]);
  r = RunCli("eval " + dir + "/graph_trajectory.tum " + dir + "/truth.tum --reject-mad 0 --json " +
             dir + "/eval.json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, Not(HasSubstr("ATE robust")));
  e = ReadJsonFile(dir + "/eval.json");
  EXPECT_TRUE(e["ate"]["robust"].is_null());
  EXPECT_EQ(e["ate_rmse"], graph["rmse"]);
}

// Raw scans all the way: simulate laser scans, extract trees, run the pipeline.
TEST(ExtractCli, SimulatedScansToExtractedTreesToTheOnlinePipeline) {
  const std::string raw = TempPath("scans.log"), obs = TempPath("trees.log");
  const std::string dir = TempPath("run_trees");
  RunResult r = RunCli("simulate --world victoria --steps 300 --seed 4 --scans -o " + raw);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RunCli("extract " + raw + " --method trees -o " + obs);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("301 scans"));
  EXPECT_THAT(r.output, HasSubstr("ms per scan"));
  EXPECT_THAT(r.output, HasSubstr("precision 1.000"));  // Every tree within 1 m of a true one.
  auto log = fullslam::ReadSensorLogFile(obs);
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_EQ(log->NumLaserScans(), 0u);
  EXPECT_EQ(log->NumScans(), 301u);
  EXPECT_GT(log->NumObservations(), 1000u);
  r = RunCli("run " + obs + " -o " + dir + " --association jcbb --solve-every 100");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
  EXPECT_LT(j["graph"]["ate_rmse"].get<double>(), j["odometry"]["ate_rmse"].get<double>());
  EXPECT_LT(j["ekf"]["ate_rmse"].get<double>(), j["odometry"]["ate_rmse"].get<double>());
  // Lines on the Manhattan world give corners; a log without scans is an error.
  r = RunCli("simulate --world manhattan --steps 100 --seed 2 --scans -o " + raw);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RunCli("extract " + raw + " --method lines -o " + obs);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("precision 1.000"));
  const std::string none = TempPath("no_scans.out.log");
  r = RunCli("extract " + std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_uniform.log -o " + none);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("no LASER records"));
  EXPECT_FALSE(Exists(none));
  r = RunCli("extract " + raw + " --method hough -o " + none);
  EXPECT_THAT(r.output, HasSubstr("--method: 'hough' is not one of spike, trees, lines"));
  EXPECT_EQ(r.exit_code, 2);
  // Raw scans straight into the pipeline: a clear error naming the fix.
  r = RunCli("run " + raw + " -o " + TempPath("run_raw"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("raw LASER scans and no observations; extract landmarks"));
  r = RunCli("ekf " + raw + " -o " + TempPath("ekf_raw"));
  EXPECT_THAT(r.output, HasSubstr("fullslam extract"));
}

// `simulate ARGS`, written to `log` stating half the σ of its ODOM records
// and SCAN readings.
std::string SimulateStatingHalfTheNoise(const std::string& args, const std::string& log) {
  const std::string truth = log + ".true";
  const RunResult r = RunCli("simulate " + args + " -o " + truth);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  auto read = fullslam::ReadSensorLogFile(truth);
  EXPECT_TRUE(read.ok());
  for (auto& record : read->records) {
    if (auto* odom = std::get_if<fullslam::OdometryRecord>(&record)) odom->covariance /= 4.0;
    if (auto* scan = std::get_if<fullslam::ScanRecord>(&record)) {
      scan->var_range /= 4.0;
      scan->var_bearing /= 4.0;
    }
  }
  EXPECT_TRUE(fullslam::WriteSensorLogFile(*read, log).ok());
  return log;
}

// Where new poses start changes the path to the optimum, not the optimum.
TEST(RunCli, ChainedOdometryStartsElsewhereAndEndsAtTheSameGraph) {
  const std::string log = TempPath("chain.log");
  ASSERT_EQ(RunCli("simulate --world uniform --steps 200 --seed 3 -o " + log).exit_code, 0);
  nlohmann::json j[2];
  std::string solves[2];  // solves.csv: the first solve's initial χ² tells the starts apart.
  for (int chained = 0; chained < 2; ++chained) {
    const std::string dir = TempPath("run_chain" + std::to_string(chained));
    const RunResult r =
        RunCli("run " + log + " -o " + dir + " --association jcbb --solve-every 50 --quiet" +
               (chained ? " --chain-odometry" : ""));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    j[chained] = ReadJsonFile(dir + "/summary.json");
    EXPECT_EQ(j[chained]["config"]["poses_from_filter"].get<bool>(), chained == 0);
    std::ifstream in(dir + "/solves.csv");
    std::getline(in, solves[chained]);  // The header.
    std::getline(in, solves[chained]);  // The first solve.
  }
  EXPECT_NE(solves[0], solves[1]);
  EXPECT_EQ(j[0]["ekf"]["ate_rmse"], j[1]["ekf"]["ate_rmse"]);  // The filter never reads the graph.
  EXPECT_EQ(j[0]["graph"]["landmarks"], j[1]["graph"]["landmarks"]);
  EXPECT_NEAR(
      j[0]["graph"]["ate_rmse"].get<double>(), j[1]["graph"]["ate_rmse"].get<double>(), 1e-4);
  EXPECT_NEAR(j[0]["graph"]["final_chi2"].get<double>(),
              j[1]["graph"]["final_chi2"].get<double>(),
              1e-5 * j[1]["graph"]["final_chi2"].get<double>());
}

// A simulated log whose true noise is twice what it states.
std::string MisstatedLog() {
  return SimulateStatingHalfTheNoise(
      "--world uniform --steps 300 --seed 6 --odom-xy-sigma 0.04 --odom-theta-sigma 0.01 "
      "--range-sigma 0.2 --bearing-sigma 0.02",
      TempPath("calib_half.log"));
}

TEST(RunCli, CalibrateNoiseReportsEachChannelAndRunsAgainWithIt) {
  const std::string log = MisstatedLog(), dir = TempPath("run_calib");
  const std::string calibrated = TempPath("calibrated.log");
  std::remove(calibrated.c_str());
  RunResult r = RunCli("run " + log + " -o " + dir +
                       " --association known --calibrate-noise --calibrated-log " + calibrated);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("noise calibration:"));
  EXPECT_THAT(r.output, HasSubstr("running again with the calibrated noise"));
  EXPECT_THAT(r.output, HasSubstr("(no factors for odometry, velocity_v, velocity_omega)"));
  const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
  ASSERT_TRUE(j.contains("calibration"));
  EXPECT_TRUE(j["config"]["calibrate_noise"].get<bool>());
  const auto& c = j["calibration"];
  for (const char* channel : {"odometry_x", "odometry_y", "odometry_theta", "range", "bearing"}) {
    const auto& e = c["channels"][channel];
    ASSERT_TRUE(e["estimable"].get<bool>()) << channel;
    EXPECT_LE(e["scale_ci"][0].get<double>(), 2.0) << channel;
    EXPECT_GE(e["scale_ci"][1].get<double>(), 2.0) << channel;
    EXPECT_GT(e["dof"].get<double>(), 0.0) << channel;
  }
  EXPECT_FALSE(c["channels"]["velocity_omega"]["estimable"].get<bool>());
  EXPECT_TRUE(c["channels"]["velocity_omega"]["scale"].is_null());
  EXPECT_GT(c["before"]["nis_mean"].get<double>(), 5.0);
  EXPECT_GT(c["after"]["nis_mean"].get<double>(), 1.5);
  EXPECT_LT(c["after"]["nis_mean"].get<double>(), 2.5);
  EXPECT_GT(c["before"]["graph_chi2_per_dof"].get<double>(), 3.0);
  EXPECT_NEAR(c["after"]["graph_chi2_per_dof"].get<double>(), 1.0, 0.1);
  EXPECT_EQ(j["ekf"]["nis_mean"].get<double>(), c["after"]["nis_mean"].get<double>());
  // With known ids the graph's decisions are the filter's: the filter re-run
  // on them, fixed, repeats both runs' NIS.
  const nlohmann::json& fixed = c["fixed_decisions"];
  EXPECT_NEAR(
      fixed["before"]["nis_mean"].get<double>(), c["before"]["nis_mean"].get<double>(), 1e-9);
  EXPECT_NEAR(fixed["after"]["nis_mean"].get<double>(), c["after"]["nis_mean"].get<double>(), 1e-9);
  EXPECT_THAT(r.output, HasSubstr("the filter on the first run's graph decisions, fixed"));
  // The calibrated log states the noise the calibration found.
  auto written = fullslam::ReadSensorLogFile(calibrated);
  ASSERT_TRUE(written.ok()) << written.status().ToString();
  const double range_scale = c["channels"]["range"]["scale"].get<double>();
  for (const auto& record : written->records) {
    if (const auto* scan = std::get_if<fullslam::ScanRecord>(&record)) {
      EXPECT_NEAR(scan->var_range, 0.01 * range_scale * range_scale, 1e-12);
      break;
    }
  }
  EXPECT_EQ(c["calibrated_log"].get<std::string>(), calibrated);
}

TEST(RunCli, CalibrateNoiseChecksTheNoiseOnTheGraphsOwnDecisions) {
  // Twins and clutter: the default back-end passes decide differently from
  // the filter, and the fixed-decision runs take the graph's decisions.
  const std::string log = TempPath("calib_ambiguous.log"), dir = TempPath("run_calib_fixed");
  const RunResult made = RunCli(
      "simulate --world uniform --steps 500 --seed 1 --ambiguous-pairs 40 --clutter 1 -q -o " +
      log);
  ASSERT_EQ(made.exit_code, 0) << made.output;
  const RunResult r =
      RunCli("run " + log + " -o " + dir + " --association jcbb --calibrate-noise --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json c = ReadJsonFile(dir + "/summary.json")["calibration"];
  const nlohmann::json& fixed = c["fixed_decisions"];
  ASSERT_TRUE(fixed.is_object()) << c.dump();
  const int graph = c["before"]["graph_landmarks"].get<int>();
  EXPECT_NE(graph, c["before"]["ekf_landmarks"].get<int>());
  for (const char* run : {"before", "after"}) {
    EXPECT_EQ(fixed[run]["ekf_landmarks"].get<int>(), graph) << run;
    EXPECT_EQ(fixed[run]["decisions_not_repeated"].get<int>(), 0) << run;
    EXPECT_GT(fixed[run]["nis_mean"].get<double>(), 1.5) << run;
    EXPECT_LT(fixed[run]["nis_mean"].get<double>(), 2.5) << run;
  }
  EXPECT_NE(fixed["before"]["nis_mean"].get<double>(), c["before"]["nis_mean"].get<double>());
}

// A simulated laser log whose ODOM records state half the odometry's σ.
std::string MisstatedScanLog() {
  return SimulateStatingHalfTheNoise(
      "--world manhattan --steps 100 --seed 2 --scans --fov 3.14159 --max-range 12 "
      "--laser-resolution 0.0174533",
      TempPath("scans_misstated.log"));
}

// A slipped wheel reaches the scan-matching front end through the CLI: one
// odometry record 40% along a simulated street claims 0.4 m more. By
// default the scan overrules it; --override-gain 1 turns that off (the
// match is refused), and a gain outside [0, 1] is a usage error.
TEST(RunCli, ScanMatchingOverrulesSlippedOdometryUnlessTold) {
  const std::string truth = TempPath("scans_slip.log.true"), log = TempPath("scans_slip.log");
  ASSERT_EQ(RunCli("simulate --world manhattan --steps 80 --seed 2 --scans --fov 3.14159 "
                   "--max-range 12 --laser-resolution 0.0174533 -o " +
                   truth)
                .exit_code,
            0);
  auto read = fullslam::ReadSensorLogFile(truth);
  ASSERT_TRUE(read.ok());
  std::size_t odometry = 0, seen = 0;
  for (const auto& record : read->records) {
    odometry += std::holds_alternative<fullslam::OdometryRecord>(record) ? 1 : 0;
  }
  for (auto& record : read->records) {
    auto* odom = std::get_if<fullslam::OdometryRecord>(&record);
    if (odom == nullptr || ++seen != odometry * 2 / 5) continue;
    odom->increment =
        fullslam::Pose2(odom->increment.x() + 0.4, odom->increment.y(), odom->increment.theta());
  }
  ASSERT_TRUE(fullslam::WriteSensorLogFile(*read, log).ok());
  std::size_t overruled[2] = {0, 0};
  for (int off = 0; off < 2; ++off) {
    const std::string dir = TempPath("run_slip" + std::to_string(off));
    const RunResult r =
        RunCli("run " + log + " -o " + dir + " --front-end scan-matching --no-loop-closures" +
               (off ? " --override-gain 1" : ""));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
    EXPECT_EQ(j["config"]["override_gain"].get<double>(), off ? 1.0 : 0.2);
    overruled[off] = j["matches_overriding_odometry"].get<std::size_t>();
  }
  EXPECT_GE(overruled[0], 1u);
  EXPECT_EQ(overruled[1], 0u);
  const RunResult bad = RunCli("run " + log + " -o " + TempPath("run_slip_bad") +
                               " --front-end scan-matching --override-gain 1.5");
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_THAT(bad.output, HasSubstr("--override-gain"));
  EXPECT_FALSE(Exists(TempPath("run_slip_bad")));
}

// The scan-matching front end's outputs, and --calibrate-noise on its
// graph: the odometry's σ comes out well above what the log states (it is
// twice; measured 1.51–1.72, the simulator's own odometry reads 0.7–0.95 of
// its stated σ), and the second run's χ²/dof is nearer 1.
TEST(RunCli, ScanMatchingCalibratesTheOdometryFromItsOwnGraph) {
  const std::string log = MisstatedScanLog(), dir = TempPath("run_scans_calib");
  RunResult r =
      RunCli("run " + log + " -o " + dir + " --front-end scan-matching --calibrate-noise");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("running again with the calibrated noise"));
  EXPECT_THAT(r.output, HasSubstr("noise calibration:"));
  for (const char* file : {"graph_trajectory.tum",
                           "odometry.tum",
                           "graph.g2o",
                           "map.pgm",
                           "map.yaml",
                           "map.png",
                           "summary.json"}) {
    EXPECT_TRUE(Exists(dir + "/" + file)) << file;
  }
  const nlohmann::json j = ReadJsonFile(dir + "/summary.json");
  EXPECT_TRUE(j["config"]["calibrate_noise"].get<bool>());
  EXPECT_TRUE(j["config"]["correlative_every_keyframe"].get<bool>());
  EXPECT_TRUE(j["config"]["keep_refused_heading"].get<bool>());
  EXPECT_EQ(j["config"]["override_gain"].get<double>(), 0.2);
  EXPECT_TRUE(j["matches_overriding_odometry"].is_number_unsigned());
  // Against the simulator's truth the scans side with the truth: it makes
  // consecutive scans overlap more tightly than the graph fitted to them
  // (the argument that, on Intel and CSAIL, weighs the corrected logs).
  const auto& overlap = j["scan_consistency"];
  EXPECT_EQ(overlap["pairs"].get<std::size_t>(), j["keyframes"].get<std::size_t>() - 1);
  EXPECT_GT(overlap["graph"].get<double>(), 0.1);
  EXPECT_GT(overlap["reference"].get<double>(), overlap["graph"].get<double>());
  // Measured 37 steps against 17.
  EXPECT_GT(overlap["reference_tighter"].get<std::size_t>(),
            overlap["graph_tighter"].get<std::size_t>());
  EXPECT_THAT(r.output, HasSubstr("consecutive scans within 3 cm: graph "));
  const auto& c = j["calibration"];
  for (const char* channel : {"odometry_x", "odometry_y", "odometry_theta"}) {
    const auto& e = c["channels"][channel];
    ASSERT_TRUE(e["estimable"].get<bool>()) << channel;
    EXPECT_GT(e["scale"].get<double>(), 1.3) << channel;
    EXPECT_LT(e["scale"].get<double>(), 3.0) << channel;
  }
  EXPECT_FALSE(c["channels"]["range"]["estimable"].get<bool>());
  // Measured 1.70 → 1.30 (the scan matches' own σ, floored, stay as stated).
  const double before = c["before"]["graph_chi2_per_dof"].get<double>();
  const double after = c["after"]["graph_chi2_per_dof"].get<double>();
  EXPECT_GT(before, 1.4);
  EXPECT_LT(after, before - 0.2);
  EXPECT_LT(after, 1.5);
  EXPECT_EQ(j["graph"]["ate_rmse"].get<double>(), c["after"]["graph_ate_rmse"].get<double>());
  EXPECT_LT(j["graph"]["ate_rmse"].get<double>(), j["odometry"]["ate_rmse"].get<double>());
  // Without landmarks there is nothing to merge or re-associate.
  r = RunCli("run " + log + " -o " + TempPath("run_scans_merge") +
             " --front-end scan-matching --merge-landmarks");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--merge-landmarks"));
  r = RunCli("run " + log + " -o " + TempPath("run_scans_flags") +
             " --front-end scan-matching --icp-first --no-refused-heading --no-loop-closures");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json k = ReadJsonFile(TempPath("run_scans_flags") + "/summary.json");
  EXPECT_FALSE(k["config"]["correlative_every_keyframe"].get<bool>());
  EXPECT_FALSE(k["config"]["keep_refused_heading"].get<bool>());
  EXPECT_FALSE(k["config"]["calibrate_noise"].get<bool>());
}

// A laser that sees nothing matches no scan: the graph is the odometry
// chain, which determines no channel. A clear error, and no output.
TEST(RunCli, ScanMatchingCalibrationWithNothingToCalibrateIsAnError) {
  const std::string log = TempPath("scans_blind.log"), dir = TempPath("run_scans_blind");
  const std::string calibrated = TempPath("scans_blind_calibrated.log");
  std::remove(calibrated.c_str());
  std::filesystem::remove_all(dir);
  RunResult r = RunCli(
      "simulate --world manhattan --steps 40 --seed 2 --scans --fov 0.2 "
      "--max-range 0.3 -o " +
      log);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RunCli("run " + log + " -o " + dir +
             " --front-end scan-matching --no-loop-closures --calibrate-noise --calibrated-log " +
             calibrated);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("no noise channel could be estimated"));
  EXPECT_THAT(r.output, HasSubstr("odometry_theta: redundancy"));
  EXPECT_FALSE(Exists(dir + "/summary.json"));
  EXPECT_FALSE(Exists(calibrated));
  EXPECT_FALSE(Exists(dir)) << "the folder the run made is removed again";
}

TEST(RunCli, CalibratedLogIsAnOutputLikeAnyOther) {
  const std::string log = MisstatedLog(), dir = TempPath("run_calib_bad");
  RunResult r = RunCli("run " + log + " -o " + dir + " --calibrate-noise --calibrated-log " + log);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--calibrated-log"));
  EXPECT_THAT(r.output, HasSubstr("is the same file as the input"));
  EXPECT_FALSE(Exists(dir + "/summary.json"));
  r = RunCli("run " + log + " -o " + dir + " --calibrated-log " + TempPath("c.log"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--calibrate-noise"));
  r = RunCli("run " + log + " -o " + dir + " --calibrate-noise --calibrated-log " + dir +
             "/summary.json");
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_FALSE(Exists(dir + "/summary.json"));
  r = RunCli("run " + log + " -o " + dir + " --calibrate-noise --calibration-confidence 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--calibration-confidence"));
}

TEST(RunCli, BadInputIsAClearErrorAndWritesNothing) {
  const std::string bad = WriteFile(
      "bad_run.log", "FULLSLAM_LOG 1\nODOM 1 1 0 0 1 0 0 1 0 1\nODOM 0.5 1 0 0 1 0 0 1 0 1\n");
  const std::string dir = TempPath("run_bad");
  RunResult r = RunCli("run " + bad + " -o " + dir);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("bad_run.log:3"));
  EXPECT_FALSE(Exists(dir + "/summary.json"));
  EXPECT_FALSE(Exists(dir + "/graph.g2o"));
  r = RunCli("run " + bad + " -o " + dir + " --solve-every -3");
  EXPECT_NE(r.exit_code, 0);
  r = RunCli("run " + bad + " -o " + dir + " --association magic");
  EXPECT_THAT(r.output, HasSubstr("magic"));
}

TEST(ConsistencyCli, WritesBothEstimatorsNeesWithBounds) {
  const std::string dir = TempPath("consistency_out");
  RunResult r =
      RunCli("consistency --world uniform --runs 3 --seed 4 --steps 60 --solve-every 10 -o " + dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = ReadJsonFile(dir + "/consistency.json");
  for (const char* who : {"ekf", "graph"}) {
    const auto& s = j["pose_nees"][who];
    EXPECT_EQ(s["average"].size(), 6U) << who;
    EXPECT_LT(s["lower"].get<double>(), 3.0);
    EXPECT_GT(s["upper"].get<double>(), 3.0);
    EXPECT_GT(s["overall_average"].get<double>(), 0.5) << who;
    EXPECT_LT(s["overall_average"].get<double>(), 10.0) << who;
  }
  EXPECT_GT(j["landmark_nees"]["count"].get<int>(), 10);
  r = RunCli("plot " + dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Exists(dir + "/nees.svg"));
  EXPECT_TRUE(Exists(dir + "/report.html"));
}

// A noise-free grid walk with loop closures to the pose 40 steps back.
std::string GridWalkG2o() {
  std::ostringstream text;
  double x = 0, y = 0, th = 0;
  std::vector<std::array<double, 3>> poses;
  for (int i = 0; i < 100; ++i) {
    poses.push_back({x, y, th});
    text << "VERTEX_SE2 " << i << ' ' << x << ' ' << y << ' ' << th << '\n';
    x += std::cos(th);
    y += std::sin(th);
    if (i % 10 == 9) th = std::remainder(th + M_PI / 2, 2 * M_PI);
  }
  auto between = [&](int a, int b) {
    const auto& p = poses[static_cast<std::size_t>(a)];
    const auto& q = poses[static_cast<std::size_t>(b)];
    const double c = std::cos(p[2]), s = std::sin(p[2]);
    const double dx = q[0] - p[0], dy = q[1] - p[1];
    text << "EDGE_SE2 " << a << ' ' << b << ' ' << c * dx + s * dy << ' ' << -s * dx + c * dy << ' '
         << std::remainder(q[2] - p[2], 2 * M_PI) << " 100 0 0 100 0 1000\n";
  };
  for (int i = 1; i < 100; ++i) between(i - 1, i);
  for (int i = 40; i < 100; i += 3) between(i - 40, i);
  return text.str();
}

TEST(OptimizeCliOutliers, CorruptThenRejectWithEveryMethod) {
  const std::string clean = WriteFile("grid.g2o", GridWalkG2o());
  const std::string corrupted = TempPath("grid_corrupt.g2o");
  const std::string labels = TempPath("grid_corrupt.labels");
  RunResult r = RunCli("corrupt " + clean + " -o " + corrupted +
                       " --false-loops 5 --seed 2 --labels " + labels);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* method : {"switchable", "dcs", "gnc"}) {
    const std::string out = TempPath(std::string("grid_") + method + ".g2o");
    const std::string json = out + ".json", classes = out + ".txt";
    r = RunCli("optimize " + corrupted + " -o " + out + " --quiet --outliers " + method +
               " --true-outliers " + labels + " --classification " + classes + " --json " + json +
               " --drop-outliers");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const nlohmann::json j = ReadJsonFile(json);
    EXPECT_EQ(j["outliers"].get<int>(), 5) << method;
    EXPECT_EQ(j["outlier_precision"].get<double>(), 1.0) << method;
    EXPECT_EQ(j["outlier_recall"].get<double>(), 1.0) << method;
    std::ifstream c(classes);
    std::string line;
    int outliers = 0, lines = 0;
    while (std::getline(c, line)) {
      if (line[0] == '#') continue;
      ++lines;
      outliers += line.find("outlier") != std::string::npos;
    }
    EXPECT_EQ(outliers, 5);
    EXPECT_EQ(lines, 20 + 5);  // Every loop closure, one line each.
    // The rejected edges are left out of the output; it still optimises.
    std::ifstream o(out);
    std::stringstream text;
    text << o.rdbuf();
    std::size_t edges = 0;
    for (std::size_t at = text.str().find("EDGE_SE2"); at != std::string::npos;
         at = text.str().find("EDGE_SE2", at + 1)) {
      ++edges;
    }
    EXPECT_EQ(edges, 99U + 20U);
  }
  r = RunCli("optimize " + corrupted + " -o " + TempPath("grid_huber.g2o") +
             " --quiet --robust huber:2 --robust-on all");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = RunCli("optimize " + corrupted + " -o " + TempPath("x.g2o") + " --robust huber:-1");
  EXPECT_THAT(r.output, HasSubstr("not a positive number"));
  r = RunCli("optimize " + corrupted + " -o " + TempPath("x.g2o") + " --robust welsch");
  EXPECT_THAT(r.output, HasSubstr("unknown robust kernel"));
  r = RunCli("optimize " + corrupted + " -o " + TempPath("x.g2o") + " --outliers ransac");
  EXPECT_THAT(r.output, HasSubstr("--outliers: 'ransac' is not one of none, switchable, dcs, gnc"));
  EXPECT_EQ(r.exit_code, 2);
  r = RunCli("optimize " + corrupted + " -o " + TempPath("x.g2o") + " --init chordal");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("initial guess: chordal"));
  // GNC from the chordal guess solves from both starts and keeps the lower
  // final TLS cost, which the JSON summary reports.
  const std::string json = TempPath("grid_two_starts.json");
  r = RunCli("optimize " + corrupted + " -o " + TempPath("x.g2o") +
             " --init chordal --outliers gnc --json " + json);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("gnc from two starts"));
  const std::size_t at = r.output.find("gnc final TLS cost: first start ");
  ASSERT_NE(at, std::string::npos) << r.output;
  double first = 0, second = 0;
  ASSERT_EQ(std::sscanf(r.output.c_str() + at,
                        "gnc final TLS cost: first start %lf, second %lf",
                        &first,
                        &second),
            2);
  EXPECT_NEAR(ReadJsonFile(json)["final_tls_cost"].get<double>(),
              std::min(first, second),
              1e-6 * std::max(1.0, std::min(first, second)));
}

TEST(ReportCli, HtmlReportOpensInHeadlessChromium) {
  if (!Exists("/usr/bin/chromium")) GTEST_SKIP() << "chromium is not installed; skipping";
  const std::string dir = TempPath("report_out");
  const std::string log = std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_uniform.log";
  ASSERT_EQ(RunCli("run " + log + " -o " + dir + " --association known").exit_code, 0);
  const RunResult plot = RunCli("plot " + dir);
  ASSERT_EQ(plot.exit_code, 0) << plot.output;
  std::ifstream html(dir + "/report.html");
  std::stringstream text;
  text << html.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("<table id=\"summary\">"));
  EXPECT_THAT(text.str(), HasSubstr("<svg"));
  const std::string png = dir + "/report.png";
  std::remove(png.c_str());
  const std::string command =
      "/usr/bin/chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
      "--disable-background-networking --disable-component-update --disable-sync "
      "--user-data-dir=" +
      dir + "/chromium-profile --window-size=1100,2400 --screenshot=" + png + " file://" + dir +
      "/report.html > /dev/null 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0);
  struct stat info {};
  ASSERT_EQ(::stat(png.c_str(), &info), 0) << "no screenshot";
  EXPECT_GT(info.st_size, 20000) << "the screenshot looks empty";
}

}  // namespace

// The conventions every subcommand follows (docs/cli.md).
namespace {

const auto& kCommands = fullslam::testing::kCliCommands;

TEST(CliConventions, EveryCommandHasQuietAndHelpExitsZero) {
  for (const char* command : kCommands) {
    const RunResult r = RunCli(std::string(command) + " --help");
    EXPECT_EQ(r.exit_code, 0) << command << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("-q,--quiet")) << command;
  }
}

TEST(CliConventions, HelpListsChoicesDefaultsAndRanges) {
  const RunResult r = RunCli("optimize --help");
  EXPECT_THAT(r.output, HasSubstr("{gn,lm,dogleg}=gn"));
  EXPECT_THAT(r.output, HasSubstr("{none,switchable,dcs,gnc}=none"));
  EXPECT_THAT(r.output, HasSubstr("{loops,all}=loops"));
  EXPECT_THAT(r.output, HasSubstr("in [1, 2]=2"));
  EXPECT_THAT(r.output, HasSubstr("INT:integer in [0, 1000000000]=100"));
  EXPECT_THAT(RunCli("simulate --help").output, HasSubstr("{uniform,manhattan,victoria}=uniform"));
  EXPECT_THAT(RunCli("import --help").output, HasSubstr("{victoria-park,utias,freiburg,carmen}"));
}

TEST(CliConventions, UsageErrorsExitTwoDataErrorsOne) {
  const std::string in = Fixture("loop2d.g2o"), out = TempPath("conventions.g2o");
  struct Case {
    std::string args;
    int exit_code;
    std::string message;
  };
  const Case cases[] = {
      {"optimize " + in, 2, "--output is required"},
      {"optimize " + in + " -o " + out + " --bogus", 2, "--bogus"},
      {"optimize " + in + " -o " + out + " --solver newton",
       2,
       "--solver: 'newton' is not one of gn, lm, dogleg"},
      {"optimize " + in + " -o " + out + " --max-iterations -1",
       2,
       "--max-iterations: '-1' is not allowed; it must be a whole number in [0, 1000000000]"},
      {"optimize " + in + " -o " + out + " --threads two", 2, "--threads: 'two' is not allowed"},
      {"optimize " + in + " -o " + out + " --gnc-starts 3",
       2,
       "it must be a whole number in [1, 2]"},
      {"optimize " + in + " -o " + out + " --robust welsch", 2, "unknown robust kernel 'welsch'"},
      {"optimize " + in + " -o " + in, 2, "is the same file as the input"},
      {"optimize " + in + " -o " + out + " --fix 77", 2, "--fix 77: no such vertex"},
      {"optimize /nonexistent/in.g2o -o " + out, 1, "cannot open '/nonexistent/in.g2o'"},
      {"optimize " + Fixture("truncated.g2o") + " -o " + out, 1, "EDGE_SE2 needs 11 values"},
      {"simulate --steps -5 -o " + TempPath("x.log"), 2, "--steps: '-5' is not allowed"},
      {"simulate --world mars -o " + TempPath("x.log"), 2, "'mars' is not one of"},
      {"import nowhere /tmp -o " + TempPath("x.log"), 2, "'nowhere' is not one of"},
      {"import victoria-park /nonexistent -o " + TempPath("x.log"), 1, "/nonexistent"},
      {"import utias /tmp --robot 9 -o " + TempPath("x.log"), 2, "--robot: '9' is not allowed"},
      {"import utias /tmp --motion-noise pink -o " + TempPath("x.log"), 2, "'pink' is not one of"},
      {"ekf /nonexistent.log -o " + TempPath("ekf_x") + " --gate 2",
       2,
       "--gate: 2 is not allowed; it must be a probability in (0, 1)"},
      {"ekf /nonexistent.log -o " + TempPath("ekf_x"), 1, "/nonexistent.log"},
      {"run /nonexistent.log -o " + TempPath("run_x") + " --solver newton", 2, "'newton'"},
      {"consistency --runs 0 -o " + TempPath("cons_x"), 2, "--runs: '0' is not allowed"},
      {"corrupt " + in + " -o " + out + " --false-loops -1", 2, "--false-loops: '-1'"},
      {"eval " + in + " " + in + " --align affine", 2, "'affine' is not one of"},
      {"eval /nonexistent.tum " + in, 1, "/nonexistent.tum"},
      {"plot /nonexistent-folder", 1, "/nonexistent-folder"},
      {"", 2, "subcommand"},
  };
  for (const Case& c : cases) {
    const RunResult r = RunCli(c.args);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr(c.message)) << c.args;
  }
}

TEST(CliConventions, ResultsOnStdoutProgressAndNotesOnStderr) {
  const std::string in = Fixture("unknown_tag.g2o"), out = TempPath("streams.g2o");
  const std::string args = "optimize " + in + " -o " + out + " --skip-unknown";
  const RunResult stdout_only = RunCli(args, "2>/dev/null");
  ASSERT_EQ(stdout_only.exit_code, 0);
  EXPECT_THAT(stdout_only.output, HasSubstr("converged: chi2"));
  EXPECT_THAT(stdout_only.output, HasSubstr("wrote " + out));
  EXPECT_THAT(stdout_only.output, ::testing::Not(HasSubstr("iteration ")));  // Not "iterations,".
  EXPECT_THAT(stdout_only.output, ::testing::Not(HasSubstr("note:")));
  EXPECT_THAT(stdout_only.output, ::testing::Not(HasSubstr("read ")));
  const RunResult stderr_only = RunCli(args, "2>&1 >/dev/null");
  EXPECT_THAT(stderr_only.output, HasSubstr("iteration   0  chi2"));
  EXPECT_THAT(stderr_only.output, HasSubstr("note: skipped 1 lines with unknown tags"));
  EXPECT_THAT(stderr_only.output, HasSubstr("initial guess:"));
  EXPECT_THAT(stderr_only.output, ::testing::Not(HasSubstr("converged: chi2")));
  // --quiet: nothing on stderr, the same results on stdout.
  const RunResult quiet = RunCli(args + " -q", "2>&1 >/dev/null");
  EXPECT_EQ(quiet.exit_code, 0);
  EXPECT_EQ(quiet.output, "");
  EXPECT_THAT(RunCli(args + " --quiet", "2>/dev/null").output, HasSubstr("converged: chi2"));
  // Errors go to stderr with --quiet too.
  const RunResult error = RunCli("optimize /nonexistent.g2o -o " + out + " -q", "2>&1 >/dev/null");
  EXPECT_THAT(error.output, HasSubstr("fullslam optimize: error: "));
}

TEST(CliConventions, EveryJsonOutputCarriesItsFormatVersion) {
  const std::string dir = TempPath("format_version");
  const std::string log = std::string(FULLSLAM_SOURCE_DIR) + "/data/sim_uniform.log";
  ASSERT_EQ(::system(("mkdir -p " + dir).c_str()), 0);
  ASSERT_EQ(RunCli("optimize " + Fixture("loop2d.g2o") + " -o " + dir + "/o.g2o -q --json " + dir +
                   "/optimize.json")
                .exit_code,
            0);
  ASSERT_EQ(RunCli("eval " + Fixture("loop2d.g2o") + " " + Fixture("loop2d.g2o") + " -q --json " +
                   dir + "/eval.json")
                .exit_code,
            0);
  ASSERT_EQ(RunCli("ekf " + log + " -q -o " + dir + "/ekf").exit_code, 0);
  ASSERT_EQ(RunCli("run " + log + " -q -o " + dir + "/run").exit_code, 0);
  ASSERT_EQ(RunCli("consistency --runs 2 --steps 30 -q -o " + dir + "/cons").exit_code, 0);
  for (const char* file : {"optimize.json",
                           "eval.json",
                           "ekf/summary.json",
                           "run/summary.json",
                           "cons/consistency.json"}) {
    const nlohmann::json j = ReadJsonFile(dir + "/" + file);
    EXPECT_EQ(j.value("format_version", 0), 1) << file;
  }
}

// The README's robust figures come from the CLI; a library user must get
// the same verdicts. A grid walk with true loop closures, corrupted by the
// CLI with 15 false ones, solved by `optimize --outliers gnc` and by the
// library with what the CLI does (auto guess, robust chordal trusted, GNC
// from two starts): every loop closure gets the same verdict.
TEST(LibraryAndCli, ClassifyTheLoopClosuresOfACorruptedGraphAlike) {
  fullslam::Graph graph;
  fullslam::Pose2 x;
  const Eigen::Matrix3d info = Eigen::Vector3d(100, 100, 1000).asDiagonal();
  std::vector<fullslam::Pose2> truth;
  for (int i = 0; i < 150; ++i) {
    truth.push_back(x);
    ASSERT_TRUE(graph.AddVariable(fullslam::Variable::FromPose2(i, x)).ok());
    x = x * fullslam::Pose2(1.0, 0.0, i % 10 == 9 ? M_PI / 2 : 0.0);
  }
  for (int i = 1; i < 150; ++i) {
    const fullslam::Pose2 d =
        truth[static_cast<std::size_t>(i - 1)].Between(truth[static_cast<std::size_t>(i)]);
    graph.AddFactor(fullslam::Factor::BetweenPose2(
        i - 1, i, fullslam::Pose2(d.x() + 0.01 * std::sin(i), d.y(), d.theta()), info));
  }
  for (int i = 40; i < 150; i += 7) {
    graph.AddFactor(fullslam::Factor::BetweenPose2(
        i - 40,
        i,
        truth[static_cast<std::size_t>(i - 40)].Between(truth[static_cast<std::size_t>(i)]),
        info,
        fullslam::FactorRole::kLoopClosure));
  }
  const std::string clean = TempPath("agree_clean.g2o"), dirty = TempPath("agree.g2o");
  const std::string labels = TempPath("agree.labels"), verdicts = TempPath("agree.cls");
  ASSERT_TRUE(fullslam::WriteG2oFile(fullslam::DocumentFromGraph(graph), clean).ok());
  ASSERT_EQ(RunCli("corrupt " + clean + " -o " + dirty + " --false-loops 15 --seed 4 --labels " +
                   labels + " -q")
                .exit_code,
            0);
  const RunResult cli = RunCli("optimize " + dirty + " -o " + TempPath("agree.out.g2o") +
                               " -q --outliers gnc --classification " + verdicts);
  ASSERT_EQ(cli.exit_code, 0) << cli.output;

  auto doc = fullslam::ReadGraphFile(dirty);
  ASSERT_TRUE(doc.ok());
  fullslam::Graph& g = doc->graph;
  const auto init =
      fullslam::Initialize(&g, fullslam::InitMethod::kAuto, fullslam::ChooseGauge(g, {}), true);
  ASSERT_TRUE(init.ok());
  fullslam::Optimizer::Options options;
  options.outliers = fullslam::OutlierMethod::kGnc;
  options.gnc_trust_initial_guess = init->chosen == fullslam::InitMethod::kChordal;
  const fullslam::Optimizer::Summary s = fullslam::Optimizer(options).Optimize(&g);
  ASSERT_TRUE(s.ok()) << s.BriefReport();

  std::ifstream in(verdicts);
  std::string line;
  std::size_t compared = 0, rejected = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::size_t factor = 0;
    long long from = 0, to = 0;
    double chi2 = 0, weight = 0;
    std::string verdict;
    ASSERT_TRUE(fields >> factor >> from >> to >> chi2 >> weight >> verdict) << line;
    ASSERT_LT(compared, s.loop_closures.size());
    const auto& loop = s.loop_closures[compared++];
    EXPECT_EQ(loop.factor, factor);
    EXPECT_EQ(loop.inlier, verdict == "inlier") << line;
    rejected += verdict == "outlier" ? 1 : 0;
  }
  EXPECT_EQ(compared, s.loop_closures.size());
  EXPECT_EQ(compared, 16u + 15u);  // The grid's true loops and the false ones.
  EXPECT_EQ(rejected, s.num_outliers);
  EXPECT_GE(rejected, 15u);  // Every false loop (and not many true ones) rejected.
  EXPECT_LE(rejected, 17u);
}

}  // namespace
