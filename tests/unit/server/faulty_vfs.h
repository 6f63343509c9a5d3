// FaultyVfs: a SQLite VFS for tests that wraps the default one and injects the storage faults a
// server meets in production, deterministically and without root:
//   - a full disk or a failing disk: writes fail with a chosen code (SQLITE_FULL,
//     SQLITE_IOERR_WRITE) once a byte budget is spent;
//   - a read-only file: opening a main database for writing falls back to read-only, as SQLite
//     does for a file that is mode 0444, immutable, or on a read-only mount.
// While an instance lives it is the default VFS, so every connection opened meanwhile (the
// Database's pool, the HealthProbe's fresh connections) goes through it. One instance at a time.
//
//   FaultyVfs vfs;
//   auto db = Database::Open({.path = dir + "/t.db"}, &why);
//   vfs.FailWritesAfter(0, SQLITE_FULL);   // the next write fails: disk full
//   ...
//   vfs.Heal();
#pragma once

#include <cstdint>

namespace safetune::testing {

class FaultyVfs {
 public:
  FaultyVfs();   // registers itself as the default VFS
  ~FaultyVfs();  // restores the previous default
  FaultyVfs(const FaultyVfs&) = delete;
  FaultyVfs& operator=(const FaultyVfs&) = delete;

  // Every write fails with `sqlite_code` once `budget_bytes` more bytes have been written.
  void FailWritesAfter(std::int64_t budget_bytes, int sqlite_code);
  // Main databases opened from now on (for read-write) open read-only.
  void OpenReadOnly(bool read_only);
  // No more faults.
  void Heal();
  // Writes refused so far.
  std::int64_t failed_writes() const;
};

}  // namespace safetune::testing
