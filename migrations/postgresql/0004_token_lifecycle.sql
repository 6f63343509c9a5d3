-- 0004 (PostgreSQL): the token lifecycle; see migrations/sqlite/0004.
ALTER TABLE tokens ADD COLUMN name text CHECK (name IS NULL OR char_length(name) BETWEEN 1 AND 128);
ALTER TABLE tokens ADD COLUMN scope text NOT NULL DEFAULT 'admin'
  CHECK (scope IN ('read', 'clinician', 'admin'));
ALTER TABLE tokens ADD COLUMN expires_at text;
ALTER TABLE tokens ADD COLUMN last_used_at text;
