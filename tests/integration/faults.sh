#!/usr/bin/env bash
# Faults (issue 8, DESIGN §7): SIGTERM during load (in-flight requests finish, exit 0,
# "stopped cleanly"); databases that must be refused at start and left byte-identical (not
# SQLite, another application's SQLite, a truncated or newer smiled file); a read-only
# directory; a full disk (a small tmpfs: writes answer 503 and acknowledge nothing, and
# the server recovers once space is back); a port already taken; a missing directory.
# kill -9 durability is durability.sh's.
# The mount cases need root with CAP_SYS_ADMIN (mount -t tmpfs); they are skipped, saying
# so, where mounting is not allowed.
source "$(dirname "$0")/lib.sh"

PY=/usr/bin/python3
MOUNTS=()
faults_cleanup() {
  if [[ -n $SERVER_PID ]] && kill -0 "$SERVER_PID" 2>/dev/null; then
    kill -TERM "$SERVER_PID" 2>/dev/null || true
    wait "$SERVER_PID" 2>/dev/null || true
  fi
  SERVER_PID=""
  local m
  for m in "${MOUNTS[@]}"; do umount "$m" 2>/dev/null || umount -l "$m" 2>/dev/null || true; done
  cleanup
}
trap faults_cleanup EXIT

JSON=(-H 'Content-Type: application/json')
uuid() { "$PY" -c 'import uuid; print(uuid.uuid4())'; }
# batch N FACE: N fresh responses for FACE as a POST /v1/responses body, each by a new
# participant (a participant rates a face once, issue 15).
batch() {
  "$PY" - "$1" "$2" <<'PYEOF'
import json, sys, uuid
n, face = int(sys.argv[1]), sys.argv[2]
tag = uuid.uuid4().hex[:8]
print(json.dumps({"responses": [
    {"id": str(uuid.uuid4()), "face_id": face, "participant_id": "p-%s-%d" % (tag, i),
     "quality": 1 + i % 7, "intent": "happy", "created_at": "2026-12-12T10:15:00Z"}
    for i in range(n)]}))
PYEOF
}

# refused_at_start DESCRIPTION PATTERN DB [flags]: smiled serve must exit != 0 quickly,
# naming the problem (PATTERN, an extended regex) in its log.
refused_at_start() {
  local what=$1 pattern=$2 db=$3
  shift 3
  local port rc=0
  port=$(free_port)
  timeout 60 "$SMILED_BIN" serve --bind 127.0.0.1 --port "$port" --db "$db" "$@" \
    >"$WORK/refused.log" 2>&1 || rc=$?
  log "  $what -> exit $rc: $(grep -m1 -iE 'critical|error' "$WORK/refused.log" | cut -c1-220)"
  check "$what: exits with a non-zero code (got $rc)" test "$rc" -ne 0
  check "$what: did not hang (timeout would be 124)" test "$rc" -ne 124
  check "$what: says why (/$pattern/)" grep -qiE -- "$pattern" "$WORK/refused.log"
}
# unchanged DESCRIPTION FILE COPY: byte-identical, nothing written beside it.
# (SQLite may leave an empty -wal and a -shm index beside a WAL database it only read.)
unchanged() {
  check "$1: file byte-identical" cmp -s "$2" "$3"
  check "$1: no -journal, no WAL frames written" \
    bash -c '! test -e "$1-journal" && ! test -s "$1-wal"' _ "$2"
}

# ---- SIGTERM during load ---------------------------------------------------------------
log "SIGTERM during load"
start_server --demo --threads 4
call GET /v1/faces
FACE=$(jqb '.faces[0].id')
# In flight at TERM: a request whose headers arrived and whose body is still being sent.
batch 20 "$FACE" >"$WORK/inflight.json"
"$PY" - "$PORT" "$WORK/inflight.json" "$WORK/termed" >"$WORK/inflight.out" <<'PYEOF' &
import os, socket, sys, time
port, body, termed = int(sys.argv[1]), open(sys.argv[2], "rb").read(), sys.argv[3]
s = socket.create_connection(("127.0.0.1", port), timeout=20)
s.sendall(b"POST /v1/responses HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
          b"Connection: close\r\nContent-Length: %d\r\n\r\n" % len(body) + body[:50])
t0 = time.time()
while not os.path.exists(termed) and time.time() - t0 < 30:  # until SIGTERM was sent
    time.sleep(0.05)
time.sleep(0.3)
s.sendall(body[50:])
data = b""
while True:
    chunk = s.recv(65536)
    if not chunk:
        break
    data += chunk
print(data.split(b"\r\n", 1)[0].decode() if data else "NO ANSWER")
print(data.split(b"\r\n\r\n", 1)[-1].decode(errors="replace"))
PYEOF
inflight_pid=$!
# A stream of requests from 4 clients: every answer must be 200 (or a refused connection
# once the listener is closed: curl's 000), never a 5xx or a cut-off answer. A client
# stops at its first refused connection.
for c in 1 2 3 4; do batch 5 "$FACE" >"$WORK/load.$c.json"; done
load_pids=()
for c in 1 2 3 4; do
  (
    for i in $(seq 1 2000); do
      if ((i % 2)); then
        # Fresh ids each time would need a generator per request; duplicates are 200 too.
        code=$(curl -s -o /dev/null -w '%{http_code}' --max-time 20 -X POST "${JSON[@]}" \
          --data-binary @"$WORK/load.$c.json" "$BASE/v1/responses" || true)
      else
        code=$(curl -s -o /dev/null -w '%{http_code}' --max-time 20 \
          "$BASE/v1/smiles?level=High&count=5" || true)
      fi
      echo "$code"
      [[ $code == 000 ]] && break
    done >"$WORK/load.$c.codes"
  ) &
  load_pids+=($!)
done
# TERM once the load is flowing (some answers recorded), while requests are in flight.
for _ in $(seq 1 100); do
  (($(cat "$WORK"/load.*.codes 2>/dev/null | wc -l) >= 40)) && break
  sleep 0.1
done
kill -TERM "$SERVER_PID"
touch "$WORK/termed"
rc=0
wait "$SERVER_PID" || rc=$?
SERVER_PID=""
wait "$inflight_pid" || true
wait "${load_pids[@]}" || true
inflight_status=$(head -n 1 "$WORK/inflight.out")
log "  in-flight POST at SIGTERM -> '$inflight_status' $(tail -n 1 "$WORK/inflight.out")"
check "SIGTERM: the in-flight request finished with 200" grep -q ' 200 ' <<<"$inflight_status"
check "SIGTERM: it stored its 20 responses" \
  test "$(tail -n 1 "$WORK/inflight.out" | jq -r .accepted 2>/dev/null)" = 20
codes=$(cat "$WORK"/load.*.codes | sort | uniq -c | tr -s ' ' | tr '\n' ';')
log "  load around SIGTERM: $codes"
check "SIGTERM: some load requests were served" grep -q '^200$' "$WORK"/load.*.codes
check "SIGTERM: answers are 200 or a refused connection only ($codes)" \
  bash -c '! cat "$@" | grep -vqE "^(200|000)$"' _ "$WORK"/load.*.codes
check "SIGTERM: exit code 0 (got $rc)" test "$rc" = 0
check "SIGTERM: logs 'stopped cleanly'" grep -q 'stopped cleanly' "$WORK/server.log"
# The in-flight batch was really committed: replaying it finds 20 duplicates.
start_server
call POST /v1/responses "${JSON[@]}" --data-binary @"$WORK/inflight.json" --max-time 20
check "after restart: the in-flight batch is stored (duplicates 20)" test "$(jqb .duplicates)" = 20
stop_server

# ---- databases refused at start, untouched ----------------------------------------------
log "databases that must be refused"
head -c 65536 /dev/urandom >"$WORK/random.db"
cp "$WORK/random.db" "$WORK/random.db.orig"
refused_at_start "random bytes as the database" 'not a SQLite database|not a smiled' "$WORK/random.db"
unchanged "random bytes" "$WORK/random.db" "$WORK/random.db.orig"

printf 'SQLite format 3\0' >"$WORK/header.db"
head -c 4000 /dev/urandom >>"$WORK/header.db"
cp "$WORK/header.db" "$WORK/header.db.orig"
refused_at_start "SQLite header then random bytes" 'corrupt|malformed|not a|refuse' "$WORK/header.db"
unchanged "SQLite header + random" "$WORK/header.db" "$WORK/header.db.orig"

: >"$WORK/empty-file.db"
if command -v sqlite3 >/dev/null; then
  sqlite3 "$WORK/other.db" 'create table t(a); insert into t values (1);'
  cp "$WORK/other.db" "$WORK/other.db.orig"
  refused_at_start "another application's SQLite database" 'another application|not a smiled' \
    "$WORK/other.db"
  unchanged "foreign SQLite" "$WORK/other.db" "$WORK/other.db.orig"
  check "foreign SQLite: its table is still there" test "$(sqlite3 "$WORK/other.db" 'select a from t')" = 1

  # A smiled database with a schema from the future.
  "$SMILED_BIN" migrate --db "$WORK/future.db" >/dev/null
  sqlite3 "$WORK/future.db" 'PRAGMA user_version = 999;'
  cp "$WORK/future.db" "$WORK/future.db.orig"
  refused_at_start "a smiled database of a newer schema" 'newer|999|version' "$WORK/future.db"
  unchanged "newer schema" "$WORK/future.db" "$WORK/future.db.orig"
else
  log "  (no sqlite3: foreign and newer-schema cases skipped)"
fi

# A real smiled database, truncated to half, and one with its middle overwritten.
"$SMILED_BIN" migrate --db "$WORK/real.db" >/dev/null
DB="$WORK/real.db" start_server --demo
stop_server
size=$(stat -c %s "$WORK/real.db")
head -c $((size / 2)) "$WORK/real.db" >"$WORK/half.db"
cp "$WORK/half.db" "$WORK/half.db.orig"
refused_at_start "a smiled database truncated to half ($((size / 2)) of $size bytes)" \
  'corrupt|malformed|truncat|refuse' "$WORK/half.db"
unchanged "truncated smiled database" "$WORK/half.db" "$WORK/half.db.orig"
cp "$WORK/real.db" "$WORK/scribbled.db"
"$PY" - "$WORK/scribbled.db" <<'PYEOF'
import os, sys
p = sys.argv[1]
size = os.path.getsize(p)
with open(p, "r+b") as f:
    for off in range(8192, size - 4096, max(4096, size // 8)):
        f.seek(off + 100)
        f.write(os.urandom(2000))
PYEOF
cp "$WORK/scribbled.db" "$WORK/scribbled.db.orig"
refused_at_start "a smiled database with pages overwritten" 'corrupt|malformed|refuse' \
  "$WORK/scribbled.db"
unchanged "scribbled smiled database" "$WORK/scribbled.db" "$WORK/scribbled.db.orig"

# ---- paths that cannot work --------------------------------------------------------------
log "paths that cannot work"
refused_at_start "database in a missing directory" 'does not exist|no such' \
  "$WORK/missing/dir/smiled.db"
check "missing directory: not created" test ! -e "$WORK/missing"
mkdir -p "$WORK/isdir.db"
refused_at_start "database path is a directory" 'director|cannot open|unable' "$WORK/isdir.db"
refused_at_start "database under /proc" 'cannot open|unable|writable' /proc/smiled-faults.db

# ---- a port already taken ------------------------------------------------------------------
log "a port already taken"
start_server
taken=$PORT
rc=0
timeout 60 "$SMILED_BIN" serve --bind 127.0.0.1 --port "$taken" --db "$WORK/second.db" \
  >"$WORK/taken.log" 2>&1 || rc=$?
log "  second server on port $taken -> exit $rc: $(grep -m1 -iE 'critical|error' "$WORK/taken.log" | cut -c1-200)"
check "port taken: exit code != 0 (got $rc)" test "$rc" -ne 0
check "port taken: did not hang" test "$rc" -ne 124
check "port taken: the message names the address" grep -q "127.0.0.1:$taken" "$WORK/taken.log"
check "port taken: the message says it is in use" grep -qiE 'in use|taken|EADDRINUSE' "$WORK/taken.log"
call GET /healthz --max-time 10
expect_status 200 "port taken: the first server still serves"
stop_server
# A non-loopback bind without tokens is refused before the database is touched.
rc=0
timeout 60 "$SMILED_BIN" serve --bind 0.0.0.0 --port 0 --db "$WORK/open.db" >"$WORK/open.log" 2>&1 || rc=$?
log "  --bind 0.0.0.0 without tokens -> exit $rc: $(grep -m1 -iE 'critical|error' "$WORK/open.log" | cut -c1-200)"
check "0.0.0.0 without tokens: refused (exit $rc)" test "$rc" -ne 0 -a "$rc" -ne 124
check "0.0.0.0 without tokens: no database created" test ! -e "$WORK/open.db"

# ---- read-only directory and full disk (tmpfs mounts) --------------------------------------
try_mount() {  # try_mount DIR OPTIONS
  mkdir -p "$1"
  if mount -t tmpfs -o "$2" tmpfs "$1" 2>/dev/null; then
    MOUNTS+=("$1")
    return 0
  fi
  return 1
}
if try_mount "$WORK/ro" ro,size=1m; then
  log "read-only directory (tmpfs mounted ro)"
  refused_at_start "new database in a read-only directory" 'read-only|writable' "$WORK/ro/smiled.db"
  umount "$WORK/ro"
  # An existing smiled database whose directory became read-only (a ro bind mount).
  mkdir -p "$WORK/rw" "$WORK/robind"
  DB="$WORK/rw/smiled.db" start_server --demo
  stop_server
  cp "$WORK/rw/smiled.db" "$WORK/rw.orig"
  if mount --bind "$WORK/rw" "$WORK/robind" 2>/dev/null; then
    MOUNTS+=("$WORK/robind")
    mount -o remount,ro,bind "$WORK/robind"
    refused_at_start "existing database in a read-only directory" 'read-only|writable' \
      "$WORK/robind/smiled.db"
    unchanged "read-only directory" "$WORK/rw/smiled.db" "$WORK/rw.orig"
    umount "$WORK/robind"
  fi
else
  log "  (mount -t tmpfs not permitted here: read-only directory cases skipped)"
fi

if try_mount "$WORK/full" size=4m; then
  log "full disk (a 4 MiB tmpfs)"
  DB="$WORK/full/smiled.db" start_server
  for i in 0 1 2; do
    call PUT "/v1/faces/full$i" "${JSON[@]}" --max-time 20 \
      --data-binary "{\"features\":{\"lip_corner_angle\":$i,\"lip_corner_extension\":0.4,\"dental_show\":0.1}}"
    check "full disk: face $i created before the disk fills" grep -qw "$STATUS" <<<"200 201"
  done
  batch 5 full0 >"$WORK/before.json"
  call POST /v1/responses "${JSON[@]}" --data-binary @"$WORK/before.json" --max-time 20
  expect_status 200 "full disk: a batch before the disk fills"
  # Fill the file system, then keep writing until the store refuses.
  dd if=/dev/zero of="$WORK/full/filler" bs=64k 2>/dev/null || true
  acked=5 refused=0 other=""
  for i in $(seq 1 40); do
    batch 200 full1 >"$WORK/fill.json"
    call POST /v1/responses "${JSON[@]}" --data-binary @"$WORK/fill.json" --max-time 30
    case $STATUS in
      200) acked=$((acked + $(jqb .accepted))) ;;
      503)
        refused=$((refused + 1))
        check "full disk: 503 is problem+json" test "${CTYPE%%;*}" = application/problem+json
        check "full disk: 503 has Retry-After" grep -qi '^retry-after:' <<<"$HEADERS"
        cp "$WORK/fill.json" "$WORK/refused.$refused.json"
        ;;
      *) other="$other $STATUS" ;;
    esac
    ((refused >= 3)) && break
  done
  log "  disk full: $acked responses acknowledged, $refused batches refused, other:${other:- none}"
  check "full disk: writes are refused with 503" test "$refused" -gt 0
  check "full disk: no status but 200/503 (${other:-none})" test -z "$other"
  call GET /healthz --max-time 10
  expect_status 200 "full disk: healthz"
  call GET /v1/faces/full1 --max-time 10
  expect_status 200 "full disk: reads still work"
  # Space again: the refused batches were not stored (accepted in full now), and the
  # acknowledged ones survive a restart.
  rm -f "$WORK/full/filler"
  call POST /v1/responses "${JSON[@]}" --data-binary @"$WORK/refused.1.json" --max-time 30
  expect_status 200 "full disk freed: the refused batch is accepted now"
  check "full disk freed: none of it had been stored (duplicates $(jqb .duplicates))" \
    test "$(jqb .duplicates)" = 0
  stop_server
  check "full disk: stopped cleanly" bash -c 'tail -n 5 "$1" | grep -q "stopped cleanly"' _ "$WORK/server.log"
  DB="$WORK/full/smiled.db" start_server
  call GET /v1/faces --max-time 10
  total=$(jqb '[.faces[].n] | add')
  check "full disk: acknowledged responses survive ($total >= $((acked + 200)))" \
    test "$total" -ge $((acked + 200))
  stop_server
  umount "$WORK/full" || true
else
  log "  (mount -t tmpfs not permitted here: full-disk case skipped)"
fi


# ---- an extreme face (issue 14) ------------------------------------------------------
# Under --scaling none, a face with lip_corner_extension >= 1e155 was accepted and the
# next training died with SIGSEGV, and so did every restart (exit 139). The parser now
# refuses it; one stored past the parser (inserted with sqlite3, as a database from before
# the bounds would hold it) fails the training, which is reported, and never the process.
log "an extreme face: refused, and a stored one cannot crash training or start-up"
EXTREME='{"features": {"lip_corner_angle": 0, "lip_corner_extension": 1e155, "dental_show": 0}}'
insert_extreme() {  # insert_extreme DB ID
  sqlite3 "$1" "INSERT INTO faces (id, label, lip_corner_angle, lip_corner_extension,
    dental_show, created_at, updated_at) VALUES ('$2', 'extreme', 0, 1e155, 0,
    '2026-12-18T00:00:00.000Z', '2026-12-18T00:00:00.000Z');
    INSERT INTO face_aggregates (face_id) VALUES ('$2');"
}
DB="$WORK/extreme.db" start_server --demo --scaling none
call PUT /v1/faces/extreme1 "${JSON[@]}" --data "$EXTREME"
expect_problem 422 "extreme face: PUT"
check "extreme face: the problem names the field" \
  test "$(jqb '[.errors[]?.path] | index("features.lip_corner_extension") != null')" = true
call PUT /v1/faces/extreme2 "${JSON[@]}" \
  --data '{"features": {"lip_corner_angle": 91, "lip_corner_extension": 0.4, "dental_show": 0}}'
expect_problem 422 "angle beyond 90 degrees: PUT"
call GET /v1/faces/extreme1
expect_status 404 "extreme face: not stored"
call GET /readyz
expect_status 200 "extreme face: still ready"
check "extreme face: ready, not degraded" test "$(jqb .status)" = ready
good_version=$(jqb .model_version)
stop_server
check "extreme face: stopped cleanly" bash -c 'tail -n 5 "$1" | grep -q "stopped cleanly"' _ "$WORK/server.log"

# Stored past the parser: the start-up catch-up training fails; the last good model serves.
insert_extreme "$WORK/extreme.db" extreme-db
DB="$WORK/extreme.db" start_server --scaling none
for _ in $(seq 1 100); do
  call GET /readyz
  [[ $(jqb .status) == degraded ]] && break
  sleep 0.1
done
expect_status 200 "stored extreme face: readyz"
check "stored extreme face: readyz says degraded" test "$(jqb .status)" = degraded
check "stored extreme face: the reason names the face ($(jqb .reason))" \
  bash -c 'grep -q "extreme-db" <<<"$1"' _ "$(jqb .reason)"
check "stored extreme face: the last good model serves" test "$(jqb .model_version)" = "$good_version"
call GET "/v1/smiles?level=0&count=3&seed=1"
expect_status 200 "stored extreme face: generation from the last good model"
call POST /v1/model/retrain
expect_problem 409 "stored extreme face: a manual retrain is a data problem (issue 19)"
check "stored extreme face: type data" test "$(jqb .type)" = urn:smiled:problem:data
check "stored extreme face: the problem names the face" \
  test "$(jqb '.face_ids | index("extreme-db") != null')" = true
check "stored extreme face: no status codes in detail ($(jqb .detail))" \
  bash -c '! grep -q "INVALID_ARGUMENT" <<<"$1"' _ "$(jqb .detail)"
check "stored extreme face: outcome data_problem" \
  test "$(jqb .training.last_attempt.outcome)" = data_problem
check "stored extreme face: logged as a warning, not an error" \
  bash -c 'grep "published nothing (data_problem)" "$1" | grep -q " warning "' _ "$WORK/server.log"
call GET /metrics
check "stored extreme face: smiled_model_degraded 1" grep -q '^smiled_model_degraded 1' <<<"$BODY"
check "stored extreme face: data problems counted" \
  grep -qE '^smiled_retrains_total\{outcome="data_problem"\} [1-9]' <<<"$BODY"
check "stored extreme face: server alive" kill -0 "$SERVER_PID"
stop_server
check "stored extreme face: stopped cleanly" \
  bash -c 'tail -n 5 "$1" | grep -q "stopped cleanly"' _ "$WORK/server.log"

# No model persisted yet: the start-up training itself fails, and the server still starts.
"$SMILED_BIN" migrate --db "$WORK/extreme2.db" >/dev/null
insert_extreme "$WORK/extreme2.db" extreme-only
DB="$WORK/extreme2.db" start_server --scaling none
call GET /healthz
expect_status 200 "start-up training fails: healthz"
call GET /readyz
expect_problem 503 "start-up training fails: not ready (no model)"
check "start-up training fails: readyz says why" \
  bash -c 'grep -q "extreme-only" <<<"$1"' _ "$(jqb .checks.model)"
stop_server
check "start-up training fails: stopped cleanly" \
  bash -c 'tail -n 5 "$1" | grep -q "stopped cleanly"' _ "$WORK/server.log"

# ---- a damaged model row (probe2) ----------------------------------------------------
# A models row edited to text that is not a document: start-up skips it and serves the
# previous version; GET /v1/model/versions/{v} of it used to answer 200 with the broken
# text as application/json, cacheable for a year. Now a 500 problem, as ?model_version= is.
log "a damaged model row: start-up serves the previous version, the row is never served"
DB="$WORK/damaged.db" start_server --demo
call GET /readyz
expect_status 200 "damaged model row: the demo model is published"
stop_server
sqlite3 "$WORK/damaged.db" "INSERT INTO models (version, created_at, fingerprint, json)
  SELECT version + 1, created_at, fingerprint || '-damaged', '{\"broken'
  FROM models WHERE version = (SELECT max(version) FROM models);"
bad_version=$(sqlite3 "$WORK/damaged.db" "SELECT max(version) FROM models")
DB="$WORK/damaged.db" start_server
call GET /readyz
expect_status 200 "damaged model row: ready"
check "damaged model row: the previous version serves" \
  test "$(jqb .model_version)" = $((bad_version - 1))
call GET "/v1/model/versions/$bad_version"
expect_problem 500 "damaged model row: GET /v1/model/versions/$bad_version"
check "damaged model row: not cacheable" bash -c '! grep -qi "^cache-control: .*immutable" <<<"$1"' _ "$HEADERS"
call GET "/v1/smiles?level=0&count=1&seed=1&model_version=$bad_version"
expect_problem 500 "damaged model row: pinned ?model_version=$bad_version"
call GET "/v1/model/versions/$((bad_version - 1))"
expect_status 200 "damaged model row: the previous version still reads"
check "damaged model row: server alive" kill -0 "$SERVER_PID"
stop_server

finish
