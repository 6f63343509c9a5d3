#include "server/store/health_probe.h"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cassert>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <optional>

#include "server/log.h"
#include "server/store/dialect.h"
#include "server/store/repository.h"

namespace safetune::store {

namespace {

constexpr std::chrono::milliseconds kMinNudgeGap{100};

// The same format as the API's timestamps ("2026-12-13T07:20:00.123Z"), from SQLite's clock, so
// the store needs nothing from the API layer.
std::string SqlNow(Connection& conn) {
  Statement st = conn.Prepare("SELECT " + SqlNowIso(conn.dialect()));
  st.Step();
  return st.Text(0);
}

// Free bytes for an unprivileged writer on the file system of `db_path`'s directory.
std::int64_t FreeBytes(const std::string& db_path, std::string* detail) {
  std::filesystem::path dir = std::filesystem::path(db_path).parent_path();
  if (dir.empty()) dir = ".";
  struct statvfs vfs {};
  if (::statvfs(dir.c_str(), &vfs) != 0) {
    *detail = std::string("statvfs: ") + std::strerror(errno);
    return -1;
  }
  return static_cast<std::int64_t>(vfs.f_bavail) * static_cast<std::int64_t>(vfs.f_frsize);
}

// Takes `lock` within `timeout`, polling every millisecond. (std::timed_mutex::try_lock_for
// would do, but ThreadSanitizer does not see pthread_mutex_clocklock and then reports every
// unlock; the write mutex stays a plain std::mutex for the request path.)
bool TryLockFor(std::unique_lock<std::mutex>& lock, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!lock.try_lock()) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

// Whether this process may still write the database, its -wal and -shm (when present) and
// create files in its directory: access(2) with the effective ids sees chmod (for a non-root
// server), an immutable file (even for root) and a read-only mount. A fresh connection alone
// does not: SQLite reuses the process's open, writable descriptor of the same file.
std::optional<std::string> NotWritable(const std::string& db_path) {
  std::filesystem::path dir = std::filesystem::path(db_path).parent_path();
  if (dir.empty()) dir = ".";
  struct Check {
    std::string path;
    int mode;
    bool must_exist;
  };
  const Check checks[] = {{db_path, W_OK, false},
                          {db_path + "-wal", W_OK, false},
                          {db_path + "-shm", W_OK, false},
                          {dir.string(), W_OK | X_OK, true}};
  for (const Check& c : checks) {
    if (::faccessat(AT_FDCWD, c.path.c_str(), c.mode, AT_EACCESS) == 0) continue;
    if (errno == ENOENT && !c.must_exist) continue;
    return "access(" + c.path + ", write): " + std::strerror(errno);
  }
  return std::nullopt;
}

ProbeSummary FaultSummary(const StoreError& e) {
  ProbeSummary s;
  s.detail = e.what();
  if (e.IsBusy()) {
    s.status = ProbeStatus::kBusy;
    s.message = "another process holds the database's write lock";
  } else if (e.Fault() != StorageFault::kNone) {
    s.status = ProbeStatus::kStorageFault;
    s.fault = e.Fault();
    s.message = StorageFaultMessage(s.fault);
  } else {
    s.status = ProbeStatus::kFailed;
    s.message = "the readiness probe's write failed (see the server log)";
  }
  return s;
}

}  // namespace

const char* ToString(ProbeStatus status) {
  switch (status) {
    case ProbeStatus::kNotRun: return "not_run";
    case ProbeStatus::kReady: return "ready";
    case ProbeStatus::kBusy: return "busy";
    case ProbeStatus::kStorageFault: return "storage_fault";
    case ProbeStatus::kFailed: return "failed";
  }
  return "unknown";
}

std::string ProbeSummary::BriefReport() const {
  std::string s = std::string("probe ") + ToString(status);
  if (status == ProbeStatus::kStorageFault) s += std::string(" (") + ToString(fault) + ")";
  s += " in " + std::to_string(static_cast<int>(seconds * 1000.0)) + " ms";
  if (free_bytes >= 0) s += ", " + std::to_string(free_bytes) + " bytes free";
  if (!message.empty()) s += ": " + message;
  return s;
}

bool HealthProbe::Options::IsValid(std::string* why) const {
  if (interval < std::chrono::milliseconds(10) || interval > std::chrono::minutes(1)) {
    *why = "interval must be in [10 ms, 60 s]";
    return false;
  }
  if (busy_timeout_ms < 0 || busy_timeout_ms > 60000) {
    *why = "busy_timeout_ms must be in [0, 60000]";
    return false;
  }
  // A healthy probe waits at most twice the busy timeout, then sleeps one interval.
  if (stale_after <= interval + 2 * std::chrono::milliseconds(busy_timeout_ms)) {
    *why = "stale_after must exceed interval + 2 * busy_timeout_ms, or a healthy probe looks stale";
    return false;
  }
  if (min_free_bytes < 0) {
    *why = "min_free_bytes must be >= 0";
    return false;
  }
  return true;
}

HealthProbe::HealthProbe(Database& db, Options options) : db_(db), options_(std::move(options)) {
  [[maybe_unused]] std::string why;
  assert(options_.IsValid(&why));
}

HealthProbe::~HealthProbe() { Stop(); }

ProbeSummary HealthProbe::Probe() {
  const auto start = std::chrono::steady_clock::now();
  const bool in_memory = db_.path() == ":memory:";
  // PostgreSQL's files are the database server's: steps 1 and 2 do not apply (its disk-full and
  // read-only states reach the probe as the write's error), and the probe's fresh connection
  // also proves the server answers.
  const bool on_file = !in_memory && db_.dialect() == Dialect::kSqlite;
  ProbeSummary s;
  std::string space_detail;
  if (on_file) s.free_bytes = FreeBytes(db_.path(), &space_detail);

  std::optional<Connection> own;
  std::optional<Database::Lease> lease;
  Connection* conn = nullptr;
  try {
    if (in_memory) {
      lease.emplace(db_.Acquire());
      conn = &**lease;
    } else {
      own.emplace(Connection::Open(db_.path(),
                                   {.busy_timeout_ms = options_.busy_timeout_ms, .create = false}));
      conn = &*own;
    }
    const std::optional<std::string> not_writable =
        on_file ? NotWritable(db_.path()) : std::nullopt;
    std::unique_lock<std::mutex> writers(db_.write_mutex(), std::defer_lock);
    if (not_writable) {
      s.status = ProbeStatus::kStorageFault;
      s.fault = StorageFault::kReadOnly;
      s.message = StorageFaultMessage(StorageFault::kReadOnly);
      s.detail = *not_writable;
    } else if (!TryLockFor(writers, std::chrono::milliseconds(options_.busy_timeout_ms))) {
      s.status = ProbeStatus::kBusy;
      s.message = "the server's writers held the write lock longer than the probe waits";
      s.detail =
          "write mutex not acquired within " + std::to_string(options_.busy_timeout_ms) + " ms";
    } else {
      Transaction tx(*conn, TxMode::kImmediate);
      Statement st =
          conn->Prepare("UPDATE health_probe SET checked_at = " + SqlNowIso(conn->dialect()) +
                        ", probes = probes + 1 WHERE id = 1");
      st.Run();
      if (conn->Changes() != 1) {
        s.status = ProbeStatus::kFailed;
        s.message = "the readiness probe's row is missing (see the server log)";
        s.detail = "health_probe has no row with id 1";
      } else {
        tx.Commit();
        s.status = ProbeStatus::kReady;
      }
    }
  } catch (const StoreError& e) {
    ProbeSummary f = FaultSummary(e);
    s.status = f.status;
    s.fault = f.fault;
    s.message = std::move(f.message);
    s.detail = std::move(f.detail);
  }
  // The gauges are reads: they still work on a full or read-only disk.
  if (conn != nullptr) {
    try {
      const std::string now = SqlNow(*conn);
      s.open_sessions = CountActiveSessions(*conn);
      s.pending_leases = CountLeasedSuggestions(*conn, now);
      s.gauges_known = true;
    } catch (const StoreError& e) {
      if (s.IsReady()) {
        ProbeSummary f = FaultSummary(e);
        s.status = f.status;
        s.fault = f.fault;
        s.message = std::move(f.message);
        s.detail = std::move(f.detail);
      }
    }
  }
  if (s.status == ProbeStatus::kReady && s.free_bytes >= 0 &&
      s.free_bytes < options_.min_free_bytes) {
    s.status = ProbeStatus::kStorageFault;
    s.fault = StorageFault::kFull;
    s.message = "the database disk is nearly full (" + std::to_string(s.free_bytes) +
                " bytes free, at least " + std::to_string(options_.min_free_bytes) + " needed)";
    s.detail = s.message;
  }
  if (!space_detail.empty() && s.detail.empty()) s.detail = space_detail;
  s.finished_at = std::chrono::steady_clock::now();
  s.seconds = std::chrono::duration<double>(s.finished_at - start).count();
  return s;
}

void HealthProbe::Publish(const ProbeSummary& summary) {
  ProbeSummary previous;
  {
    std::lock_guard<std::mutex> lock(mu_);
    previous = latest_;
    latest_ = summary;
    if (!summary.gauges_known && previous.gauges_known) {
      latest_.gauges_known = true;
      latest_.open_sessions = previous.open_sessions;
      latest_.pending_leases = previous.pending_leases;
    }
    if (summary.fault == StorageFault::kCorrupt) corrupt_seen_ = true;
  }
  // One log line per change of state, not per probe (and never per /readyz request).
  if (summary.status != previous.status || summary.fault != previous.fault) {
    nlohmann::json fields = {{"status", ToString(summary.status)},
                             {"fault", ToString(summary.fault)},
                             {"db", RedactedTarget(db_.path())}};
    if (!summary.detail.empty()) fields["detail"] = summary.detail;
    if (summary.free_bytes >= 0) fields["free_bytes"] = summary.free_bytes;
    if (summary.IsReady()) {
      LogInfo("storage probe: ready", std::move(fields));
    } else {
      LogWarn("storage probe: not ready", std::move(fields));
    }
  }
}

ProbeSummary HealthProbe::RunOnce() {
  ProbeSummary s = Probe();
  Publish(s);
  return s;
}

void HealthProbe::Start() {
  assert(!thread_.joinable());
  RunOnce();
  thread_ = std::thread([this] { Loop(); });
}

void HealthProbe::Loop() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    const auto last = latest_.finished_at;
    cv_.wait_until(lock, last + options_.interval, [&] { return stop_ || nudged_; });
    // A nudge probes early, but no more often than every kMinNudgeGap.
    if (nudged_) cv_.wait_until(lock, last + kMinNudgeGap, [&] { return stop_; });
    if (stop_) break;
    nudged_ = false;
    lock.unlock();
    RunOnce();
    lock.lock();
  }
}

void HealthProbe::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void HealthProbe::ReportFault(StorageFault fault) {
  if (fault == StorageFault::kNone) return;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (fault == StorageFault::kCorrupt) corrupt_seen_ = true;
    nudged_ = true;
  }
  cv_.notify_all();
}

ProbeSummary HealthProbe::Latest() const {
  std::lock_guard<std::mutex> lock(mu_);
  return latest_;
}

HealthProbe::Readiness HealthProbe::Check(std::chrono::steady_clock::time_point now) const {
  std::lock_guard<std::mutex> lock(mu_);
  Readiness r;
  r.status = latest_.status;
  r.fault = latest_.fault;
  if (latest_.status == ProbeStatus::kNotRun) {
    r.message = "the storage probe has not run yet";
    return r;
  }
  r.age_seconds = std::chrono::duration<double>(now - latest_.finished_at).count();
  if (corrupt_seen_) {
    r.fault = StorageFault::kCorrupt;
    r.message = StorageFaultMessage(StorageFault::kCorrupt);
    return r;
  }
  if (!latest_.IsReady()) {
    r.message = latest_.message;
    return r;
  }
  if (now - latest_.finished_at > options_.stale_after) {
    r.stale = true;
    r.message = "the storage probe has not finished for " +
                std::to_string(static_cast<int>(r.age_seconds)) + " s (is the disk hung?)";
    return r;
  }
  r.ready = true;
  return r;
}

}  // namespace safetune::store
