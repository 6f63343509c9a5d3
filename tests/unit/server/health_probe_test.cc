// The readiness probe: real writability (full disk, I/O error, read-only file, missing file,
// another writer's lock), staleness, the gauges, and its thread.
#include "server/store/health_probe.h"

#include <fcntl.h>
#include <linux/fs.h>
#include <sqlite3.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <thread>

#include <gtest/gtest.h>

#include "server/log.h"
#include "server/store/repository.h"
#include "tests/unit/server/faulty_vfs.h"

namespace safetune::store {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;

class HealthProbeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    SetQuietLogging(true);
    dir_ = fs::path(::testing::TempDir()) /
           ("health_probe_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = (dir_ / "t.db").string();
    std::string why;
    db_ = Database::Open({.path = path_, .connections = 2}, &why);
    ASSERT_TRUE(db_) << why;
  }
  void TearDown() override {
    db_.reset();
    fs::remove_all(dir_);
    SetQuietLogging(false);
  }
  std::int64_t Probes() {
    Database::Lease c = db_->Acquire();
    Statement st = c->Prepare("SELECT probes FROM health_probe WHERE id = 1");
    EXPECT_TRUE(st.Step());
    return st.Int(0);
  }
  static HealthProbe::Options Fast() {
    HealthProbe::Options o;
    o.busy_timeout_ms = 0;
    o.min_free_bytes = 0;
    return o;
  }

  testing::FaultyVfs vfs_;  // first: outlives every connection
  fs::path dir_;
  std::string path_;
  std::unique_ptr<Database> db_;
};

TEST_F(HealthProbeTest, NotReadyBeforeTheFirstProbe) {
  HealthProbe probe(*db_, Fast());
  const HealthProbe::Readiness r = probe.Check(std::chrono::steady_clock::now());
  EXPECT_FALSE(r.ready);
  EXPECT_EQ(r.status, ProbeStatus::kNotRun);
  EXPECT_FALSE(r.message.empty());
}

TEST_F(HealthProbeTest, AHealthyFileIsReadyAndTheProbeReallyWrites) {
  HealthProbe probe(*db_, Fast());
  const ProbeSummary s = probe.RunOnce();
  EXPECT_EQ(s.status, ProbeStatus::kReady) << s.BriefReport() << " " << s.detail;
  EXPECT_TRUE(s.gauges_known);
  EXPECT_EQ(s.open_sessions, 0);
  EXPECT_EQ(s.pending_leases, 0);
  EXPECT_GT(s.free_bytes, 0);
  EXPECT_TRUE(probe.Check(s.finished_at).ready);
  probe.RunOnce();
  EXPECT_EQ(Probes(), 2) << "each probe commits one write";
}

TEST_F(HealthProbeTest, AnOldProbeIsNotReady) {
  HealthProbe::Options o = Fast();
  o.stale_after = milliseconds(3000);
  HealthProbe probe(*db_, o);
  const ProbeSummary s = probe.RunOnce();
  ASSERT_TRUE(s.IsReady());
  EXPECT_TRUE(probe.Check(s.finished_at + milliseconds(2999)).ready);
  const HealthProbe::Readiness late = probe.Check(s.finished_at + milliseconds(3001));
  EXPECT_FALSE(late.ready);
  EXPECT_TRUE(late.stale);
  EXPECT_NE(late.message.find("not finished"), std::string::npos) << late.message;
}

TEST_F(HealthProbeTest, AFullDiskIsAStorageFaultAndClears) {
  HealthProbe probe(*db_, Fast());
  vfs_.FailWritesAfter(0, SQLITE_FULL);
  ProbeSummary s = probe.RunOnce();
  EXPECT_EQ(s.status, ProbeStatus::kStorageFault) << s.BriefReport();
  EXPECT_EQ(s.fault, StorageFault::kFull);
  EXPECT_GT(vfs_.failed_writes(), 0);
  EXPECT_TRUE(s.gauges_known) << "reads still work on a full disk";
  const HealthProbe::Readiness r = probe.Check(s.finished_at);
  EXPECT_FALSE(r.ready);
  EXPECT_EQ(r.fault, StorageFault::kFull);
  EXPECT_NE(r.message.find("full"), std::string::npos) << r.message;
  EXPECT_EQ(r.message.find(dir_.string()), std::string::npos) << "no paths for clients";
  EXPECT_NE(s.detail.find("full"), std::string::npos) << "the log gets SQLite's words";
  vfs_.Heal();
  s = probe.RunOnce();
  EXPECT_TRUE(s.IsReady()) << s.BriefReport() << " " << s.detail;
  EXPECT_TRUE(probe.Check(s.finished_at).ready);
}

TEST_F(HealthProbeTest, AnIoErrorIsAStorageFault) {
  HealthProbe probe(*db_, Fast());
  vfs_.FailWritesAfter(0, SQLITE_IOERR_WRITE);
  const ProbeSummary s = probe.RunOnce();
  EXPECT_EQ(s.status, ProbeStatus::kStorageFault) << s.BriefReport();
  EXPECT_EQ(s.fault, StorageFault::kIoError);
}

TEST_F(HealthProbeTest, AFileThatOpensReadOnlyIsAStorageFault) {
  // As after `chmod 0444` for a non-root server, `chattr +i`, or a read-only remount: the pool's
  // connections keep their descriptors, but a fresh open is read-only, and so would a restart be.
  HealthProbe probe(*db_, Fast());
  vfs_.OpenReadOnly(true);
  const ProbeSummary s = probe.RunOnce();
  EXPECT_EQ(s.status, ProbeStatus::kStorageFault) << s.BriefReport() << " " << s.detail;
  EXPECT_EQ(s.fault, StorageFault::kReadOnly);
  EXPECT_NE(probe.Check(s.finished_at).message.find("read-only"), std::string::npos);
  vfs_.Heal();
  EXPECT_TRUE(probe.RunOnce().IsReady());
}

// Sets or clears the immutable attribute (chattr +i); false where that is not permitted.
bool SetImmutable(const std::string& path, bool on) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  int flags = 0;
  bool done = ::ioctl(fd, FS_IOC_GETFLAGS, &flags) == 0;
  if (done) {
    flags = on ? (flags | FS_IMMUTABLE_FL) : (flags & ~FS_IMMUTABLE_FL);
    done = ::ioctl(fd, FS_IOC_SETFLAGS, &flags) == 0;
  }
  ::close(fd);
  return done;
}

TEST_F(HealthProbeTest, AnImmutableFileIsReadOnlyEvenForRoot) {
  HealthProbe probe(*db_, Fast());
  ASSERT_TRUE(probe.RunOnce().IsReady());
  if (!SetImmutable(path_, true)) GTEST_SKIP() << "chattr +i is not permitted here";
  const ProbeSummary s = probe.RunOnce();
  SetImmutable(path_, false);
  EXPECT_EQ(s.status, ProbeStatus::kStorageFault) << s.BriefReport();
  EXPECT_EQ(s.fault, StorageFault::kReadOnly);
  EXPECT_NE(s.detail.find("access("), std::string::npos) << s.detail;
  EXPECT_TRUE(s.gauges_known);
  EXPECT_TRUE(probe.RunOnce().IsReady());
}

TEST_F(HealthProbeTest, AFileOrDirectoryChmodReadOnlyIsAStorageFault) {
  if (::geteuid() == 0) GTEST_SKIP() << "chmod does not bind root (the immutable test covers it)";
  HealthProbe probe(*db_, Fast());
  ASSERT_EQ(::chmod(path_.c_str(), 0444), 0);
  ProbeSummary s = probe.RunOnce();
  ::chmod(path_.c_str(), 0600);
  EXPECT_EQ(s.fault, StorageFault::kReadOnly) << s.BriefReport();
  ASSERT_EQ(::chmod(dir_.c_str(), 0555), 0);
  s = probe.RunOnce();
  ::chmod(dir_.c_str(), 0755);
  EXPECT_EQ(s.fault, StorageFault::kReadOnly) << s.BriefReport();
  EXPECT_TRUE(probe.RunOnce().IsReady());
}

TEST_F(HealthProbeTest, TooLittleFreeSpaceCountsAsFull) {
  HealthProbe::Options o = Fast();
  o.min_free_bytes = std::int64_t{1} << 62;
  HealthProbe probe(*db_, o);
  const ProbeSummary s = probe.RunOnce();
  EXPECT_EQ(s.status, ProbeStatus::kStorageFault);
  EXPECT_EQ(s.fault, StorageFault::kFull);
  EXPECT_NE(s.message.find("nearly full"), std::string::npos) << s.message;
}

TEST_F(HealthProbeTest, AnotherProcesssWriteLockIsBusy) {
  Connection other = Connection::Open(path_);
  Transaction tx(other, TxMode::kImmediate);
  HealthProbe probe(*db_, Fast());
  const ProbeSummary s = probe.RunOnce();
  EXPECT_EQ(s.status, ProbeStatus::kBusy) << s.BriefReport();
  EXPECT_FALSE(probe.Check(s.finished_at).ready);
  EXPECT_EQ(probe.Check(s.finished_at).fault, StorageFault::kNone);
}

TEST_F(HealthProbeTest, ThisProcesssWritersQueueFirstAndTheProbeGivesUp) {
  std::unique_lock<std::mutex> writers(db_->write_mutex());
  HealthProbe probe(*db_, Fast());
  EXPECT_EQ(probe.RunOnce().status, ProbeStatus::kBusy);
  writers.unlock();
  EXPECT_TRUE(probe.RunOnce().IsReady());
}

TEST_F(HealthProbeTest, AVanishedFileCannotBeOpenedAndIsNotRecreated) {
  fs::remove(path_);
  HealthProbe probe(*db_, Fast());
  const ProbeSummary s = probe.RunOnce();
  EXPECT_EQ(s.status, ProbeStatus::kStorageFault) << s.BriefReport() << " " << s.detail;
  EXPECT_EQ(s.fault, StorageFault::kCantOpen);
  EXPECT_FALSE(fs::exists(path_)) << "the probe must not create an empty database";
}

TEST_F(HealthProbeTest, ADamagedFileStaysNotReadyUntilRestart) {
  HealthProbe probe(*db_, Fast());
  probe.ReportFault(StorageFault::kCorrupt);
  const ProbeSummary s = probe.RunOnce();
  EXPECT_TRUE(s.IsReady()) << "the probe's own write does not read the damaged pages";
  const HealthProbe::Readiness r = probe.Check(s.finished_at);
  EXPECT_FALSE(r.ready);
  EXPECT_EQ(r.fault, StorageFault::kCorrupt);
  EXPECT_NE(r.message.find("backup"), std::string::npos) << r.message;
}

TEST_F(HealthProbeTest, GaugesCountOpenSessionsAndLiveLeases) {
  {
    Database::Lease c = db_->Acquire();
    const std::int64_t pid = UpsertPrincipal(*c, "alice", "2026-01-01T00:00:00.000Z").id;
    for (const char* id : {"ses_a", "ses_b"}) {
      SessionRow row;
      row.id = id;
      row.principal_id = pid;
      row.model_type = "admets";
      row.subject_id = "r";
      row.space_json = "{}";
      row.safety_json = "{}";
      row.state = "active";
      row.create_sha256 = std::vector<unsigned char>(32, 0);
      row.created_at = row.updated_at = "2026-01-01T00:00:00.000Z";
      InsertSession(*c, row);
    }
    ArchiveSession(*c, "ses_b", "2026-01-01T00:00:00.000Z");
  }
  HealthProbe probe(*db_, Fast());
  const ProbeSummary s = probe.RunOnce();
  EXPECT_EQ(s.open_sessions, 1);
  EXPECT_EQ(s.pending_leases, 0);
}

TEST_F(HealthProbeTest, StartProbesAtOnceAndStopJoins) {
  HealthProbe probe(*db_, Fast());
  probe.Start();
  EXPECT_TRUE(probe.Latest().IsReady()) << "Start() runs the first probe before returning";
  probe.Stop();
  probe.Stop();  // idempotent
  const std::int64_t after_stop = Probes();
  EXPECT_GE(after_stop, 1);
}

TEST_F(HealthProbeTest, AReportedFaultWakesTheThreadLongBeforeTheInterval) {
  HealthProbe::Options o = Fast();
  o.interval = std::chrono::seconds(60);
  o.stale_after = std::chrono::seconds(120);
  HealthProbe probe(*db_, o);
  probe.Start();
  ASSERT_TRUE(probe.Latest().IsReady());
  vfs_.FailWritesAfter(0, SQLITE_FULL);
  probe.ReportFault(StorageFault::kFull);
  // Bounded wait for the early probe (the interval alone would take a minute).
  for (int i = 0; i < 1000 && probe.Latest().fault != StorageFault::kFull; ++i) {
    std::this_thread::sleep_for(milliseconds(10));
  }
  EXPECT_EQ(probe.Latest().fault, StorageFault::kFull);
  probe.Stop();
}

TEST(HealthProbeOptions, IsValidNamesTheField) {
  std::string why;
  HealthProbe::Options o;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.interval = milliseconds(1);
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("interval"), std::string::npos);
  o = {};
  o.stale_after = o.interval;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("stale_after"), std::string::npos);
  o = {};
  o.min_free_bytes = -1;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("min_free_bytes"), std::string::npos);
}

}  // namespace
}  // namespace safetune::store
