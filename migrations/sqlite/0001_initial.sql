-- 0001: principals and hashed tokens, sessions, suggestions, observations, append-only audit log.
-- Applied in one transaction together with `PRAGMA user_version = 1`.

CREATE TABLE principals (
  id          INTEGER PRIMARY KEY,
  name        TEXT NOT NULL UNIQUE,
  created_at  TEXT NOT NULL
) STRICT;

-- A bearer token is "st_<token_id>_<secret>". Only SHA-256(secret) is stored; the secret is
-- compared in constant time after looking the row up by its public token_id.
CREATE TABLE tokens (
  token_id      TEXT PRIMARY KEY,
  principal_id  INTEGER NOT NULL REFERENCES principals(id),
  secret_sha256 BLOB NOT NULL CHECK (length(secret_sha256) = 32),
  created_at    TEXT NOT NULL,
  revoked_at    TEXT
) STRICT;

CREATE TABLE sessions (
  id                 TEXT PRIMARY KEY,
  principal_id       INTEGER NOT NULL REFERENCES principals(id),
  model_type         TEXT NOT NULL,
  subject_id         TEXT NOT NULL,
  name               TEXT,
  space              TEXT NOT NULL CHECK (json_valid(space)),
  safety             TEXT NOT NULL CHECK (json_valid(safety)),
  lambda             REAL NOT NULL,
  seed               INTEGER NOT NULL,
  state              TEXT NOT NULL CHECK (state IN ('active', 'archived')),
  create_sha256      BLOB NOT NULL,
  observation_count  INTEGER NOT NULL DEFAULT 0,
  created_at         TEXT NOT NULL,
  updated_at         TEXT NOT NULL,
  UNIQUE (principal_id, name)
) STRICT;
CREATE INDEX sessions_by_principal ON sessions (principal_id, subject_id);

-- Suggestions carry the engine's full provenance record (JSON) and a lease; at most one pending
-- suggestion per session.
CREATE TABLE suggestions (
  id                TEXT PRIMARY KEY,
  session_id        TEXT NOT NULL REFERENCES sessions(id),
  seq               INTEGER NOT NULL,
  state             TEXT NOT NULL CHECK (state IN ('pending', 'consumed', 'expired')),
  setting           TEXT NOT NULL CHECK (json_valid(setting)),
  provenance        TEXT NOT NULL CHECK (json_valid(provenance)),
  milp_lp           TEXT,
  idempotency_key   TEXT,
  lease_expires_at  TEXT NOT NULL,
  created_at        TEXT NOT NULL,
  UNIQUE (session_id, seq),
  UNIQUE (session_id, idempotency_key)
) STRICT;
CREATE UNIQUE INDEX suggestions_one_pending ON suggestions (session_id) WHERE state = 'pending';

CREATE TABLE observations (
  id               TEXT PRIMARY KEY,
  session_id       TEXT NOT NULL REFERENCES sessions(id),
  seq              INTEGER NOT NULL,
  setting          TEXT NOT NULL CHECK (json_valid(setting)),
  outcome          TEXT CHECK (outcome IS NULL OR json_valid(outcome)),
  status           TEXT NOT NULL CHECK (status IN ('completed', 'failed', 'aborted', 'adverse')),
  suggestion_id    TEXT REFERENCES suggestions(id),
  idempotency_key  TEXT,
  request_sha256   BLOB NOT NULL,
  created_at       TEXT NOT NULL,
  UNIQUE (session_id, seq),
  UNIQUE (session_id, idempotency_key)
) STRICT;

-- Append-only: who did what, when, under which request id.
CREATE TABLE audit_log (
  id            INTEGER PRIMARY KEY,
  at            TEXT NOT NULL,
  principal_id  INTEGER REFERENCES principals(id),
  action        TEXT NOT NULL,
  resource      TEXT,
  request_id    TEXT,
  detail        TEXT CHECK (detail IS NULL OR json_valid(detail))
) STRICT;
CREATE TRIGGER audit_log_no_update BEFORE UPDATE ON audit_log
BEGIN SELECT RAISE(ABORT, 'audit_log is append-only'); END;
CREATE TRIGGER audit_log_no_delete BEFORE DELETE ON audit_log
BEGIN SELECT RAISE(ABORT, 'audit_log is append-only'); END;
