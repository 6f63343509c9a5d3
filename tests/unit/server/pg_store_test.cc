// The PostgreSQL backend of server/store against a real server (test_postgres.h): its schema is
// the SQLite one's, its driver keeps the values and errors the repositories rely on, and the
// machinery around the repositories (Database, migrations, group commit, the health probe) works
// on it. The repository tests themselves run on both backends (store_test.cc RepositoryTest).
#include <sqlite3.h>

#include <algorithm>
#include <map>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "server/store/backup.h"
#include "server/store/database.h"
#include "server/store/group_commit.h"
#include "server/store/health_probe.h"
#include "server/store/migrations.h"
#include "server/store/repository.h"
#include "server/store/sql.h"
#include "tests/unit/server/test_postgres.h"

namespace safetune::store {
namespace {

using safetune::testing::PostgresTest;

TEST(Migrations, BothDialectsHoldOneSchemaHistory) {
  const std::vector<Migration>& sqlite = EmbeddedMigrations(Dialect::kSqlite);
  const std::vector<Migration>& pg = EmbeddedMigrations(Dialect::kPostgres);
  ASSERT_EQ(sqlite.size(), pg.size()) << "every migration exists in both dialects";
  for (std::size_t i = 0; i < sqlite.size(); ++i) {
    EXPECT_EQ(sqlite[i].version, pg[i].version);
    EXPECT_STREQ(sqlite[i].name, pg[i].name);
  }
}

TEST(Connection, APostgresUrlIsNotAFileName) {
  EXPECT_TRUE(IsPostgresUrl("postgresql://u@host/db"));
  EXPECT_TRUE(IsPostgresUrl("postgres:///db?host=/tmp"));
  EXPECT_FALSE(IsPostgresUrl("./safetune.db"));
  EXPECT_FALSE(IsPostgresUrl("postgresql.db"));
  EXPECT_EQ(RedactedTarget("postgresql://u:secret@h:5432/db"), "postgresql://u:***@h:5432/db");
  EXPECT_EQ(RedactedTarget("postgresql://h/db?password=secret&sslmode=require"),
            "postgresql://h/db?password=***&sslmode=require");
  EXPECT_EQ(RedactedTarget("/var/lib/safetune.db"), "/var/lib/safetune.db");
}

TEST(Connection, AnUnreachableServerIsAStorageFault) {
  try {
    // A socket directory with no server in it.
    Connection::Open("postgresql://safetune@/postgres?host=/nonexistent-safetune-pg",
                     {.busy_timeout_ms = 1000});
    ADD_FAILURE() << "connected to nothing";
  } catch (const StoreError& e) {
    if (PostgresCompiledIn()) {
      EXPECT_EQ(e.Fault(), StorageFault::kUnreachable) << e.what();
      EXPECT_NE(std::string(e.what()).find("cannot connect"), std::string::npos) << e.what();
    } else {
      EXPECT_NE(std::string(e.what()).find("not compiled into"), std::string::npos) << e.what();
    }
  }
}

TEST(Backup, APostgresDatabaseIsBackedUpWithPgDumpNotSafetuneBackup) {
  const BackupSummary b = BackupDatabase({.source = "postgresql://h/db", .destination = "b.db"});
  EXPECT_EQ(b.status, BackupStatus::kInvalidOptions);
  EXPECT_NE(b.message.find("pg_dump"), std::string::npos) << b.message;
  const BackupSummary r = RestoreDatabase({.backup = "b.db", .target = "postgres://h/db"});
  EXPECT_EQ(r.status, BackupStatus::kInvalidOptions);
  EXPECT_NE(r.message.find("pg_restore"), std::string::npos) << r.message;
}

// The schema as data, comparable across dialects: per table its columns (a type class and NOT
// NULL), its primary key, and its unique constraints and indexes as column lists.
struct Schema {
  std::map<std::string, std::map<std::string, std::string>> columns;  // table -> col -> "int!"
  std::set<std::string> keys;  // "table pk(a,b)", "table unique(a,b)", "table index name(a,b)"
};

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (const std::string& x : v) s += (s.empty() ? "" : ",") + x;
  return s;
}

// SQLite's declared type, or PostgreSQL's, as one class.
std::string TypeClass(std::string t) {
  std::transform(t.begin(), t.end(), t.begin(), ::tolower);
  if (t == "integer" || t == "bigint") return "int";
  if (t == "real" || t == "double precision") return "real";
  if (t == "text" || t == "json") return "text";
  if (t == "blob" || t == "bytea") return "blob";
  return "?" + t;
}

Schema SqliteSchema(Connection& db) {
  Schema s;
  Statement tables = db.Prepare(
      "SELECT name FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%' "
      "ORDER BY name");
  while (tables.Step()) {
    const std::string table = tables.Text(0);
    std::vector<std::pair<int, std::string>> pk;
    Statement cols = db.Prepare("SELECT name, type, \"notnull\", pk FROM pragma_table_info(?1)");
    cols.Bind(1, table);
    while (cols.Step()) {
      const bool not_null = cols.Int(2) != 0 || cols.Int(3) != 0;
      s.columns[table][cols.Text(0)] = TypeClass(cols.Text(1)) + (not_null ? "!" : "");
      if (cols.Int(3) != 0) pk.emplace_back(cols.Int(3), cols.Text(0));
    }
    std::sort(pk.begin(), pk.end());
    std::vector<std::string> pk_cols;
    for (const auto& [n, c] : pk) pk_cols.push_back(c);
    s.keys.insert(table + " pk(" + Join(pk_cols) + ")");
    Statement indexes =
        db.Prepare("SELECT name, \"unique\", origin, partial FROM pragma_index_list(?1)");
    indexes.Bind(1, table);
    while (indexes.Step()) {
      const std::string origin = indexes.Text(2);
      if (origin == "pk") continue;
      std::vector<std::string> key;
      Statement info =
          db.Prepare("SELECT cid, name FROM pragma_index_xinfo(?1) WHERE key = 1 ORDER BY seqno");
      info.Bind(1, indexes.Text(0));
      while (info.Step()) key.push_back(info.Int(0) == -2 ? "<expr>" : info.Text(1));
      const std::string partial = indexes.Int(3) != 0 ? " partial" : "";
      if (origin == "u") {
        s.keys.insert(table + " unique(" + Join(key) + ")");
      } else {
        s.keys.insert(table + " index " + indexes.Text(0) + (indexes.Int(1) ? " unique" : "") +
                      partial + "(" + Join(key) + ")");
      }
    }
  }
  return s;
}

Schema PostgresSchema(Connection& db) {
  Schema s;
  Statement cols = db.Prepare(
      "SELECT table_name, column_name, data_type, is_nullable FROM information_schema.columns "
      "WHERE table_schema = 'public' AND table_name <> 'safetune_schema'");
  while (cols.Step()) {
    s.columns[cols.Text(0)][cols.Text(1)] =
        TypeClass(cols.Text(2)) + (cols.Text(3) == "NO" ? "!" : "");
  }
  // Every index: a primary key, a UNIQUE constraint's, or one created by name.
  Statement idx = db.Prepare(
      "SELECT t.relname, i.relname, x.indisprimary, x.indisunique, x.indpred IS NOT NULL, "
      "  c.conname IS NOT NULL, "
      "  (SELECT string_agg(CASE WHEN k.attnum = 0 THEN '<expr>' ELSE a.attname END, ',' "
      "     ORDER BY k.n) "
      "   FROM unnest(x.indkey) WITH ORDINALITY AS k(attnum, n) "
      "   LEFT JOIN pg_attribute a ON a.attrelid = t.oid AND a.attnum = k.attnum) "
      "FROM pg_index x JOIN pg_class i ON i.oid = x.indexrelid "
      "JOIN pg_class t ON t.oid = x.indrelid JOIN pg_namespace n ON n.oid = t.relnamespace "
      "LEFT JOIN pg_constraint c ON c.conindid = x.indexrelid AND c.contype = 'u' "
      "WHERE n.nspname = 'public' AND t.relname <> 'safetune_schema'");
  while (idx.Step()) {
    const std::string table = idx.Text(0);
    const std::string key = idx.Text(6);
    if (idx.Int(2) != 0) {
      s.keys.insert(table + " pk(" + key + ")");
    } else if (idx.Int(5) != 0) {
      s.keys.insert(table + " unique(" + key + ")");
    } else {
      s.keys.insert(table + " index " + idx.Text(1) + (idx.Int(3) ? " unique" : "") +
                    (idx.Int(4) ? " partial" : "") + "(" + key + ")");
    }
  }
  return s;
}

class PostgresStoreTest : public PostgresTest {};

TEST_F(PostgresStoreTest, MigrationsApplyOnceAndTheSchemaIsTheSqliteOnes) {
  Connection pg = Connection::Open(url());
  const MigrationSummary s = ApplyMigrations(pg);
  ASSERT_EQ(s.status, MigrationStatus::kApplied) << s.BriefReport();
  EXPECT_EQ(s.to_version, EmbeddedMigrations(Dialect::kPostgres).back().version);
  EXPECT_EQ(pg.UserVersion(), s.to_version);
  EXPECT_EQ(ApplyMigrations(pg).status, MigrationStatus::kUpToDate);

  Connection lite = Connection::Open(":memory:");
  ASSERT_TRUE(ApplyMigrations(lite).IsUsable());
  Schema a = SqliteSchema(lite);
  Schema b = PostgresSchema(pg);
  // SQLite's implicit rowid, which the repositories order and page by, is a column on
  // PostgreSQL (an identity, unique) on the tables whose rowid they use.
  for (const char* table : {"sessions", "tokens"}) {
    EXPECT_EQ(b.columns[table]["rowid"], "int!") << table;
    b.columns[table].erase("rowid");
    EXPECT_EQ(b.keys.erase(std::string(table) + " unique(rowid)"), 1u) << table;
  }
  EXPECT_EQ(a.columns, b.columns);
  EXPECT_EQ(a.keys, b.keys);
  EXPECT_GE(a.columns.size(), 7u);
  EXPECT_EQ(a.keys.count("suggestions index suggestions_one_pending unique partial(session_id)"),
            1u);
  EXPECT_EQ(a.keys.count("audit_log index audit_log_session(<expr>,id)"), 1u);
}

TEST_F(PostgresStoreTest, ReplicasStartingTogetherMigrateOnce) {
  std::vector<MigrationSummary> summaries(3);
  std::vector<std::thread> threads;
  for (MigrationSummary& s : summaries) {
    threads.emplace_back([&] {
      Connection c = Connection::Open(url());
      s = ApplyMigrations(c);
    });
  }
  for (std::thread& t : threads) t.join();
  int applied = 0;
  for (const MigrationSummary& s : summaries) {
    EXPECT_TRUE(s.IsUsable()) << s.BriefReport();
    applied += static_cast<int>(s.applied.size());
  }
  EXPECT_EQ(applied, static_cast<int>(EmbeddedMigrations(Dialect::kPostgres).size()));
}

TEST_F(PostgresStoreTest, RefusesADatabaseNewerThanTheBinary) {
  Connection pg = Connection::Open(url());
  pg.SetUserVersion(999);
  const MigrationSummary s = ApplyMigrations(pg);
  EXPECT_EQ(s.status, MigrationStatus::kDatabaseNewer);
  EXPECT_EQ(pg.UserVersion(), 999);
  std::string why;
  EXPECT_FALSE(Database::Open({.path = url()}, &why));
  EXPECT_NE(why.find("newer"), std::string::npos) << why;
}

TEST_F(PostgresStoreTest, ValuesRoundTripExactly) {
  Connection pg = Connection::Open(url());
  pg.Exec("CREATE TABLE v (i bigint, d double precision, t text, b bytea)");
  Blob every_byte(256);
  for (int i = 0; i < 256; ++i) every_byte[i] = static_cast<unsigned char>(i);
  const double third = 1.0 / 3.0;
  const std::string text = "it's \"quoted\", ?1 and $1, ünïcode";
  pg.Prepare("INSERT INTO v VALUES (?1, ?2, ?3, ?4)")
      .Bind(1, std::int64_t{-9007199254740993})
      .Bind(2, third)
      .Bind(3, text)
      .BindBlob(4, every_byte)
      .Run();
  EXPECT_EQ(pg.Changes(), 1);
  pg.Prepare("INSERT INTO v VALUES (?1, ?2, ?3, ?4)")
      .BindNull(1)
      .BindNull(2)
      .BindNull(3)
      .BindNull(4)
      .Run();
  // A '?1' inside a literal is text, not a parameter.
  Statement st = pg.Prepare("SELECT i, d, t, b, '?1' FROM v ORDER BY i NULLS LAST");
  ASSERT_TRUE(st.Step());
  EXPECT_EQ(st.Int(0), -9007199254740993);
  EXPECT_EQ(st.Double(1), third) << "bit-exact";
  EXPECT_EQ(st.Text(2), text);
  EXPECT_EQ(st.Blob(3), every_byte);
  EXPECT_EQ(st.Text(4), "?1");
  ASSERT_TRUE(st.Step());
  for (int c = 0; c < 4; ++c) EXPECT_TRUE(st.IsNull(c)) << c;
  EXPECT_FALSE(st.OptionalText(2));
  EXPECT_FALSE(st.Step());
}

TEST_F(PostgresStoreTest, ErrorsMeanWhatTheyMeanOnSqlite) {
  Connection pg = Connection::Open(url());
  ASSERT_TRUE(ApplyMigrations(pg).IsUsable());
  UpsertPrincipal(pg, "alice", "t0");
  try {
    pg.Exec("INSERT INTO principals(name, created_at) VALUES ('alice', 't1')");
    ADD_FAILURE() << "a duplicate name";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.IsUnique()) << e.what();
    EXPECT_EQ(e.Fault(), StorageFault::kNone);
  }
  try {
    pg.Exec("INSERT INTO principals(name, created_at) VALUES (NULL, 't1')");
    ADD_FAILURE() << "a NULL name";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.IsConstraint()) << e.what();
    EXPECT_FALSE(e.IsUnique());
  }
  // A failed statement aborts a PostgreSQL transaction: its COMMIT must not pass for success.
  {
    Transaction tx(pg, TxMode::kImmediate);
    EXPECT_TRUE(pg.InTransaction());
    EXPECT_THROW(pg.Exec("INSERT INTO principals(name, created_at) VALUES ('alice', 't2')"),
                 StoreError);
    EXPECT_THROW(tx.Commit(), StoreError);
  }
  EXPECT_FALSE(pg.InTransaction());
  Statement n = pg.Prepare("SELECT count(*) FROM principals");
  ASSERT_TRUE(n.Step());
  EXPECT_EQ(n.Int(0), 1);
}

TEST_F(PostgresStoreTest, DatabasePoolAndGroupCommitWork) {
  std::string why;
  auto db = Database::Open({.path = url(), .connections = 3}, &why);
  ASSERT_TRUE(db) << why;
  EXPECT_EQ(db->dialect(), Dialect::kPostgres);
  {
    Database::Lease conn = db->Acquire();
    WriteTransaction tx(conn);
    UpsertPrincipal(*conn, "alice", "t0");
    tx.Commit();
  }
  GroupCommitter committer(*db, {});
  // A job that fails is rolled back alone (its savepoint), the batch's others commit.
  std::vector<std::thread> threads;
  std::vector<int> outcome(8, -1);
  for (int i = 0; i < 8; ++i) {
    threads.emplace_back([&, i] {
      try {
        committer.Run<int>([&](Connection& c) {
          const std::string name = i == 3 ? "alice" : "p" + std::to_string(i);
          c.Prepare("INSERT INTO principals(name, created_at) VALUES (?1, 't')")
              .Bind(1, name)
              .Run();
          return i;
        });
        outcome[i] = 1;
      } catch (const StoreError& e) {
        outcome[i] = e.IsUnique() ? 0 : 2;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < 8; ++i) EXPECT_EQ(outcome[i], i == 3 ? 0 : 1) << i;
  Database::Lease conn = db->Acquire();
  Statement n = conn->Prepare("SELECT count(*) FROM principals");
  ASSERT_TRUE(n.Step());
  EXPECT_EQ(n.Int(0), 8);
}

TEST(DatabasePool, AnExhaustedPoolAnswersBusyInsteadOfQueueingForEver) {
  std::string why;
  auto db = Database::Open({.path = ":memory:", .acquire_timeout_ms = 50}, &why);
  ASSERT_TRUE(db) << why;
  Database::Lease held = db->Acquire();
  try {
    db->Acquire();
    ADD_FAILURE() << "a second lease of a one-connection pool";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.IsBusy()) << e.what();  // the API's 503 with Retry-After
    EXPECT_NE(std::string(e.what()).find("stayed in use"), std::string::npos) << e.what();
  }
}

TEST_F(PostgresStoreTest, ABrokenConnectionIsReplacedAndThePoolStaysBounded) {
  std::string why;
  auto db = Database::Open({.path = url(), .connections = 1, .acquire_timeout_ms = 50}, &why);
  ASSERT_TRUE(db) << why;
  std::int64_t first_pid = 0;
  {
    Database::Lease conn = db->Acquire();
    Statement pid = conn->Prepare("SELECT pg_backend_pid()");
    ASSERT_TRUE(pid.Step());
    first_pid = pid.Int(0);
    EXPECT_THROW(db->Acquire(), StoreError) << "bounded: one connection, and it is leased";
    // The server drops the connection (a restart, a failover, an operator).
    Connection admin = Connection::Open(url());
    admin.Prepare("SELECT pg_terminate_backend(CAST(?1 AS integer))").Bind(1, first_pid).Run();
    try {
      conn->Prepare("SELECT 1").Run();
      ADD_FAILURE() << "a terminated connection answered";
    } catch (const StoreError& e) {
      EXPECT_EQ(e.Fault(), StorageFault::kUnreachable) << e.what();
    }
    EXPECT_TRUE(conn->IsBroken());
  }
  Database::Lease again = db->Acquire();
  EXPECT_FALSE(again->IsBroken());
  Statement pid = again->Prepare("SELECT pg_backend_pid()");
  ASSERT_TRUE(pid.Step());
  EXPECT_NE(pid.Int(0), first_pid) << "a new connection in the broken one's place";
  EXPECT_THROW(db->Acquire(), StoreError) << "still one connection at most";
}

TEST_F(PostgresStoreTest, HealthProbeWritesItsRowAndReadsTheGauges) {
  std::string why;
  auto db = Database::Open({.path = url(), .connections = 2}, &why);
  ASSERT_TRUE(db) << why;
  HealthProbe probe(*db, {});
  const ProbeSummary s = probe.RunOnce();
  EXPECT_TRUE(s.IsReady()) << s.BriefReport() << " " << s.detail;
  EXPECT_TRUE(s.gauges_known);
  EXPECT_EQ(s.free_bytes, -1) << "the server's disk is not this process's to measure";
  Database::Lease conn = db->Acquire();
  Statement row = conn->Prepare("SELECT probes, checked_at FROM health_probe WHERE id = 1");
  ASSERT_TRUE(row.Step());
  EXPECT_EQ(row.Int(0), 1);
  EXPECT_EQ(row.Text(1).size(), std::string("2026-01-01T00:00:00.000Z").size()) << row.Text(1);
  EXPECT_EQ(row.Text(1).back(), 'Z');
}

}  // namespace
}  // namespace safetune::store
