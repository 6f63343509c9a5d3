#include <sqlite3.h>
#include <sys/stat.h>

#include <filesystem>

#include <gtest/gtest.h>

#include "server/store/database.h"
#include "server/store/dialect.h"
#include "server/store/migrations.h"
#include "server/store/repository.h"
#include "server/store/sql.h"
#include "tests/unit/server/test_postgres.h"

namespace safetune::store {
namespace {

TEST(Migrations, AllApplyInOrderToAnEmptyDatabase) {
  Connection db = Connection::Open(":memory:");
  const MigrationSummary s = ApplyMigrations(db);
  ASSERT_EQ(s.status, MigrationStatus::kApplied) << s.BriefReport();
  EXPECT_EQ(s.from_version, 0);
  EXPECT_EQ(s.to_version, EmbeddedMigrations().back().version);
  EXPECT_EQ(db.UserVersion(), EmbeddedMigrations().back().version);
  for (const char* table :
       {"principals", "tokens", "sessions", "observations", "suggestions", "audit_log"}) {
    Statement st = db.Prepare("SELECT count(*) FROM sqlite_schema WHERE type='table' AND name=?1");
    st.Bind(1, table);
    ASSERT_TRUE(st.Step());
    EXPECT_EQ(st.Int(0), 1) << table;
  }
  const MigrationSummary again = ApplyMigrations(db);
  EXPECT_EQ(again.status, MigrationStatus::kUpToDate);
}

TEST(Migrations, VersionsAreContiguousFromOne) {
  int expected = 1;
  for (const Migration& m : EmbeddedMigrations()) EXPECT_EQ(m.version, expected++) << m.name;
}

TEST(Migrations, RefusesADatabaseNewerThanTheBinary) {
  Connection db = Connection::Open(":memory:");
  db.Exec("PRAGMA user_version = 999");
  const MigrationSummary s = ApplyMigrations(db);
  EXPECT_EQ(s.status, MigrationStatus::kDatabaseNewer);
  EXPECT_FALSE(s.IsUsable());
  EXPECT_NE(s.message.find("newer"), std::string::npos);
  EXPECT_EQ(db.UserVersion(), 999);
}

TEST(Migrations, AFailingMigrationRollsBackWithItsVersionBump) {
  Connection db = Connection::Open(":memory:");
  const std::vector<Migration> migrations = {
      {1, "0001_ok", "CREATE TABLE a(x INTEGER) STRICT;"},
      {2, "0002_broken", "CREATE TABLE b(x INTEGER) STRICT; INSERT INTO nowhere VALUES (1);"}};
  const MigrationSummary s = ApplyMigrations(db, migrations);
  EXPECT_EQ(s.status, MigrationStatus::kFailed);
  EXPECT_EQ(db.UserVersion(), 1);
  Statement st = db.Prepare("SELECT count(*) FROM sqlite_schema WHERE name = 'b'");
  st.Step();
  EXPECT_EQ(st.Int(0), 0) << "table b must have been rolled back with migration 2";
}

// The repository tests run on both backends (SQLite in memory, the test PostgreSQL).
class RepositoryTest : public testing::BackendTest {
 protected:
  void SetUp() override {
    testing::BackendTest::SetUp();
    if (IsSkipped() || HasFatalFailure()) return;
    conn_.emplace(Connection::Open(target()));
    const MigrationSummary s = ApplyMigrations(*conn_);
    ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  }
  Connection& migrated() { return *conn_; }

 private:
  std::optional<Connection> conn_;
};
INSTANTIATE_TEST_SUITE_P(Backends, RepositoryTest, testing::BothBackends(), testing::BackendName);

TEST_P(RepositoryTest, TransactionRollsBackUnlessCommitted) {
  Connection& db = migrated();
  {
    Transaction tx(db, TxMode::kImmediate);
    UpsertPrincipal(db, "alice", "t0");
  }
  Statement st = db.Prepare("SELECT count(*) FROM principals");
  st.Step();
  EXPECT_EQ(st.Int(0), 0);
  {
    Transaction tx(db, TxMode::kImmediate);
    UpsertPrincipal(db, "alice", "t0");
    tx.Commit();
  }
  st.Reset();
  st.Step();
  EXPECT_EQ(st.Int(0), 1);
}

SessionRow MakeSession(std::int64_t principal, const std::string& id) {
  SessionRow r;
  r.id = id;
  r.principal_id = principal;
  r.model_type = "admets";
  r.subject_id = "rat1";
  r.space_json = R"({"amplitude":{"max":4.0,"min":0.0,"step":0.05}})";
  r.safety_json = R"({"epsilon":0.05,"hard_max":4.0,"max_step":1.0,"threshold":0.0})";
  r.state = "active";
  r.create_sha256 = Blob(32, 7);
  r.created_at = r.updated_at = "t0";
  return r;
}

TEST_P(RepositoryTest, ObservationsGetSequenceNumbersAndUniqueIdempotencyKeys) {
  Connection& db = migrated();
  const PrincipalRow p = UpsertPrincipal(db, "alice", "t0");
  InsertSession(db, MakeSession(p.id, "ses_1"));
  ObservationRow o;
  o.session_id = "ses_1";
  o.setting_json = R"({"amplitude":0.5})";
  o.outcome_json = R"({"ds":0.2})";
  o.status = "completed";
  o.idempotency_key = "k";
  o.request_sha256 = Blob(32, 1);
  o.id = "obs_1";
  EXPECT_EQ(InsertObservation(db, o, "t1").seq, 1);
  o.id = "obs_2";
  try {
    Transaction tx(db, TxMode::kImmediate);
    InsertObservation(db, o, "t2");
    tx.Commit();
    FAIL() << "a repeated idempotency key must violate the UNIQUE constraint";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.IsUnique()) << e.what();
  }
  o.idempotency_key = std::nullopt;
  EXPECT_EQ(InsertObservation(db, o, "t3").seq, 2)
      << "the failed insert's count bump must have been rolled back with it";
  auto found = FindObservationByKey(db, "ses_1", "k");
  ASSERT_TRUE(found);
  EXPECT_EQ(found->id, "obs_1");
  EXPECT_EQ(ListObservations(db, "ses_1", 0, 10).size(), 2u);
}

TEST_P(RepositoryTest, SessionsAreVisibleOnlyToTheirPrincipal) {
  Connection& db = migrated();
  const PrincipalRow a = UpsertPrincipal(db, "alice", "t0");
  const PrincipalRow b = UpsertPrincipal(db, "bob", "t0");
  InsertSession(db, MakeSession(a.id, "ses_a"));
  EXPECT_TRUE(FindSession(db, a.id, "ses_a"));
  EXPECT_FALSE(FindSession(db, b.id, "ses_a"));
  EXPECT_TRUE(ListSessions(db, b.id, std::nullopt, 0, 10).empty());
  EXPECT_EQ(ListSessions(db, a.id, std::string("rat1"), 0, 10).size(), 1u);
  EXPECT_TRUE(ListSessions(db, a.id, std::string("rat2"), 0, 10).empty());
}

TEST_P(RepositoryTest, AuditLogIsAppendOnly) {
  Connection& db = migrated();
  AppendAudit(
      db, {std::nullopt, "test.action", std::string("r"), std::string("req1"), std::nullopt}, "t0");
  EXPECT_EQ(ListAudit(db, 10).size(), 1u);
  EXPECT_THROW(db.Exec("UPDATE audit_log SET action = 'x'"), StoreError);
  EXPECT_THROW(db.Exec("DELETE FROM audit_log"), StoreError);
  EXPECT_EQ(ListAudit(db, 10).at(0).action, "test.action");
}

// A session's trail: its own rows (resource = the session) and its observations' and
// suggestions' (detail.session_id), oldest first and paged by id; never another session's rows,
// token rows or list reads without a session.
TEST_P(RepositoryTest, SessionAuditHoldsTheSessionsRowsOnlyInOrderAndPages) {
  Connection& db = migrated();
  const PrincipalRow alice = UpsertPrincipal(db, "alice", "t0");
  InsertSession(db, MakeSession(alice.id, "ses_1"));
  InsertSession(db, MakeSession(alice.id, "ses_2"));
  const auto add = [&](const std::string& action, std::optional<std::string> resource,
                       std::optional<std::string> detail) {
    AppendAudit(
        db,
        {alice.id, action, std::move(resource), std::string("req-") + action, std::move(detail)},
        "t1");
  };
  add("session.create", "ses_1", R"({"model_type":"admets","subject_id":"rat1"})");  // id 1
  add("session.create", "ses_2", std::nullopt);                                      // 2
  add("observation.create", "obs_a", R"({"session_id":"ses_1","seq":1})");           // 3
  add("observation.create", "obs_b", R"({"session_id":"ses_2","seq":1})");           // 4
  add("token.create", "token:abc", R"({"scope":"admin"})");                          // 5
  add("sessions.list", std::nullopt, R"({"query":{"subject":"ses_1"}})");            // 6
  add("suggestion.read", "sug_x", R"({"session_id":"ses_1"})");                      // 7
  add("session.patch", "ses_1", R"({"before":{},"after":{}})");                      // 8
  AppendAudit(db,
              {std::nullopt, "session.archive", std::string("ses_1"), std::nullopt, std::nullopt},
              "t2");  // 9

  const std::vector<AuditRow> all = ListSessionAudit(db, "ses_1", 0, 100);
  std::vector<std::int64_t> ids;
  for (const AuditRow& r : all) ids.push_back(r.id);
  EXPECT_EQ(ids, (std::vector<std::int64_t>{1, 3, 7, 8, 9}));
  ASSERT_EQ(all.size(), 5u);
  EXPECT_EQ(all[0].action, "session.create");
  EXPECT_EQ(all[0].principal_name, "alice");
  EXPECT_EQ(all[0].request_id, "req-session.create");
  EXPECT_EQ(all[0].detail_json, R"({"model_type":"admets","subject_id":"rat1"})");
  EXPECT_EQ(all[1].resource, "obs_a");
  EXPECT_FALSE(all[4].principal_id);
  EXPECT_FALSE(all[4].principal_name);
  EXPECT_FALSE(all[4].detail_json);

  const std::vector<AuditRow> first = ListSessionAudit(db, "ses_1", 0, 2);
  ASSERT_EQ(first.size(), 2u);
  EXPECT_EQ(first[1].id, 3);
  const std::vector<AuditRow> rest = ListSessionAudit(db, "ses_1", first[1].id, 100);
  ASSERT_EQ(rest.size(), 3u);
  EXPECT_EQ(rest[0].id, 7);
  EXPECT_TRUE(ListSessionAudit(db, "ses_1", 9, 100).empty());
  EXPECT_EQ(ListSessionAudit(db, "ses_2", 0, 100).size(), 2u);
  std::vector<std::int64_t> changes;
  for (const AuditRow& r : ListSessionAudit(db, "ses_1", 0, 100, /*changes_only=*/true)) {
    changes.push_back(r.id);
  }
  EXPECT_EQ(changes, (std::vector<std::int64_t>{1, 3, 8, 9})) << "without suggestion.read";
  EXPECT_TRUE(ListSessionAudit(db, "ses_none", 0, 100).empty());
  EXPECT_EQ(ListAudit(db, 100).size(), 9u);
  // One index range, not a scan of the whole log (which grows by a row per read): the query's
  // expression is the index's (dialect.h SqlJsonField, migration 0006 of each dialect).
  const std::string query = "SELECT a.id FROM audit_log a WHERE coalesce(" +
                            SqlJsonField(db.dialect(), "a.detail", "session_id") +
                            ", a.resource) = 'ses_1' AND a.id > 0 ORDER BY a.id LIMIT 10";
  std::string steps;
  if (db.dialect() == Dialect::kSqlite) {
    Statement plan = db.Prepare("EXPLAIN QUERY PLAN " + query);
    while (plan.Step()) steps += plan.Text(3) + "\n";
    EXPECT_NE(steps.find("USING INDEX audit_log_session"), std::string::npos) << steps;
    EXPECT_EQ(steps.find("SCAN a\n"), std::string::npos) << steps;
  } else {
    // Nine rows: the planner would scan them; without sequential scans it must find the index.
    db.Exec("SET enable_seqscan = off");
    Statement plan = db.Prepare("EXPLAIN " + query);
    while (plan.Step()) steps += plan.Text(0) + "\n";
    EXPECT_NE(steps.find("audit_log_session"), std::string::npos) << steps;
  }
  EXPECT_EQ(ListAudit(db, 100).at(4).detail_json, R"({"scope":"admin"})");
}

TEST_P(RepositoryTest, ForeignKeysAreEnforced) {
  Connection& db = migrated();
  ObservationRow o;
  o.id = "obs_x";
  o.session_id = "no_such_session";
  o.setting_json = "{}";
  o.status = "failed";
  o.request_sha256 = Blob(32, 0);
  EXPECT_THROW(InsertObservation(db, o, "t"), StoreError);
  EXPECT_THROW(InsertSession(db, MakeSession(12345, "ses_orphan")), StoreError);
}

TEST(Database, FileDatabaseUsesWalAndFullSync) {
  const std::string path = ::testing::TempDir() + "/store_test_wal.db";
  std::remove(path.c_str());
  std::string why;
  auto db = Database::Open({.path = path, .connections = 2}, &why);
  ASSERT_TRUE(db) << why;
  Database::Lease conn = db->Acquire();
  Statement mode = conn->Prepare("PRAGMA journal_mode");
  mode.Step();
  EXPECT_EQ(mode.Text(0), "wal");
  Statement sync = conn->Prepare("PRAGMA synchronous");
  sync.Step();
  EXPECT_EQ(sync.Int(0), 2) << "FULL";
  Statement fk = conn->Prepare("PRAGMA foreign_keys");
  fk.Step();
  EXPECT_EQ(fk.Int(0), 1);
}

TEST(Database, OpenRefusesANewerFileAndNamesTheProblem) {
  const std::string path = ::testing::TempDir() + "/store_test_newer.db";
  std::remove(path.c_str());
  {
    Connection c = Connection::Open(path);
    c.Exec("PRAGMA user_version = 999");
  }
  std::string why;
  EXPECT_FALSE(Database::Open({.path = path}, &why));
  EXPECT_NE(why.find("newer"), std::string::npos) << why;
}

TEST(Database, FilesAreCreatedPrivateWhateverTheUmask) {
  // Patient data: the database, its WAL and its shared-memory index are 0600 even under the
  // usual umask 022 (SQLite gives -wal and -shm the main file's mode).
  const std::string path = ::testing::TempDir() + "/store_test_private.db";
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
  const mode_t old = ::umask(022);
  {
    std::string why;
    auto db = Database::Open({.path = path, .connections = 2}, &why);
    ASSERT_TRUE(db) << why;
    for (const char* suffix : {"", "-wal", "-shm"}) {
      struct stat st {};
      ASSERT_EQ(::stat((path + suffix).c_str(), &st), 0) << suffix;
      EXPECT_EQ(st.st_mode & 0777, 0600u) << path << suffix;
    }
  }
  ::umask(old);
  // An existing file keeps the mode its operator gave it.
  ASSERT_EQ(::chmod(path.c_str(), 0640), 0);
  Connection::Open(path);
  struct stat st {};
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0640u);
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
}

TEST(Connection, OpenWithoutCreateDoesNotCreateTheFile) {
  const std::string path = ::testing::TempDir() + "/store_test_nocreate.db";
  std::remove(path.c_str());
  try {
    Connection::Open(path, {.create = false});
    ADD_FAILURE() << "opened a missing file";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.IsCantOpen()) << e.code() << " " << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(StoreError, StorageFaultsAreToldApartFromBugsAndContention) {
  EXPECT_EQ(StoreError(SQLITE_FULL, "").Fault(), StorageFault::kFull);
  EXPECT_TRUE(StoreError(SQLITE_FULL, "").IsFull());
  for (int code : {SQLITE_READONLY, SQLITE_READONLY_DBMOVED, SQLITE_READONLY_DIRECTORY,
                   SQLITE_READONLY_RECOVERY, SQLITE_READONLY_CANTLOCK}) {
    EXPECT_TRUE(StoreError(code, "").IsReadOnly()) << code;
    EXPECT_EQ(StoreError(code, "").Fault(), StorageFault::kReadOnly) << code;
  }
  for (int code : {SQLITE_IOERR, SQLITE_IOERR_WRITE, SQLITE_IOERR_FSYNC, SQLITE_IOERR_SHORT_READ}) {
    EXPECT_TRUE(StoreError(code, "").IsIoError()) << code;
    EXPECT_EQ(StoreError(code, "").Fault(), StorageFault::kIoError) << code;
  }
  EXPECT_EQ(StoreError(SQLITE_CANTOPEN, "").Fault(), StorageFault::kCantOpen);
  EXPECT_TRUE(StoreError(SQLITE_CANTOPEN_ISDIR, "").IsCantOpen());
  EXPECT_EQ(StoreError(SQLITE_CORRUPT, "").Fault(), StorageFault::kCorrupt);
  EXPECT_TRUE(StoreError(SQLITE_CORRUPT_INDEX, "").IsCorrupt());
  EXPECT_TRUE(StoreError(SQLITE_NOTADB, "").IsCorrupt());
  // Not storage faults: contention has its own 503, constraints and bugs are not the disk's.
  for (int code : {SQLITE_BUSY, SQLITE_LOCKED, SQLITE_CONSTRAINT_UNIQUE, SQLITE_ERROR,
                   SQLITE_MISUSE, SQLITE_NOMEM, 0}) {
    EXPECT_EQ(StoreError(code, "").Fault(), StorageFault::kNone) << code;
  }
  EXPECT_TRUE(StoreError(SQLITE_BUSY, "").IsBusy());
  EXPECT_FALSE(StoreError(SQLITE_BUSY, "").IsFull());
  for (StorageFault f : {StorageFault::kFull, StorageFault::kReadOnly, StorageFault::kIoError,
                         StorageFault::kCantOpen, StorageFault::kCorrupt}) {
    EXPECT_STRNE(ToString(f), "unknown");
    EXPECT_EQ(std::string(StorageFaultMessage(f)).find(".db"), std::string::npos) << "no paths";
  }
}
}  // namespace
}  // namespace safetune::store

namespace safetune::store {
namespace {

TEST(WriteTransaction, HoldsTheProcessWriteMutexAndRollsBackUnlessCommitted) {
  std::string why;
  auto db = Database::Open({.path = ":memory:"}, &why);
  ASSERT_TRUE(db) << why;
  Database::Lease conn = db->Acquire();
  {
    WriteTransaction tx(conn);
    EXPECT_FALSE(db->write_mutex().try_lock()) << "writers queue on the mutex while a tx is open";
    UpsertPrincipal(*conn, "alice", "t0");
  }
  ASSERT_TRUE(db->write_mutex().try_lock());
  db->write_mutex().unlock();
  Statement st = conn->Prepare("SELECT count(*) FROM principals");
  st.Step();
  EXPECT_EQ(st.Int(0), 0);
  {
    WriteTransaction tx(conn);
    UpsertPrincipal(*conn, "alice", "t0");
    tx.Commit();
  }
  st.Reset();
  st.Step();
  EXPECT_EQ(st.Int(0), 1);
}

}  // namespace
}  // namespace safetune::store
