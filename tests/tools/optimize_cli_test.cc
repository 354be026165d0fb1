// End-to-end tests of `fullslam optimize`: exit codes, messages, outputs.
#include <sys/stat.h>
#include <sys/wait.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace {

using ::testing::HasSubstr;

struct RunResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together.
};

RunResult RunCli(const std::string& args) {
  const std::string command = std::string(FULLSLAM_CLI) + " " + args + " 2>&1";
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
        BadCase{"unknown_tag.g2o", "unknown_tag.g2o:3: unknown tag 'EDGE_SE2X'"}),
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

TEST(OptimizeCli, UnwritableOutputFailsBeforeAnyWork) {
  const RunResult r = RunCli("optimize " + Fixture("loop2d.g2o") + " -o /nonexistent-dir/out.g2o");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("cannot write '/nonexistent-dir/out.g2o'"));
  EXPECT_THAT(r.output, ::testing::Not(HasSubstr("iteration")));
}

TEST(OptimizeCli, RefusesToOverwriteTheInput) {
  const RunResult r = RunCli("optimize " + Fixture("loop2d.g2o") + " -o " + Fixture("loop2d.g2o"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("must not overwrite the input"));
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

TEST(OptimizeCli, MissingInputIsAnError) {
  const RunResult r = RunCli("optimize /nonexistent/in.g2o -o " + TempPath("m.g2o"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("cannot open '/nonexistent/in.g2o'"));
  EXPECT_FALSE(Exists(TempPath("m.g2o")));
}

}  // namespace
