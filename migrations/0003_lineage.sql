-- 0003_lineage.sql — the database's lineage id (issue 17, DESIGN §10, §14).
--
-- A random 128-bit id (32 lower-case hex digits) made once, when the database is created
-- (every new database runs this file too) or, for a database made by an earlier release,
-- when it is upgraded. It names this database's history of model versions: replicas
-- compare it on every poll, so a primary replaced on the same address by one with another
-- database (a lost volume, a restore, a failover) is never taken for the one they synced
-- from. It is never changed afterwards; a copy of the file keeps it (a copy has the same
-- history). Applied in one transaction with PRAGMA user_version = 3.

INSERT OR IGNORE INTO meta (key, value) VALUES ('lineage', lower(hex(randomblob(16))));
