-- 0005 (PostgreSQL): what each suggestion spends of its session's risk budget; see
-- migrations/sqlite/0005 for the backfill's rule (the same rule here, in json operators).
ALTER TABLE suggestions ADD COLUMN risk_spends double precision NOT NULL DEFAULT 0;
UPDATE suggestions SET risk_spends = CASE
  WHEN json_typeof(provenance) <> 'object' THEN 0
  WHEN json_typeof(provenance -> 'risk') = 'object'
    THEN coalesce((provenance #>> '{risk,spends}')::double precision, 0)
  WHEN coalesce(provenance ->> 'safety_basis', 'certified') = 'certified'
    THEN coalesce((provenance ->> 'epsilon')::double precision, 0)
  ELSE 0
END;
