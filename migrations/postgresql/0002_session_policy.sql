-- 0002 (PostgreSQL): the acquisition policy a session asks with; see migrations/sqlite/0002.
ALTER TABLE sessions ADD COLUMN policy text NOT NULL DEFAULT 'meta';
