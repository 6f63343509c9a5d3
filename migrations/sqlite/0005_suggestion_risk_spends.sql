-- 0005: what each suggestion spends of its session's risk budget (Advice::risk_spends), stored
-- when the suggestion is, so an ask sums the consumed suggestions' spends with one aggregate
-- SELECT instead of reading and parsing every past provenance (the ask's cost grew with the
-- session's history).
--
-- The backfill is the rule the provenance of every suggestion stored so far follows (all are
-- ADMETS suggestions; AdmetsAdvisor::RiskSpentBy): risk.spends when it was made under a budget;
-- otherwise its epsilon when it was certified (one stored before declared-safe settings existed
-- has no safety_basis and was certified), 0 when declared safe.
ALTER TABLE suggestions ADD COLUMN risk_spends REAL NOT NULL DEFAULT 0;
UPDATE suggestions SET risk_spends = CASE
  WHEN json_type(provenance) <> 'object' THEN 0
  WHEN json_type(provenance, '$.risk') = 'object'
    THEN coalesce(json_extract(provenance, '$.risk.spends'), 0)
  WHEN coalesce(json_extract(provenance, '$.safety_basis'), 'certified') = 'certified'
    THEN coalesce(json_extract(provenance, '$.epsilon'), 0)
  ELSE 0
END;
