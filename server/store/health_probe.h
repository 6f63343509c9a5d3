// HealthProbe: the service's readiness and its database gauges, measured off the request path.
//
// GET /readyz and GET /metrics are answered on the network thread and must never wait for the
// database: when they took a worker and the write lock, a flood of them starved clinical writes.
// Instead a background thread probes the database every `interval` and the handlers read its
// last result (Check(), Latest()), which only copies a small struct under a mutex.
//
// One probe, in order:
//   1. the free space of the file system that holds the database (statvfs); less than
//      `min_free_bytes` counts as a full disk (a write may grow the WAL by up to ~4 MiB before
//      the next checkpoint);
//   2. whether the process may still write the file, its -wal and -shm, and its directory
//      (access(2) with the effective ids: chmod for a non-root server, an immutable file even
//      for root, a read-only mount). The service's own connections keep their writable
//      descriptors and may still write for a while, or fail with an I/O error; a restart could
//      not write at all. Then a fresh connection, never created by the probe (a file that was
//      deleted or moved away shows up here);
//   3. a committed write: the process's write mutex (at most `busy_timeout_ms`), BEGIN IMMEDIATE
//      (the same bound for another process's lock), one UPDATE of the one-row `health_probe`
//      table (migration 0003), COMMIT. That appends to the WAL and syncs it like any request;
//   4. the gauges /metrics reports: open sessions and pending leases.
// The connection is closed at the end; nothing is held between probes.
//
// Ready means: the last probe wrote successfully, found enough free space, is younger than
// `stale_after` (a probe stuck on a hung disk makes the service not ready), and no request has
// seen a damaged file since the start (kCorrupt is sticky: only a restore repairs it, and the
// probe's small write does not read the damaged pages).
//
//   HealthProbe probe(*db, {});
//   probe.Start();                         // one probe now, then one per interval
//   HealthProbe::Readiness r = probe.Check(std::chrono::steady_clock::now());
//   if (!r.ready) respond(503, r.message);
//   probe.Stop();                          // before the Database goes away
//
// Thread safety: every member may be called from any thread. Stop() is idempotent; the
// destructor calls it.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

#include "server/store/database.h"
#include "server/store/sql.h"

namespace safetune::store {

// The outcome of one probe (append only).
enum class ProbeStatus {
  kNotRun,  // no probe has finished yet
  kReady,   // the write committed and the disk has room
  kBusy,    // the write lock was held longer than busy_timeout_ms (by this process or another)
  kStorageFault,  // see ProbeSummary::fault
  kFailed,        // anything else (e.g. the health_probe row is missing); see the detail
};
const char* ToString(ProbeStatus status);

struct ProbeSummary {
  ProbeStatus status = ProbeStatus::kNotRun;
  StorageFault fault = StorageFault::kNone;  // set when status == kStorageFault
  std::string message;                       // for clients: what is wrong, no file names
  std::string detail;                        // for the log: SQLite's or the OS's words
  std::chrono::steady_clock::time_point finished_at{};
  double seconds = 0.0;  // how long the probe took
  // statvfs of the database's directory; -1 when unknown (":memory:", statvfs failed).
  std::int64_t free_bytes = -1;
  // The gauges, from the last probe that could read them (gauges_known false before that).
  bool gauges_known = false;
  std::int64_t open_sessions = 0;
  std::int64_t pending_leases = 0;

  bool IsReady() const { return status == ProbeStatus::kReady; }
  std::string BriefReport() const;
};

class HealthProbe {
 public:
  struct Options {
    std::chrono::milliseconds interval{1000};     // time between the end of a probe and the next
    std::chrono::milliseconds stale_after{5000};  // an older last probe means "not ready"
    int busy_timeout_ms = 1000;                   // for the write mutex and SQLite's lock
    std::int64_t min_free_bytes = 4 << 20;        // less free space is a full disk
    bool IsValid(std::string* why) const;
  };

  // What /readyz answers.
  struct Readiness {
    bool ready = false;
    ProbeStatus status = ProbeStatus::kNotRun;
    StorageFault fault = StorageFault::kNone;  // kNone unless the storage is at fault
    bool stale = false;                        // the last probe is older than stale_after
    std::string message;                       // empty when ready
    double age_seconds = 0.0;                  // since the last probe finished
  };

  // Does NOT take ownership of `db`, which must outlive the probe (or its Stop()). The options
  // must be valid (asserted: a caller checks IsValid first). For ":memory:" (tests) the probe
  // uses a pooled connection, since an in-memory database has no second connection.
  HealthProbe(Database& db, Options options);
  ~HealthProbe();
  HealthProbe(const HealthProbe&) = delete;
  HealthProbe& operator=(const HealthProbe&) = delete;

  // Runs one probe on the calling thread, publishes it and returns it.
  ProbeSummary RunOnce();
  // Runs one probe, then starts the background thread. Call at most once.
  void Start();
  // Stops the thread; an in-flight probe finishes first (on a locked database that is at most
  // about 2 * busy_timeout_ms).
  void Stop();

  // A request saw `fault`: probe again soon (at most every 100 ms), and remember a damaged file
  // until the process restarts.
  void ReportFault(StorageFault fault);

  ProbeSummary Latest() const;
  Readiness Check(std::chrono::steady_clock::time_point now) const;
  const Options& options() const { return options_; }

 private:
  ProbeSummary Probe();
  void Loop();
  void Publish(const ProbeSummary& summary);

  Database& db_;
  const Options options_;

  mutable std::mutex mu_;  // guards everything below
  std::condition_variable cv_;
  ProbeSummary latest_;
  bool corrupt_seen_ = false;
  bool stop_ = false;
  bool nudged_ = false;
  std::thread thread_;
};

}  // namespace safetune::store
