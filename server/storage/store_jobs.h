// server/storage/store_jobs.h — the SQL behind Store (internal to server/storage).
//
// Each function runs on a Connection it is handed: a writer job inside the group-commit
// SAVEPOINT (GroupCommitWriter), or a read inside Store's read transaction. They hold no
// state; errors are the Store's (store.h). Split by table family:
//   face_rows.cpp          faces, aggregates, the training fingerprint
//   response_ingest.cpp    responses: idempotency, conflicts, aggregate deltas
//   record_rows.cpp        model versions and rigs
//
// Thread-safety: free functions on a connection the caller uses exclusively.
#ifndef SMILED_SERVER_STORAGE_STORE_JOBS_H_
#define SMILED_SERVER_STORAGE_STORE_JOBS_H_

#include <cstdint>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "server/storage/sqlite.h"
#include "server/storage/types.h"
#include "smiled/status.h"

namespace smiled::server::storage::jobs {

// Prepares (cached) and runs one statement without results.
Status ExecCached(Connection& c, std::string_view sql);

// ---- faces (face_rows.cpp) -------------------------------------------------------------

// All faces (ordered by id) with aggregates and intent counts.
Result<std::vector<FaceWithAggregate>> LoadFaces(Connection& c);
// One face with aggregate and intents; nullopt if absent.
Result<std::optional<FaceWithAggregate>> LoadFace(Connection& c, const std::string& id);
// The `limit` least-rated faces `participant_id` has not rated (ties: smallest id), in
// that order; empty if none.
Result<std::vector<FaceWithAggregate>> LoadSurveyNext(Connection& c,
                                                      const std::string& participant_id, int limit);
// Store::SurveyNextFor's read (see store.h).
Result<SurveyNextResult> LoadSurveyNextFor(Connection& c, const std::string& participant_id,
                                           int limit, const std::vector<std::string>& first,
                                           const std::set<std::string>& excluded);
// Every face, the participant's unrated ones in LoadSurveyNext's order, and its count.
Result<SurveyCandidates> LoadSurveyCandidates(Connection& c, const std::string& participant_id);
// See Store::CreateAdaptiveFace (inside the writer's transaction).
Result<AdaptiveFaceResult> CreateAdaptiveFace(Connection& c, const AdaptiveFaceRequest& request,
                                              const std::string& now);
// The ids of `ids` that are not faces, in order, each once.
Result<std::vector<std::string>> LoadMissingFaces(Connection& c,
                                                  const std::vector<std::string>& ids);
Result<Counts> LoadCounts(Connection& c);
// The trainer's input, canonically hashed: "v1-r<responses>-<16 hex digits>".
std::string Fingerprint(const std::vector<FaceWithAggregate>& faces, std::int64_t responses);
Result<UpsertFacesResult> UpsertFaces(Connection& c, const std::vector<Face>& faces,
                                      const std::string& now);

// ---- responses (response_ingest.cpp) -----------------------------------------------------

// Lower-cases ASCII letters: the canonical form of a UUID.
std::string CanonicalResponseId(std::string_view id);
// Inserts `responses` (see Store::InsertResponses); conflicts go to `*conflicts` (not null).
Result<InsertResponsesResult> InsertResponses(Connection& c, const std::vector<Response>& responses,
                                              const std::string& received_at,
                                              std::vector<ResponseConflict>* conflicts);

// ---- models and rigs (record_rows.cpp) ---------------------------------------------------

Result<std::int64_t> SaveModel(Connection& c, const ModelRecord& m);
Result<std::optional<ModelRecord>> LoadLatestModel(Connection& c);
Result<std::optional<ModelRecord>> LoadModel(Connection& c, std::int64_t version);
Result<std::vector<ModelInfo>> LoadModels(Connection& c);
Result<bool> PutRig(Connection& c, const Rig& r);  // true if new
Result<std::optional<Rig>> LoadRig(Connection& c, const std::string& id);
Result<std::vector<RigInfo>> LoadRigs(Connection& c);
Result<bool> DeleteRig(Connection& c, const std::string& id);  // true if it existed
Result<bool> PutRigAsset(Connection& c, const RigAsset& a);    // true if stored
Result<std::optional<RigAsset>> LoadRigAsset(Connection& c, const std::string& rig_id);

}  // namespace smiled::server::storage::jobs

#endif  // SMILED_SERVER_STORAGE_STORE_JOBS_H_
