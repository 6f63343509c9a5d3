-- 0004: the token lifecycle. A token gets a human name (a label; the principal stays who it acts
-- as), a scope, an optional expiry and the time it was last used.
--   scope:        read (GET only) | clinician (sessions, observations, suggestions) | admin (all)
--   expires_at:   ISO-8601 UTC like every other time column; NULL never expires
--   last_used_at: recorded at most once a minute per token (see Api::Authenticate), so it is
--                 accurate to about a minute, not to the request
-- Tokens issued before this migration keep the access they had: scope admin, no expiry. The
-- column default exists only for those rows; the repository always names the scope.
ALTER TABLE tokens ADD COLUMN name TEXT CHECK (name IS NULL OR length(name) BETWEEN 1 AND 128);
ALTER TABLE tokens ADD COLUMN scope TEXT NOT NULL DEFAULT 'admin'
  CHECK (scope IN ('read', 'clinician', 'admin'));
ALTER TABLE tokens ADD COLUMN expires_at TEXT;
ALTER TABLE tokens ADD COLUMN last_used_at TEXT;
