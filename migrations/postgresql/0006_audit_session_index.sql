-- 0006 (PostgreSQL): a session's audit trail read through one index; see migrations/sqlite/0006.
-- The key is store::ListSessionAudit's expression (dialect.h SqlJsonField).
CREATE INDEX audit_log_session
  ON audit_log ((coalesce((detail ->> 'session_id'), resource)), id);
