-- 0006: a session's audit trail (GET /v1/sessions/{id}/audit) is read through one index instead
-- of a scan of the whole log. The log grows by a row for every read of a session's data, so
-- without it each page of one session's trail read every row written before it (1 M rows:
-- about 4 s a page on a loaded machine). The key is the session a row is about: its detail's
-- session_id (observations, suggestions, reads of one suggestion), else its resource (the
-- session's own rows); store::ListSessionAudit queries exactly this expression.
CREATE INDEX audit_log_session
  ON audit_log (coalesce(json_extract(detail, '$.session_id'), resource), id);
