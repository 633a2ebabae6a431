#!/usr/bin/env bash
# Stateless replicas (DESIGN §10): `serve --replica-of` opens no database, is not ready
# until the primary's first snapshot arrived, then answers generation byte-identically to
# the primary, follows new versions within its poll interval, keeps serving the last good
# model when the primary dies (kill -9), and answers 421 (problem+json naming the primary)
# on every route that needs the primary's database. Rigs registered on the primary are
# served by the replica (fetched once, byte-identical answers; a deletion reaches it within
# a poll), and a primary that comes back with another database is followed: the replica
# drops every version it held (issue 17).
source "$(dirname "$0")/lib.sh"

REPLICA_PID=""
stop_replica() {
  if [[ -n $REPLICA_PID ]] && kill -0 "$REPLICA_PID" 2>/dev/null; then
    kill -TERM "$REPLICA_PID" 2>/dev/null || true
    wait "$REPLICA_PID" 2>/dev/null || true
  fi
  REPLICA_PID=""
}
trap 'stop_replica; cleanup' EXIT

PORT=$(free_port)
PRIMARY="http://127.0.0.1:$PORT"
RPORT=$(free_port)
REPLICA="http://127.0.0.1:$RPORT"
mkdir -p "$WORK/replica-cwd"

on_replica() {  # on_replica METHOD PATH [curl args...]: `call` against the replica
  local saved=$BASE
  BASE=$REPLICA
  call "$@"
  BASE=$saved
}

# wait_for SECONDS COMMAND...: polls every 0.1 s until COMMAND succeeds.
wait_for() {
  local limit=$1
  shift
  local end=$((SECONDS + limit))
  while ((SECONDS < end)); do
    if "$@"; then return 0; fi
    sleep 0.1
  done
  return 1
}
replica_ready() { on_replica GET /readyz; [[ $STATUS == 200 ]]; }
replica_serves() { on_replica GET /v1/model; [[ $STATUS == 200 && $(jqb .version) == "$1" ]]; }
replica_stale() { on_replica GET /readyz; [[ $(jqb .replica.state) == stale ]]; }

# ---- an empty primary URL is a configuration error, not a second primary ----------------
# (found by probing: SMILED_REPLICA_OF= started a primary with a new smiled.db in the cwd)
mkdir -p "$WORK/empty-replica-of"
empty_env_refused() {
  (cd "$WORK/empty-replica-of" && SMILED_REPLICA_OF= timeout 10 "$SMILED_BIN" serve \
    --bind 127.0.0.1 --port 0 >"$WORK/empty-env.log" 2>&1)
  local rc=$?
  [[ $rc == 2 ]] && grep -q "SMILED_REPLICA_OF is set but empty" "$WORK/empty-env.log"
}
empty_flag_refused() {
  (cd "$WORK/empty-replica-of" && timeout 10 "$SMILED_BIN" serve --bind 127.0.0.1 --port 0 \
    --replica-of "" >"$WORK/empty-flag.log" 2>&1)
  local rc=$?
  [[ $rc != 0 && $rc != 124 ]] && grep -q "must not be empty" "$WORK/empty-flag.log"
}
check "SMILED_REPLICA_OF set but empty: exit 2 with the reason" empty_env_refused
check "--replica-of \"\": refused with the reason" empty_flag_refused
check "neither made a database" test -z "$(ls -A "$WORK/empty-replica-of")"

# ---- a replica before its primary exists: alive, not ready --------------------------------
(cd "$WORK/replica-cwd" && exec "$SMILED_BIN" serve --bind 127.0.0.1 --port "$RPORT" \
  --replica-of "$PRIMARY" --replica-poll 1) >>"$WORK/replica.log" 2>&1 &
REPLICA_PID=$!
check "replica becomes healthy" wait_for 30 curl -fsS -o /dev/null "$REPLICA/healthz"
on_replica GET /readyz
expect_problem 503 "replica readyz before any snapshot"
check "not-ready problem type" test "$(jqb .type)" = "urn:smiled:problem:not-ready"
check "readyz names the primary" test "$(jqb .replica.primary)" = "$PRIMARY"
check "readyz says waiting" test "$(jqb .replica.state)" = waiting
on_replica GET "/v1/smiles?level=High&count=1&seed=1"
expect_problem 503 "replica smiles before a snapshot"

# ---- the primary comes up; the replica follows ------------------------------------------
start_server --demo
call GET /v1/model
expect_status 200 "primary model"
V1=$(jqb .version)
check "replica becomes ready" wait_for 60 replica_ready
check "replica serves the primary's version" test "$(jqb .model_version)" = "$V1"
check "replica readyz says synced" test "$(jqb .replica.state)" = synced
check "replica created no file (no database)" test -z "$(ls -A "$WORK/replica-cwd")"

Q="/v1/smiles?level=High&count=25&seed=42"
call GET "$Q"
expect_status 200 "primary smiles"
P_SMILES=$BODY
on_replica GET "$Q"
expect_status 200 "replica smiles"
check "replica smiles are byte-identical to the primary's" test "$BODY" = "$P_SMILES"
Q2="/v1/smiles?level=1&count=10&seed=7&m=5&n=4&t=0.25&r=auto"
call GET "$Q2"
P2=$BODY
on_replica GET "$Q2"
check "identical with PVL overrides" test "$BODY" = "$P2"
# The perception model is part of the snapshot (issue 13): rebuilt from θ, not refitted.
for q in "/v1/predict?lip_corner_angle=8&lip_corner_extension=0.46&dental_show=0.08" \
         "/v1/smiles?level=Medium&count=10&seed=5&region=perception&min_confidence=0.8"; do
  call GET "$q"
  expect_status 200 "primary $q"
  P4=$BODY
  on_replica GET "$q"
  expect_status 200 "replica $q"
  check "identical on the replica: $q" test "$BODY" = "$P4"
done
call GET "/v1/model/tradeoff?level=High&m_min=2&m_max=6"
P3=$(jq -c 'del(.seconds, .holdout_seconds, .estimated_seconds)' <<<"$BODY")
on_replica GET "/v1/model/tradeoff?level=High&m_min=2&m_max=6"
expect_status 200 "replica tradeoff"
check "identical trade-off curve" test "$(jq -c 'del(.seconds, .holdout_seconds, .estimated_seconds)' <<<"$BODY")" = "$P3"

call GET "/v1/model/versions/$V1"
P_DOC=$BODY
P_ETAG=$(grep -i '^etag:' <<<"$HEADERS" | cut -d' ' -f2- | tr -d '\r')
on_replica GET "/v1/model/versions/$V1"
expect_status 200 "replica snapshot by version"
check "replica snapshot is the primary's document" test "$BODY" = "$P_DOC"
R_ETAG=$(grep -i '^etag:' <<<"$HEADERS" | cut -d' ' -f2- | tr -d '\r')
check "replica ETag equals the primary's" test "$R_ETAG" = "$P_ETAG"
on_replica GET "/v1/model/versions/$V1" -H "If-None-Match: $P_ETAG"
expect_status 304 "conditional GET on the replica"
on_replica GET /v1/model/versions/0
expect_problem 422 "version 0 on the replica"
on_replica GET /v1/model/versions/987654
expect_problem 404 "unknown version on the replica"

# Inline-rig solves need no database (the synthetic rig of the solver tests).
RIG_FILE="${SMILED_SOURCE_DIR:-$(dirname "$0")/../..}/tests/data/solver_synthetic_rig.json"
jq -c . "$RIG_FILE" >"$WORK/rig.json"
# Points of /v1/smiles carry confidence and quality (issue 13); a solve target is the features.
TARGETS=$(jq -c '[.points[0], .points[1]] | map({lip_corner_angle, lip_corner_extension, dental_show})' <<<"$P_SMILES")
SOLVE="{\"rig\": $(jq -c . "$WORK/rig.json"), \"targets\": $TARGETS}"
call POST /v1/solve -H 'Content-Type: application/json' -d "$SOLVE"
expect_status 200 "primary inline solve"
P_SOLVE=$BODY
on_replica POST /v1/solve -H 'Content-Type: application/json' -d "$SOLVE"
expect_status 200 "replica inline solve"
check "replica solve equals the primary's" test "$BODY" = "$P_SOLVE"
on_replica GET "/v1/render.svg?lip_corner_angle=8&lip_corner_extension=0.46&dental_show=0.08"
expect_status 200 "replica renders a face"

# ---- rigs on the replica (DESIGN §14): fetched from the primary once, same answers --------
call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$WORK/rig.json"
expect_status 201 "rig registered on the primary"
RIG=$(jqb .id)
RQ="/v1/rigs/$RIG/smiles?level=High&count=10&seed=42"
call GET "$RQ"
expect_status 200 "primary rig smiles"
P_RIG=$BODY
for i in 1 2 3; do
  on_replica GET "$RQ"
  expect_status 200 "replica rig smiles ($i)"
  check "replica rig smiles are byte-identical to the primary's ($i)" test "$BODY" = "$P_RIG"
done
RSOLVE="{\"targets\": $TARGETS}"
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d "$RSOLVE"
expect_status 200 "primary rig solve"
P_RSOLVE=$BODY
on_replica POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d "$RSOLVE"
expect_status 200 "replica rig solve"
check "replica rig solve equals the primary's" test "$BODY" = "$P_RSOLVE"
call GET "/v1/rigs/$RIG"
P_RIGDOC=$BODY
on_replica GET "/v1/rigs/$RIG"
check "replica GET /v1/rigs/{id} equals the primary's" test "$BODY" = "$P_RIGDOC"
on_replica GET /metrics
check "the replica fetched the rig once" grep -q '^smiled_replica_rig_fetches_total 1$' <<<"$BODY"
on_replica GET "/v1/rigs/rig_0123456789abcdef/smiles?level=High"
expect_problem 404 "a rig the primary does not have is 404 on the replica"
call GET "/v1/rigs/$RIG?include=content"
expect_status 200 "the primary's full-content route (open mode: admin)"
check "its content hashes to the id" test \
  "rig_$( (printf 'json\n'; jq -j .content <<<"$BODY") | sha256sum | cut -c1-60)" = "$RIG"
on_replica GET "/v1/rigs/$RIG?include=content"
expect_problem 421 "include=content on a replica"
# Deleted on the primary: not served by the replica after its next poll (1 s).
call POST /v1/rigs -H 'Content-Type: application/json' \
  --data-binary "$(jq -c '.name = "to-delete"' "$WORK/rig.json")"
expect_status 201 "a second rig on the primary"
DRIG=$(jqb .id)
on_replica GET "/v1/rigs/$DRIG/smiles?level=High&seed=1"
expect_status 200 "the replica serves the second rig"
call DELETE "/v1/rigs/$DRIG"
expect_status 204 "rig deleted on the primary"
rig_gone() { on_replica GET "/v1/rigs/$DRIG/smiles?level=High&seed=1"; [[ $STATUS == 404 ]]; }
check "the deleted rig is 404 on the replica within 3 s (poll 1 s)" wait_for 3 rig_gone
on_replica GET "$RQ"
check "the other rig is still served after the deletion" test "$BODY" = "$P_RIG"

# ---- what a replica refuses: 421, naming the primary ------------------------------------
expect_replica_refusal() {  # expect_replica_refusal "description"
  expect_problem 421 "$1"
  check "$1: read-only problem type" test "$(jqb .type)" = "urn:smiled:problem:replica-read-only"
  check "$1: names the primary" test "$(jqb .primary)" = "$PRIMARY"
}
RESP='{"responses":[{"id":"61111111-2222-4333-8444-555555555555","face_id":"f001","participant_id":"p-r","quality":5,"intent":"happy","created_at":"2026-12-12T10:15:00Z"}]}'
on_replica POST /v1/responses -H 'Content-Type: application/json' -d "$RESP"
expect_replica_refusal "POST /v1/responses on a replica"
on_replica PUT /v1/faces/f900 -H 'Content-Type: application/json' \
  -d '{"features":{"lip_corner_angle":1,"lip_corner_extension":0.4,"dental_show":0}}'
expect_replica_refusal "PUT /v1/faces on a replica"
on_replica POST /v1/model/retrain
expect_replica_refusal "retrain on a replica"
on_replica POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$WORK/rig.json"
expect_replica_refusal "POST /v1/rigs on a replica"
on_replica DELETE /v1/rigs/rig_0123456789abcdef
expect_replica_refusal "DELETE rig on a replica"
on_replica GET /v1/rigs
expect_replica_refusal "GET /v1/rigs (the list) on a replica"
for path in /v1/faces /v1/faces/f000 "/v1/survey/next?participant_id=p1" /v1/model/versions /survey/; do
  on_replica GET "$path"
  expect_replica_refusal "GET $path on a replica"
done
call GET /v1/model/versions
check "the primary still has the version list" test "$STATUS" = 200

# Every route the primary registers answers on the replica without a 5xx (handlers that
# would need a database are all shadowed).
while read -r method template _; do
  path=${template//\{v\}/$V1}
  path=${path//\{id\}/f000}
  path=${path//\{asset\}/index.html}
  args=()
  [[ $method == POST || $method == PUT ]] && args=(-H 'Content-Type: application/json' -d '{}')
  on_replica "$method" "$path" "${args[@]}"
  check "replica $method $template answers below 500" test "$STATUS" -lt 500
done < <("$SMILED_BIN" routes)
check "replica still alive after every route" kill -0 "$REPLICA_PID"

# ---- a new version on the primary reaches the replica within the poll interval ----------
"$SMILED_BIN" simulate --seed 99 --participants 40 --responses 400 >"$WORK/more.json"
# New participants (a participant rates a face once, issue 15).
jq -c '{responses: [.responses[] | .participant_id += "-s99"]}' "$WORK/more.json" >"$WORK/more-batch.json"
call POST /v1/responses -H 'Content-Type: application/json' --data-binary @"$WORK/more-batch.json"
expect_status 200 "more responses on the primary"
check "new responses accepted" test "$(jqb .accepted)" -gt 0
call POST /v1/model/retrain
# The debounced retrain may already have published the new data (200 then).
check "retrain published (201) or already current (200)" test "$STATUS" = 201 -o "$STATUS" = 200
V2=$(jqb .version)
check "a newer version" test "$V2" -gt "$V1"
t0=$(date +%s%N)
check "replica serves version $V2 within 3 s (poll 1 s)" wait_for 3 replica_serves "$V2"
log "replica served version $V2 $(( ($(date +%s%N) - t0) / 1000000 )) ms after the primary published it"
call GET "$Q"
P_SMILES2=$BODY
on_replica GET "$Q"
check "identical smiles at the new version" test "$BODY" = "$P_SMILES2"
on_replica GET "$Q&model_version=$V1"
check "the replica still answers the old version pinned" test "$BODY" = "$P_SMILES"

# ---- the primary dies: the replica keeps serving the last good model ---------------------
stop_server KILL
check "replica notices the primary is gone" wait_for 10 replica_stale
check "still ready while stale" test "$STATUS" = 200
check "readyz reports the sync error" test "$(jqb '.replica.last_error | length > 0')" = true
on_replica GET "$Q"
expect_status 200 "replica smiles with the primary down"
check "same smiles with the primary down" test "$BODY" = "$P_SMILES2"
on_replica GET /v1/model
check "the replica serves version $V2 still" test "$(jqb .version)" = "$V2"
on_replica GET "$Q&model_version=987654"
check "an unknown pinned version with the primary down is 503 or 404" \
  test "$STATUS" = 503 -o "$STATUS" = 404
check "the replica logs that it serves the last good model" \
  grep -q 'still serving version' "$WORK/replica.log"
on_replica GET /metrics
check "metrics report the primary down" grep -q '^smiled_replica_primary_up 0' <<<"$BODY"
check "no crash" kill -0 "$REPLICA_PID"

# ---- another database on the same address (issue 17): the replica resyncs ---------------
# The primary comes back with a fresh database: its version 1 is not the one the replica
# held, and it has no version $V2. The replica must drop what it held.
DB="$WORK/other.db" start_server --demo
call GET /v1/model
expect_status 200 "the new primary's model"
NEW_V=$(jqb .version)
NEW_LINEAGE=$(jqb .replication.lineage)
check "the new database has its own lineage" test "${#NEW_LINEAGE}" = 32
replica_resynced() { on_replica GET /readyz; [[ $(jqb .replica.lineage) == "$NEW_LINEAGE" ]]; }
# Within the backoff the failed checks built up while the primary was down (at most 8 polls).
check "the replica follows the new lineage within 20 s" wait_for 20 replica_resynced
check "readyz says it resynced" grep -q 'lineage changed.*resynced' <<<"$(jqb .checks.lineage)"
check "readyz counts the resync" test "$(jqb .replica.resyncs)" = 1
check "readyz serves the new primary's version" test "$(jqb .model_version)" = "$NEW_V"
check "the replica warned" grep -q 'another database now' "$WORK/replica.log"
call GET "/v1/model/versions/$NEW_V"
P_NEW_DOC=$BODY
P_NEW_ETAG=$(grep -i '^etag:' <<<"$HEADERS" | cut -d' ' -f2- | tr -d '\r')
on_replica GET "/v1/model/versions/$NEW_V"
check "the replica's version $NEW_V is the new primary's" test "$BODY" = "$P_NEW_DOC"
check "with the new primary's ETag" test \
  "$(grep -i '^etag:' <<<"$HEADERS" | cut -d' ' -f2- | tr -d '\r')" = "$P_NEW_ETAG"
check "an ETag of another database differs" test "$P_NEW_ETAG" != "$P_ETAG"
for v in 2 3 "$V2"; do
  [[ $v == "$NEW_V" ]] && continue
  call GET "/v1/smiles?level=High&count=1&seed=1&model_version=$v"
  PS=$STATUS
  on_replica GET "/v1/smiles?level=High&count=1&seed=1&model_version=$v"
  check "model_version=$v: the replica answers as the new primary ($PS)" test "$STATUS" = "$PS"
done
call GET "$Q"
P_SMILES3=$BODY
on_replica GET "$Q"
check "smiles identical to the new primary's" test "$BODY" = "$P_SMILES3"
on_replica GET "$RQ"
expect_problem 404 "a rig of the old database is gone on the replica"
stop_server
check "no crash" kill -0 "$REPLICA_PID"
stop_replica
check "replica log has no error lines" bash -c "! grep -Eq '\\[(error|critical)\\]' '$WORK/replica.log'"

finish
