-- 0002_response_ids_shown_ms.sql — canonical (lower-case) response ids, and shown_ms.
--
-- Response ids are UUIDs, which are case-insensitive; before this version they were
-- compared with case, so the same UUID sent in lower and upper case could be stored twice
-- (issue 14). Here:
--   1. of the rows whose ids differ only by case, the first stored (lowest seq) is kept
--      and the later ones are deleted: deterministic, and it is the row every replay was
--      compared against;
--   2. the kept ids are lower-cased (the store lower-cases ids from now on);
--   3. the aggregates (face_aggregates, face_intents) of the faces that lost a row are
--      recomputed from their remaining responses;
--   4. responses get `shown_ms`: how long the face was shown before the rating, in ms
--      (issue 18), NULL when the client did not send it.
-- Applied in one transaction with PRAGMA user_version = 2 (server/storage/migrations.cpp).

CREATE TEMP TABLE m0002_dropped AS
  SELECT seq, face_id FROM responses
  WHERE seq NOT IN (SELECT MIN(seq) FROM responses GROUP BY lower(id));

DELETE FROM responses WHERE seq IN (SELECT seq FROM temp.m0002_dropped);

UPDATE responses SET id = lower(id) WHERE id <> lower(id);

-- (n, mean, m2) as Welford would have them (m2 = sum of squared deviations from the
-- mean, two-pass), and the exact sums.
CREATE TEMP TABLE m0002_means AS
  SELECT face_id, AVG(quality) AS mu FROM responses
  WHERE face_id IN (SELECT face_id FROM temp.m0002_dropped) GROUP BY face_id;

UPDATE face_aggregates SET
  n = (SELECT count(*) FROM responses r WHERE r.face_id = face_aggregates.face_id),
  mean = (SELECT COALESCE(AVG(r.quality), 0.0) FROM responses r
          WHERE r.face_id = face_aggregates.face_id),
  m2 = (SELECT COALESCE(SUM((r.quality - m.mu) * (r.quality - m.mu)), 0.0)
        FROM responses r JOIN temp.m0002_means m ON m.face_id = r.face_id
        WHERE r.face_id = face_aggregates.face_id),
  sum_quality = (SELECT COALESCE(SUM(r.quality), 0) FROM responses r
                 WHERE r.face_id = face_aggregates.face_id),
  sum_quality_sq = (SELECT COALESCE(SUM(r.quality * r.quality), 0) FROM responses r
                    WHERE r.face_id = face_aggregates.face_id)
WHERE face_id IN (SELECT face_id FROM temp.m0002_dropped);

DELETE FROM face_intents WHERE face_id IN (SELECT face_id FROM temp.m0002_dropped);
INSERT INTO face_intents (face_id, intent, n)
  SELECT face_id, intent, count(*) FROM responses
  WHERE face_id IN (SELECT face_id FROM temp.m0002_dropped)
  GROUP BY face_id, intent;

DROP TABLE temp.m0002_means;
DROP TABLE temp.m0002_dropped;

ALTER TABLE responses ADD COLUMN shown_ms INTEGER CHECK (shown_ms IS NULL OR shown_ms >= 0);
