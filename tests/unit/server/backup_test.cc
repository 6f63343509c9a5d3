// Backup and restore of the database file (server/store/backup.h).
#include "server/store/backup.h"

#include <sys/stat.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "server/store/database.h"
#include "server/store/migrations.h"
#include "server/store/repository.h"

namespace safetune::store {
namespace {

namespace fs = std::filesystem;

class BackupTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fs::path(::testing::TempDir()) /
        ("backup_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    live_ = Path("live.db");
    backup_ = Path("backup.db");
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  static std::unique_ptr<Database> OpenDb(const std::string& path) {
    std::string why;
    auto db = Database::Open({.path = path, .connections = 2}, &why);
    EXPECT_TRUE(db) << why;
    return db;
  }
  static void AddPrincipals(Database& db, int n, const std::string& prefix) {
    Database::Lease c = db.Acquire();
    WriteTransaction tx(c);
    for (int i = 0; i < n; ++i) UpsertPrincipal(*c, prefix + std::to_string(i), "t");
    tx.Commit();
  }
  static std::int64_t Principals(const std::string& path) {
    Connection c = Connection::Open(path, {.read_only = true});
    Statement st = c.Prepare("SELECT count(*) FROM principals");
    st.Step();
    return st.Int(0);
  }
  static unsigned Mode(const std::string& path) {
    struct stat st {};
    EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
    return st.st_mode & 0777;
  }
  std::vector<std::string> Files() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_))
      names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  }
  static void WriteGarbage(const std::string& path) {
    std::ofstream out(path, std::ios::binary);
    for (int i = 0; i < 8192; ++i) out.put(static_cast<char>(i * 37));
  }

  fs::path dir_;
  std::string live_;
  std::string backup_;
};

TEST_F(BackupTest, ABackupOfALiveDatabaseHasEveryCommitEvenThoseStillInTheWal) {
  auto db = OpenDb(live_);
  AddPrincipals(*db, 50, "p");
  // The server is running: its commits sit in the -wal file, so copying the main file alone
  // would miss them.
  ASSERT_GT(fs::file_size(live_ + "-wal"), 0u);
  // And a writer is in the middle of a transaction that must not be in the copy.
  Database::Lease writer = db->Acquire();
  Transaction open_tx(*writer, TxMode::kImmediate);
  UpsertPrincipal(*writer, "uncommitted", "t");

  const BackupSummary s = BackupDatabase({.source = live_, .destination = backup_});
  ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  EXPECT_EQ(s.schema_version, EmbeddedMigrations().back().version);
  EXPECT_GT(s.pages, 0);
  EXPECT_EQ(Principals(backup_), 50);
  EXPECT_EQ(Mode(backup_), 0600u);
  EXPECT_FALSE(fs::exists(backup_ + "-wal")) << "a backup is one self-contained file";
  Connection b = Connection::Open(backup_, {.read_only = true});
  Statement mode = b.Prepare("PRAGMA journal_mode");
  mode.Step();
  EXPECT_EQ(mode.Text(0), "delete");
}

TEST_F(BackupTest, AnExistingDestinationIsReplacedOnlyWithOverwrite) {
  auto db = OpenDb(live_);
  AddPrincipals(*db, 3, "p");
  { std::ofstream(backup_) << "keep me"; }
  BackupSummary s = BackupDatabase({.source = live_, .destination = backup_});
  EXPECT_EQ(s.status, BackupStatus::kExists) << s.BriefReport();
  EXPECT_NE(s.message.find("--force"), std::string::npos);
  std::string content;
  std::getline(std::ifstream(backup_), content);
  EXPECT_EQ(content, "keep me");
  s = BackupDatabase({.source = live_, .destination = backup_, .overwrite = true});
  ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  EXPECT_EQ(Principals(backup_), 3);
  EXPECT_EQ(Mode(backup_), 0600u);
  EXPECT_EQ(Files(),
            (std::vector<std::string>{"backup.db", "live.db", "live.db-shm", "live.db-wal"}))
      << "no temporary file is left behind";
}

TEST_F(BackupTest, AMissingSourceIsReportedAndNotCreated) {
  const BackupSummary s = BackupDatabase({.source = live_, .destination = backup_});
  EXPECT_EQ(s.status, BackupStatus::kNotFound);
  EXPECT_FALSE(fs::exists(live_));
  EXPECT_FALSE(fs::exists(backup_));
}

TEST_F(BackupTest, RestoreReplacesTheDatabaseWithTheBackupAtomically) {
  {
    auto db = OpenDb(live_);
    AddPrincipals(*db, 5, "p");
    ASSERT_TRUE(BackupDatabase({.source = live_, .destination = backup_}).IsUsable());
    AddPrincipals(*db, 7, "after");
  }
  // The old database's WAL must not be replayed onto the restored file: leave it a WAL with
  // commits in it, as a server killed with -9 would.
  {
    auto db = OpenDb(live_);
    AddPrincipals(*db, 2, "late");
    fs::copy_file(live_ + "-wal", Path("saved-wal"));
  }
  fs::rename(Path("saved-wal"), live_ + "-wal");
  EXPECT_EQ(Principals(live_), 14);

  const BackupSummary s = RestoreDatabase({.backup = backup_, .target = live_, .overwrite = true});
  ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  EXPECT_EQ(Principals(live_), 5);
  EXPECT_EQ(Mode(live_), 0600u);
  auto db = OpenDb(live_);
  ASSERT_TRUE(db);
  Database::Lease c = db->Acquire();
  Statement mode = c->Prepare("PRAGMA journal_mode");
  mode.Step();
  EXPECT_EQ(mode.Text(0), "wal");
  Statement check = c->Prepare("PRAGMA integrity_check");
  check.Step();
  EXPECT_EQ(check.Text(0), "ok");
}

TEST_F(BackupTest, RestoreIntoANewFileLeavesNoTemporaryFiles) {
  {
    auto db = OpenDb(live_);
    AddPrincipals(*db, 4, "p");
  }
  ASSERT_TRUE(BackupDatabase({.source = live_, .destination = backup_}).IsUsable());
  const std::string fresh = Path("fresh.db");
  const BackupSummary s = RestoreDatabase({.backup = backup_, .target = fresh});
  ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  EXPECT_EQ(Files(), (std::vector<std::string>{"backup.db", "fresh.db", "live.db"}));
  EXPECT_EQ(Principals(fresh), 4);
  EXPECT_EQ(Mode(fresh), 0600u);
}

TEST_F(BackupTest, RestoreRefusesATargetInUse) {
  auto db = OpenDb(live_);
  AddPrincipals(*db, 3, "p");
  ASSERT_TRUE(BackupDatabase({.source = live_, .destination = backup_}).IsUsable());
  AddPrincipals(*db, 3, "q");
  const BackupSummary s = RestoreDatabase({.backup = backup_, .target = live_, .overwrite = true});
  EXPECT_EQ(s.status, BackupStatus::kInUse) << s.BriefReport();
  EXPECT_NE(s.message.find("stop the server"), std::string::npos) << s.message;
  EXPECT_EQ(Principals(live_), 6) << "untouched";
  Database::Lease c = db->Acquire();
  WriteTransaction tx(c);  // and the server can still write
  UpsertPrincipal(*c, "still-writable", "t");
  tx.Commit();
}

TEST_F(BackupTest, RestoreRefusesAnExistingTargetWithoutOverwrite) {
  {
    auto db = OpenDb(live_);
    AddPrincipals(*db, 1, "p");
  }
  ASSERT_TRUE(BackupDatabase({.source = live_, .destination = backup_}).IsUsable());
  const BackupSummary s = RestoreDatabase({.backup = backup_, .target = live_});
  EXPECT_EQ(s.status, BackupStatus::kExists) << s.BriefReport();
}

TEST_F(BackupTest, RestoreRefusesABackupNewerThanTheBinary) {
  {
    Connection c = Connection::Open(backup_);
    c.Exec("CREATE TABLE t(x); PRAGMA user_version = 999;");
  }
  const BackupSummary s = RestoreDatabase({.backup = backup_, .target = live_});
  EXPECT_EQ(s.status, BackupStatus::kNewerSchema) << s.BriefReport();
  EXPECT_NE(s.message.find("newer"), std::string::npos);
  EXPECT_FALSE(fs::exists(live_));
}

TEST_F(BackupTest, RestoreRefusesAFileThatIsNoSafetuneDatabase) {
  WriteGarbage(backup_);
  BackupSummary s = RestoreDatabase({.backup = backup_, .target = live_});
  EXPECT_EQ(s.status, BackupStatus::kDamaged) << s.BriefReport();
  fs::remove(backup_);
  {
    Connection c = Connection::Open(backup_);
    c.Exec("CREATE TABLE t(x)");
  }
  s = RestoreDatabase({.backup = backup_, .target = live_});
  EXPECT_EQ(s.status, BackupStatus::kNotSafetune) << s.BriefReport();
  EXPECT_FALSE(fs::exists(live_));
}

TEST_F(BackupTest, RestoreReplacesADamagedTarget) {
  {
    auto db = OpenDb(live_);
    AddPrincipals(*db, 2, "p");
  }
  ASSERT_TRUE(BackupDatabase({.source = live_, .destination = backup_}).IsUsable());
  WriteGarbage(live_);
  const BackupSummary s = RestoreDatabase({.backup = backup_, .target = live_, .overwrite = true});
  ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  EXPECT_EQ(Principals(live_), 2);
}

}  // namespace
}  // namespace safetune::store
