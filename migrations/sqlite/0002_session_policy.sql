-- 0002: the acquisition policy a session asks with (an ADMETS policy name, validated when the
-- session is created). Sessions created before this migration use the default, the meta-learned
-- policy ("meta").
ALTER TABLE sessions ADD COLUMN policy TEXT NOT NULL DEFAULT 'meta';
