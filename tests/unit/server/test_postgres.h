// A real PostgreSQL for the tests: one throwaway server per test process, started on first use
// by tests/test_postgres.sh (initdb in a temporary directory, an unprivileged owner, a unix
// socket only, stopped and removed at exit, and by a watchdog if the process dies), and a fresh
// empty database for every test.
//
//   class MyPgTest : public PostgresTest {};
//   TEST_F(MyPgTest, Works) {
//     auto db = store::Database::Open({.path = url()}, &why);   // a database of its own
//   }
//
// Without PostgreSQL (no server binaries, or a build without libpq) the test is skipped with a
// message naming what is missing (failed instead when SAFETUNE_REQUIRE_POSTGRES is set, as
// .ci/run does); a server that is there but fails to start fails the test.
#pragma once

#include <string>

#include <gtest/gtest.h>

#include "server/store/sql.h"

namespace safetune::testing {

// The URL of a new empty database on the process's test server. On failure returns "" and sets
// *why and *missing (true: PostgreSQL is absent, skip; false: it failed, fail).
std::string NewTestPostgresDatabase(std::string* why, bool* missing);

class PostgresTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    bool missing = false;
    url_ = NewTestPostgresDatabase(&why, &missing);
    if (url_.empty() && missing) GTEST_SKIP() << why;
    ASSERT_FALSE(url_.empty()) << why;
  }
  const std::string& url() const { return url_; }

 private:
  std::string url_;
};

// A test that runs once per backend: TEST_P(MyTest, ...) with
//   INSTANTIATE_TEST_SUITE_P(Backends, MyTest, BothBackends(), BackendName);
// target() is ":memory:" (SQLite) or a fresh PostgreSQL database's URL (skipped without one).
class BackendTest : public ::testing::TestWithParam<store::Dialect> {
 protected:
  void SetUp() override {
    if (GetParam() == store::Dialect::kSqlite) {
      target_ = ":memory:";
      return;
    }
    std::string why;
    bool missing = false;
    target_ = NewTestPostgresDatabase(&why, &missing);
    if (target_.empty() && missing) GTEST_SKIP() << why;
    ASSERT_FALSE(target_.empty()) << why;
  }
  const std::string& target() const { return target_; }
  store::Dialect dialect() const { return GetParam(); }

 private:
  std::string target_;
};

inline auto BothBackends() {
  return ::testing::Values(store::Dialect::kSqlite, store::Dialect::kPostgres);
}
inline std::string BackendName(const ::testing::TestParamInfo<store::Dialect>& info) {
  return store::ToString(info.param);
}

}  // namespace safetune::testing
