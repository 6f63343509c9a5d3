#include "server/store/group_commit.h"

#include <atomic>
#include <future>
#include <stdexcept>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace safetune::store {
namespace {

std::unique_ptr<Database> OpenScratch(const std::string& name) {
  std::string why;
  const std::string path = ::testing::TempDir() + "/" + name + ".db";
  std::remove(path.c_str());
  std::remove((path + "-wal").c_str());
  std::remove((path + "-shm").c_str());
  auto db = Database::Open({.path = path, .connections = 4}, &why);
  EXPECT_TRUE(db) << why;
  Database::Lease c = db->Acquire();
  c->Exec("CREATE TABLE t (k INTEGER PRIMARY KEY, v TEXT NOT NULL)");
  return db;
}

std::int64_t CountRows(Database& db) {
  Database::Lease c = db.Acquire();
  Statement st = c->Prepare("SELECT count(*) FROM t");
  st.Step();
  return st.Int(0);
}

void Insert(Connection& c, int k) {
  c.Prepare("INSERT INTO t (k, v) VALUES (?1, 'x')").Bind(1, k).Run();
}

TEST(GroupCommitter, JobsWaitingTogetherShareOneCommitAndAllAreDurable) {
  auto db = OpenScratch("gc_share");
  GroupCommitter committer(*db, {});
  // The first job holds the committer until 20 more are queued behind it.
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  std::thread first([&] {
    committer.Run<int>([&](Connection& c) {
      gate.wait();
      Insert(c, 0);
      return 0;
    });
  });
  while (committer.stats().batches == 0) std::this_thread::yield();
  std::vector<std::thread> others;
  for (int i = 1; i <= 20; ++i) {
    others.emplace_back([&, i] {
      committer.Run<int>([i](Connection& c) {
        Insert(c, i);
        return i;
      });
    });
  }
  while (committer.queued() < 20) std::this_thread::yield();
  release.set_value();
  first.join();
  for (std::thread& t : others) t.join();
  EXPECT_EQ(CountRows(*db), 21);
  const GroupCommitter::Stats s = committer.stats();
  EXPECT_EQ(s.jobs, 21);
  EXPECT_EQ(s.batches, 2);
  EXPECT_EQ(s.largest_batch, 20);
}

TEST(GroupCommitter, AFailingJobIsRolledBackAloneAndGetsItsOwnException) {
  auto db = OpenScratch("gc_fail");
  GroupCommitter committer(*db, {});
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  std::thread holder([&] {
    committer.Run<int>([&](Connection& c) {
      gate.wait();
      Insert(c, 100);
      return 0;
    });
  });
  while (committer.stats().batches == 0) std::this_thread::yield();
  std::atomic<int> threw{0};
  std::vector<std::thread> jobs;
  for (int i = 1; i <= 6; ++i) {
    jobs.emplace_back([&, i] {
      try {
        committer.Run<int>([i](Connection& c) {
          Insert(c, i);
          if (i % 3 == 0) throw std::invalid_argument("job " + std::to_string(i));
          if (i == 5) Insert(c, 100);  // a constraint violation after a write of its own (100 is
          // committed by the holder's batch, so this fails whatever order jobs 1-6 run in;
          // inserting 1 failed only when job 1 had run first)
          return i;
        });
      } catch (const std::invalid_argument&) {
        ++threw;
      } catch (const StoreError& e) {
        EXPECT_TRUE(e.IsUnique()) << e.what();
        ++threw;
      }
    });
  }
  while (committer.queued() < 6) std::this_thread::yield();
  release.set_value();
  holder.join();
  for (std::thread& t : jobs) t.join();
  EXPECT_EQ(threw, 3);  // jobs 3, 5 and 6
  Database::Lease c = db->Acquire();
  Statement st = c->Prepare("SELECT group_concat(k) FROM (SELECT k FROM t ORDER BY k)");
  st.Step();
  EXPECT_EQ(st.Text(0), "1,2,4,100");
}

TEST(GroupCommitter, OptionsValidate) {
  std::string why;
  EXPECT_FALSE((GroupCommitter::Options{.max_batch = 0}).IsValid(&why));
  EXPECT_TRUE((GroupCommitter::Options{.max_batch = 8}).IsValid(&why));
}

}  // namespace
}  // namespace safetune::store
