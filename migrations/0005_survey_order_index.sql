-- 0005_survey_order_index.sql — the survey's order as an index (issue 15).
--
-- GET /v1/survey/next hands out the faces a participant has not rated, least rated first
-- (ties: smallest id). With this index the store walks face_aggregates in that order and
-- stops once it has the faces it needs (Store::SurveyNextFor), instead of reading and
-- sorting every face per call. Every face has its aggregate row (UpsertFaces creates it
-- with n = 0 in the face's transaction); the INSERT restates that for any database, so the
-- order over face_aggregates is the order over faces. Applied in one transaction with
-- PRAGMA user_version = 5. IF NOT EXISTS: a database whose user_version was set back (as
-- tests do to replay earlier upgrades) already has the index.

INSERT OR IGNORE INTO face_aggregates (face_id) SELECT id FROM faces;

CREATE INDEX IF NOT EXISTS face_aggregates_by_n ON face_aggregates (n, face_id);
