-- 0001_init.sql — smiled's initial schema (DESIGN §7).
--
-- Applied by server/storage/migrations.cpp inside one transaction, which also sets
-- PRAGMA application_id (smiled's magic, so foreign files are refused) and
-- PRAGMA user_version = 1. Timestamps are RFC 3339 UTC text ("2026-12-12T10:15:00Z").
-- Tables are STRICT: a value of the wrong type is an error, never silently coerced.

-- Key-value facts about this database (e.g. when it was created, by which version).
CREATE TABLE meta (
  key   TEXT PRIMARY KEY,
  value TEXT NOT NULL
) STRICT, WITHOUT ROWID;

-- Stimuli: a face is a point of facial space (DESIGN §2) with an admin-given label.
CREATE TABLE faces (
  id                   TEXT PRIMARY KEY,
  label                TEXT NOT NULL DEFAULT '',
  lip_corner_angle     REAL NOT NULL,
  lip_corner_extension REAL NOT NULL,
  dental_show          REAL NOT NULL,
  created_at           TEXT NOT NULL,
  updated_at           TEXT NOT NULL
) STRICT;

-- Survey answers. `seq` is the arrival order; `id` is the client-made UUID that makes
-- retries idempotent (same id + same content = duplicate, other content = conflict).
CREATE TABLE responses (
  seq            INTEGER PRIMARY KEY,
  id             TEXT NOT NULL UNIQUE,
  face_id        TEXT NOT NULL REFERENCES faces(id),
  participant_id TEXT NOT NULL,
  quality        INTEGER NOT NULL,
  intent         TEXT NOT NULL,
  created_at     TEXT NOT NULL,
  received_at    TEXT NOT NULL
) STRICT;
-- survey/next: "has this participant rated this face?"
CREATE INDEX responses_by_participant ON responses(participant_id, face_id);

-- Per-face running aggregate of the quality scores, updated in the same transaction as
-- the inserts into `responses`. (n, mean, m2) is Welford's form (variance = m2 / (n-1));
-- the integer sums are exact and order-independent, and feed the data fingerprint.
CREATE TABLE face_aggregates (
  face_id        TEXT PRIMARY KEY REFERENCES faces(id),
  n              INTEGER NOT NULL DEFAULT 0,
  mean           REAL NOT NULL DEFAULT 0,
  m2             REAL NOT NULL DEFAULT 0,
  sum_quality    INTEGER NOT NULL DEFAULT 0,
  sum_quality_sq INTEGER NOT NULL DEFAULT 0
) STRICT, WITHOUT ROWID;

-- Per-face counts of the emotional intents, same transaction as the inserts.
CREATE TABLE face_intents (
  face_id TEXT NOT NULL REFERENCES faces(id),
  intent  TEXT NOT NULL,
  n       INTEGER NOT NULL,
  PRIMARY KEY (face_id, intent)
) STRICT, WITHOUT ROWID;

-- Published model versions: the trainer's JSON document, opaque to storage, and the
-- fingerprint of the data it was trained on.
CREATE TABLE models (
  version     INTEGER PRIMARY KEY,
  created_at  TEXT NOT NULL,
  fingerprint TEXT NOT NULL,
  json        TEXT NOT NULL
) STRICT;

-- Registered rigs: `format` names the payload ("compact-json", "glb", ...), `data` holds
-- it as given (opaque to storage).
CREATE TABLE rigs (
  id         TEXT PRIMARY KEY,
  name       TEXT NOT NULL,
  format     TEXT NOT NULL,
  data       BLOB NOT NULL,
  created_at TEXT NOT NULL
) STRICT;
