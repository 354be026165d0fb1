// AtomicFile: whole or nothing, never over an input, never over a special
// file, no temporary left behind, any name length.
#include "fullslam/io/atomic_file.h"

#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

#include <climits>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace fullslam {
namespace {

using ::testing::HasSubstr;

class AtomicFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char pattern[] = "/tmp/fullslam_atomic_XXXXXX";
    ASSERT_NE(::mkdtemp(pattern), nullptr);
    dir_ = pattern;
  }
  void TearDown() override {
    ForgetProtectedInputFiles();
    for (const std::string& name : Entries()) std::remove((dir_ + "/" + name).c_str());
    ::rmdir(dir_.c_str());
  }
  std::vector<std::string> Entries() const {
    std::vector<std::string> names;
    DIR* d = ::opendir(dir_.c_str());
    while (dirent* e = ::readdir(d)) {
      const std::string name = e->d_name;
      if (name != "." && name != "..") names.push_back(name);
    }
    ::closedir(d);
    return names;
  }
  static std::string Read(const std::string& path) {
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }
  static void Write(const std::string& path, const std::string& text) {
    std::ofstream(path) << text;
  }
  std::string dir_;
};

TEST_F(AtomicFileTest, AppearsOnlyOnCommit) {
  const std::string target = dir_ + "/out.txt";
  AtomicFile file;
  ASSERT_TRUE(file.Open(target).ok());
  file.stream() << "hello\n";
  EXPECT_EQ(Entries().size(), 1u);  // Only the temporary file.
  EXPECT_NE(Entries()[0], "out.txt");
  ASSERT_TRUE(file.Commit().ok());
  EXPECT_EQ(Read(target), "hello\n");
  EXPECT_EQ(Entries(), std::vector<std::string>{"out.txt"});
}

TEST_F(AtomicFileTest, AbandonedLeavesNothingAndKeepsTheOldFile) {
  const std::string target = dir_ + "/out.txt";
  Write(target, "old");
  {
    AtomicFile file;
    ASSERT_TRUE(file.Open(target).ok());
    file.stream() << "new";
  }
  EXPECT_EQ(Read(target), "old");
  EXPECT_EQ(Entries(), std::vector<std::string>{"out.txt"});
}

TEST_F(AtomicFileTest, RefusesAProtectedInputUnderAnyName) {
  const std::string input = dir_ + "/in.g2o";
  Write(input, "VERTEX_SE2 0 0 0 0\n");
  ProtectInputFile(input);
  ASSERT_EQ(::symlink(input.c_str(), (dir_ + "/link.g2o").c_str()), 0);
  ASSERT_EQ(::link(input.c_str(), (dir_ + "/hard.g2o").c_str()), 0);
  for (const std::string& spelling :
       {input, dir_ + "/./in.g2o", dir_ + "/link.g2o", dir_ + "/hard.g2o"}) {
    AtomicFile file;
    const Status s = file.Open(spelling);
    EXPECT_FALSE(s.ok()) << spelling;
    EXPECT_THAT(s.message(), HasSubstr("input of this run")) << spelling;
  }
  EXPECT_EQ(Read(input), "VERTEX_SE2 0 0 0 0\n");
}

TEST_F(AtomicFileTest, RefusesTheSameTargetTwice) {
  AtomicFile first, second;
  ASSERT_TRUE(first.Open(dir_ + "/x").ok());
  const Status s = second.Open(dir_ + "/./x");
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(s.message(), HasSubstr("already an output"));
  first.Abandon();
  EXPECT_TRUE(second.Open(dir_ + "/x").ok());  // Free again once the first is gone.
}

TEST_F(AtomicFileTest, MissingFolderAndFolderTargetFailAtOpen) {
  AtomicFile file;
  Status s = file.Open(dir_ + "/no/such/out.txt");
  EXPECT_THAT(s.message(), HasSubstr("does not exist"));
  s = file.Open(dir_);
  EXPECT_THAT(s.message(), HasSubstr("is a folder"));
  EXPECT_TRUE(Entries().empty());
}

TEST_F(AtomicFileTest, LongestNameIsWritable) {
  const std::string name(NAME_MAX, 'n');
  AtomicFile file;
  ASSERT_TRUE(file.Open(dir_ + "/" + name).ok());
  file.stream() << "x";
  ASSERT_TRUE(file.Commit().ok());
  EXPECT_EQ(Read(dir_ + "/" + name), "x");
}

TEST_F(AtomicFileTest, SpecialFileIsWrittenNotReplaced) {
  AtomicFile file;
  ASSERT_TRUE(file.Open("/dev/null").ok());
  file.stream() << "discarded";
  ASSERT_TRUE(file.Commit().ok());
  struct stat st {};
  ASSERT_EQ(::stat("/dev/null", &st), 0);
  EXPECT_TRUE(S_ISCHR(st.st_mode));
}

TEST_F(AtomicFileTest, FifoWithoutReaderIsAnErrorNotAHang) {
  const std::string fifo = dir_ + "/fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  AtomicFile file;
  const Status s = file.Open(fifo);  // Before any work is done.
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(s.message(), HasSubstr("nothing reads"));
  struct stat st {};
  ASSERT_EQ(::stat(fifo.c_str(), &st), 0);
  EXPECT_TRUE(S_ISFIFO(st.st_mode));  // Still the FIFO.
}

TEST_F(AtomicFileTest, SignalCleanupRemovesOpenTemporaries) {
  AtomicFile file;
  ASSERT_TRUE(file.Open(dir_ + "/out.txt").ok());
  ASSERT_EQ(Entries().size(), 1u);
  RemoveTemporaryFilesNow();
  EXPECT_TRUE(Entries().empty());
}

TEST(FileIdentityTest, SpellingsOfOneFileAreEqual) {
  auto a = IdentifyFile("/tmp/../tmp/fullslam_no_such_file");
  auto b = IdentifyFile("/tmp/fullslam_no_such_file");
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(b.ok());
  EXPECT_TRUE(*a == *b);
  EXPECT_FALSE(IdentifyFile("/no/such/folder/file").ok());
}

}  // namespace
}  // namespace fullslam
