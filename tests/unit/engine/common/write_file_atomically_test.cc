// WriteFileAtomically: the whole new content or the old file, the mode whatever the umask, no
// temporary left behind on success or failure.
#include "engine/common/write_file_atomically.h"

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "tests/testing/temp_dir.h"

namespace safetune {
namespace {

namespace fs = std::filesystem;

class WriteFileAtomicallyTest : public ::testing::Test {
 protected:
  static std::string Read(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  // Every entry of the directory but `keep`: a left-over temporary shows up here.
  std::vector<std::string> Others(const std::string& keep) const {
    std::vector<std::string> names;
    for (const fs::directory_entry& e : fs::directory_iterator(dir_)) {
      if (e.path().filename() != keep) names.push_back(e.path().filename().string());
    }
    return names;
  }
  const fixtures::TempDir tmp_{"atomic"};
  const fs::path& dir_ = tmp_.path();
};

TEST_F(WriteFileAtomicallyTest, ReplacesTheWholeFileAndLeavesNoTemporary) {
  const fs::path file = dir_ / "artifact.json";
  std::string why;
  ASSERT_TRUE(WriteFileAtomically(file, std::string(100000, 'a'), &why)) << why;
  ASSERT_TRUE(WriteFileAtomically(file, "short\n", &why)) << why;
  EXPECT_EQ(Read(file), "short\n");
  EXPECT_TRUE(Others("artifact.json").empty());
}

TEST_F(WriteFileAtomicallyTest, SetsTheModeWhateverTheUmask) {
  const mode_t old_umask = ::umask(0);  // a umask that would leave the file world-writable
  const fs::path secret = dir_ / "token";
  std::string why;
  const bool ok = WriteFileAtomically(secret, "st_x\n", &why, {.mode = 0600});
  const bool ok_default = WriteFileAtomically(dir_ / "artifact", "{}", &why);
  ::umask(old_umask);
  ASSERT_TRUE(ok && ok_default) << why;
  struct stat st {};
  ASSERT_EQ(::stat(secret.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  ASSERT_EQ(::stat((dir_ / "artifact").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0644u);
}

TEST_F(WriteFileAtomicallyTest, ReplacesASymlinkInsteadOfFollowingIt) {
  const fs::path victim = dir_ / "victim";
  std::ofstream(victim) << "keep";
  fs::create_symlink(victim, dir_ / "link");
  std::string why;
  ASSERT_TRUE(WriteFileAtomically(dir_ / "link", "new", &why)) << why;
  EXPECT_EQ(Read(victim), "keep");
  EXPECT_FALSE(fs::is_symlink(dir_ / "link"));
  EXPECT_EQ(Read(dir_ / "link"), "new");
}

TEST_F(WriteFileAtomicallyTest, AFailedWriteNamesTheFileAndKeepsTheOld) {
  const fs::path file = dir_ / "missing_dir" / "artifact.json";
  std::string why;
  EXPECT_FALSE(WriteFileAtomically(file, "x", &why));
  EXPECT_NE(why.find(file.string()), std::string::npos) << why;
  EXPECT_FALSE(WriteFileAtomically(file, "x", nullptr));  // a null why is allowed

  // A target that is a directory: the rename fails, the temporary is removed.
  fs::create_directories(dir_ / "occupied");
  EXPECT_FALSE(WriteFileAtomically(dir_ / "occupied", "x", &why));
  EXPECT_NE(why.find("rename"), std::string::npos) << why;
  EXPECT_EQ(Others("occupied"), std::vector<std::string>());
}

TEST_F(WriteFileAtomicallyTest, AStreamWriterThatFailsWritesNothing) {
  const fs::path file = dir_ / "ckpt";
  std::string why;
  ASSERT_TRUE(WriteFileAtomically(
      file, [](std::ostream& out) { return static_cast<bool>(out << "v1"); }, &why))
      << why;
  EXPECT_FALSE(WriteFileAtomically(
      file,
      [](std::ostream& out) {
        out << "half";
        return false;
      },
      &why));
  EXPECT_NE(why.find(file.string()), std::string::npos) << why;
  EXPECT_EQ(Read(file), "v1");
  EXPECT_TRUE(Others("ckpt").empty());
}

}  // namespace
}  // namespace safetune
