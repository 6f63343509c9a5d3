-- 0003 (PostgreSQL): the readiness probe's one row (server/store/health_probe.h). Every replica
-- rewrites it: a committed write through the replica's own connection to the server.
CREATE TABLE health_probe (
  id          bigint PRIMARY KEY CHECK (id = 1),
  checked_at  text NOT NULL,
  probes      bigint NOT NULL DEFAULT 0
);
INSERT INTO health_probe (id, checked_at) VALUES (1, '');
