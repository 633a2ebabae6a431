// Model versions and rigs: opaque documents kept by key (store_jobs.h).
#include <fmt/format.h>

#include "server/storage/store_jobs.h"

namespace smiled::server::storage::jobs {

namespace {

ModelRecord ModelFromRow(const Statement& s) {
  ModelRecord m;
  m.version = s.ColumnInt(0);
  m.created_at = s.ColumnText(1);
  m.fingerprint = s.ColumnText(2);
  m.json = s.ColumnText(3);
  return m;
}

Result<bool> Exists(Connection& c, std::string_view sql, auto key) {
  auto s = c.Prepare(sql);
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, key);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  return *row;
}

}  // namespace

Result<std::int64_t> SaveModel(Connection& c, const ModelRecord& m) {
  std::int64_t version = m.version;
  if (version == 0) {
    auto next = c.QueryInt("SELECT COALESCE(MAX(version), 0) + 1 FROM models");
    if (!next) return Unexpected(next.error());
    version = *next;
  } else {
    auto taken = Exists(c, "SELECT 1 FROM models WHERE version = ?1", version);
    if (!taken) return Unexpected(taken.error());
    if (*taken) {
      return Unexpected(Status::AlreadyExists(
          fmt::format("model version {} is already stored", version), "version"));
    }
  }
  auto s = c.Prepare(
      "INSERT INTO models (version, created_at, fingerprint, json) VALUES (?1, ?2, ?3, ?4)");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, version).Bind(2, m.created_at).Bind(3, m.fingerprint).Bind(4, m.json);
  if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
  return version;
}

Result<std::optional<ModelRecord>> LoadLatestModel(Connection& c) {
  auto s = c.Prepare(
      "SELECT version, created_at, fingerprint, json FROM models ORDER BY version DESC LIMIT 1");
  if (!s) return Unexpected(s.error());
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  if (!*row) return std::optional<ModelRecord>{};
  return std::optional<ModelRecord>(ModelFromRow(**s));
}

Result<std::optional<ModelRecord>> LoadModel(Connection& c, std::int64_t version) {
  auto s =
      c.Prepare("SELECT version, created_at, fingerprint, json FROM models WHERE version = ?1");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, version);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  if (!*row) return std::optional<ModelRecord>{};
  return std::optional<ModelRecord>(ModelFromRow(**s));
}

Result<std::vector<ModelInfo>> LoadModels(Connection& c) {
  auto s = c.Prepare(
      "SELECT version, created_at, fingerprint, length(CAST(json AS BLOB)) FROM models ORDER "
      "BY version");
  if (!s) return Unexpected(s.error());
  std::vector<ModelInfo> out;
  for (;;) {
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) break;
    out.push_back(ModelInfo{(*s)->ColumnInt(0), (*s)->ColumnText(1), (*s)->ColumnText(2),
                            (*s)->ColumnInt(3)});
  }
  return out;
}

Result<bool> PutRig(Connection& c, const Rig& r) {
  auto exists = Exists(c, "SELECT 1 FROM rigs WHERE id = ?1", std::string_view(r.id));
  if (!exists) return Unexpected(exists.error());
  auto s = c.Prepare(
      "INSERT INTO rigs (id, name, format, data, created_at) VALUES (?1, ?2, ?3, ?4, ?5) "
      "ON CONFLICT (id) DO UPDATE SET name = excluded.name, format = excluded.format, "
      "data = excluded.data, created_at = excluded.created_at");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, r.id).Bind(2, r.name).Bind(3, r.format).BindBlob(4, r.data).Bind(5, r.created_at);
  if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
  return !*exists;
}

Result<std::optional<Rig>> LoadRig(Connection& c, const std::string& id) {
  auto s = c.Prepare("SELECT id, name, format, data, created_at FROM rigs WHERE id = ?1");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, id);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  if (!*row) return std::optional<Rig>{};
  return std::optional<Rig>(Rig{(*s)->ColumnText(0), (*s)->ColumnText(1), (*s)->ColumnText(2),
                                (*s)->ColumnBlob(3), (*s)->ColumnText(4)});
}

Result<std::vector<RigInfo>> LoadRigs(Connection& c) {
  auto s = c.Prepare("SELECT id, name, format, created_at, length(data) FROM rigs ORDER BY id");
  if (!s) return Unexpected(s.error());
  std::vector<RigInfo> out;
  for (;;) {
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) break;
    out.push_back(RigInfo{(*s)->ColumnText(0), (*s)->ColumnText(1), (*s)->ColumnText(2),
                          (*s)->ColumnText(3), (*s)->ColumnInt(4)});
  }
  return out;
}

Result<bool> DeleteRig(Connection& c, const std::string& id) {
  auto s = c.Prepare("DELETE FROM rigs WHERE id = ?1");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, id);
  if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
  return c.changes() > 0;
}

Result<bool> PutRigAsset(Connection& c, const RigAsset& a) {
  auto exists = Exists(c, "SELECT 1 FROM rigs WHERE id = ?1", std::string_view(a.rig_id));
  if (!exists) return Unexpected(exists.error());
  if (!*exists) return Unexpected(Status::NotFound(fmt::format("no rig '{}'", a.rig_id), "id"));
  auto s = c.Prepare(
      "INSERT INTO rig_assets (rig_id, mesh, glb) VALUES (?1, ?2, ?3) "
      "ON CONFLICT (rig_id) DO NOTHING");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, a.rig_id).Bind(2, a.mesh).BindBlob(3, a.glb);
  if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
  return c.changes() > 0;
}

Result<std::optional<RigAsset>> LoadRigAsset(Connection& c, const std::string& rig_id) {
  // One read: the rig and its asset together, so "no rig" and "a rig without a GLB" are
  // told apart in the same snapshot.
  auto s = c.Prepare(
      "SELECT a.mesh, a.glb, a.rig_id IS NULL FROM rigs r LEFT JOIN rig_assets a "
      "ON a.rig_id = r.id WHERE r.id = ?1");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, rig_id);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  if (!*row) return Unexpected(Status::NotFound(fmt::format("no rig '{}'", rig_id), "id"));
  if ((*s)->ColumnInt(2) != 0) return std::optional<RigAsset>{};
  return std::optional<RigAsset>(RigAsset{rig_id, (*s)->ColumnInt(0), (*s)->ColumnBlob(1)});
}

}  // namespace smiled::server::storage::jobs
