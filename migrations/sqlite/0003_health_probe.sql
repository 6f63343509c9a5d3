-- 0003: one row the readiness probe (server/store/health_probe.h) rewrites about once a second.
-- A committed write, not just taking the lock, is what proves the database can store a
-- clinician's observation right now: it appends to the WAL and is synced like any other write.
CREATE TABLE health_probe (
  id          INTEGER PRIMARY KEY CHECK (id = 1),
  checked_at  TEXT NOT NULL,
  probes      INTEGER NOT NULL DEFAULT 0
) STRICT;
INSERT INTO health_probe (id, checked_at) VALUES (1, '');
