-- 0004_rig_assets.sql — the GLB a rig was registered from (issue 16, DESIGN §13 "glTF").
--
-- A rig registered from a GLB is stored as its compact JSON (rigs.data) and is served from
-- that; GET /v1/rigs/{id}/animations?format=gltf answers the rig's own asset with the clips
-- added, so the uploaded bytes and the mesh the rig was read from are kept here. One asset
-- per rig: the first upload's (a rig id names the compact JSON, and two GLBs that differ
-- only in what the rig does not read — textures, other meshes — give one rig). Deleting the
-- rig deletes its asset (foreign keys are on). Rigs registered from a GLB before this
-- version have no asset until the GLB is uploaded again. Applied in one transaction with
-- PRAGMA user_version = 4. IF NOT EXISTS: a database whose user_version was set back (as
-- tests do to replay earlier upgrades) already has the table.

CREATE TABLE IF NOT EXISTS rig_assets (
  rig_id TEXT PRIMARY KEY REFERENCES rigs (id) ON DELETE CASCADE,
  mesh   INTEGER NOT NULL,
  glb    BLOB NOT NULL
) STRICT;
