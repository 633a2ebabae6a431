#!/usr/bin/env bash
# A real nginx (Debian) in front of one primary and two replicas (DESIGN §9, §10, §14):
# docker/nginx.conf rendered by docker/render_nginx.py with the same locations, upstreams
# on loopback ports and TLS with a throw-away certificate from openssl. Checks that
#   - generation is spread over both replicas (their request counters in /metrics);
#   - ingest, admin and rig registration reach the primary;
#   - kill -9 of a replica under a bounded, paced loop of GETs: nginx retries on the other
#     (proxy_next_upstream) and clients see at most EDGE_MAX_5XX (documented bound: 0)
#     5xx answers; requests sent, 5xx seen and retries nginx logged are printed;
#   - the replica restarted mid-test catches up; a new model version reaches both replicas
#     within two polls;
#   - X-Request-Id passes end to end (the client's, else nginx's own);
#   - every error nginx answers itself (413, 429, 502, 503, 504) is problem+json;
#   - rig runtime calls through nginx are served by both replicas (the replicas fetch the
#     rig from the primary once) and equal the primary's answers.
# Bounded: about 40 s; nginx runs as a foreground process of this script in a temp dir.
source "$(dirname "$0")/lib.sh"
# Responses through nginx are the ones the other scripts already capture directly; the
# error pages here come from nginx, not from smiled's routes.
unset SMILED_CAPTURE

source "$(dirname "$0")/lib_nginx.bash"
if [[ ! -x $NGINX ]] || ! command -v openssl >/dev/null; then
  log "FAIL: nginx and openssl are needed (Debian: nginx openssl; scripts/install-deps.sh)"
  exit 1
fi
SRC=${SMILED_SOURCE_DIR:-$(cd "$(dirname "$0")/../.." && pwd)}
POLL=1
EDGE_MAX_5XX=${EDGE_MAX_5XX:-0}

TOK_ADMIN=edge-admin-0123456789abcdef
TOK_INGEST=edge-ingest-0123456789abcdef
TOK_CLIENT=edge-client-0123456789abcdef
export SMILED_TOKENS="admin:$TOK_ADMIN,ingest:$TOK_INGEST,client:$TOK_CLIENT"
# The replicas' token for the primary: admin, which every internal route accepts.
export SMILED_REPLICA_TOKEN=$TOK_ADMIN
A_ADMIN=(-H "Authorization: Bearer $TOK_ADMIN")
A_INGEST=(-H "Authorization: Bearer $TOK_INGEST")
A_CLIENT=(-H "Authorization: Bearer $TOK_CLIENT")
JSON=(-H 'Content-Type: application/json')

declare -A R_PORT R_PID
SILENT_PID=""
stop_pid() {  # stop_pid PID [signal]
  if [[ -n $1 ]] && kill -0 "$1" 2>/dev/null; then
    kill "-${2:-TERM}" "$1" 2>/dev/null || true
    wait "$1" 2>/dev/null || true
  fi
}
edge_cleanup() {
  nginx_stop
  stop_pid "$SILENT_PID"
  for r in 1 2; do stop_pid "${R_PID[$r]:-}"; done
  cleanup
}
trap edge_cleanup EXIT

wait_for() {  # wait_for SECONDS COMMAND...: polls every 0.1 s
  local end=$((SECONDS + $1))
  shift
  while ((SECONDS < end)); do
    if "$@"; then return 0; fi
    sleep 0.1
  done
  return 1
}

# ---- primary and two replicas -------------------------------------------------------------
PORT=$(free_port)
PRIMARY="http://127.0.0.1:$PORT"
start_server --demo
start_replica() {  # start_replica N: on its fixed port, with its own log
  local n=$1
  R_PORT[$n]=${R_PORT[$n]:-$(free_port)}
  mkdir -p "$WORK/replica$n"
  (cd "$WORK/replica$n" && exec "$SMILED_BIN" serve --bind 127.0.0.1 --port "${R_PORT[$n]}" \
    --replica-of "$PRIMARY" --replica-poll "$POLL") >>"$WORK/replica$n.log" 2>&1 &
  R_PID[$n]=$!
}
direct() {  # direct N METHOD PATH [curl args...]: `call` against replica N (0: primary)
  local saved=$BASE
  if [[ $1 == 0 ]]; then BASE=$PRIMARY; else BASE="http://127.0.0.1:${R_PORT[$1]}"; fi
  shift
  call "$@"
  BASE=$saved
}
replica_ready() { direct "$1" GET /readyz; [[ $STATUS == 200 ]]; }
replica_at() { direct "$1" GET /v1/model; [[ $STATUS == 200 && $(jqb .version) == "$2" ]]; }
start_replica 1
start_replica 2
for r in 1 2; do check "replica $r becomes ready" wait_for 60 replica_ready "$r"; done

# requests N ROUTE [METHOD]: replica N's (0: primary) smiled_http_requests_total for ROUTE,
# all statuses.
requests() {
  direct "$1" GET /metrics
  awk -v r="route=\"$2\"" -v m="method=\"${3:-GET}\"" \
    'index($0, "smiled_http_requests_total{") == 1 && index($0, r) && index($0, m) {s += $NF}
     END {print s + 0}' <<<"$BODY"
}

# ---- nginx on loopback, TLS with a throw-away certificate -----------------------------------
NG="$WORK/nginx"
mkdir -p "$NG"
SILENT_PORT=$(free_port)
# An upstream that accepts connections and never answers (the 504 page).
/usr/bin/python3 -c 'import socket, sys, time
s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
s.bind(("127.0.0.1", int(sys.argv[1]))); s.listen(64); time.sleep(600)' "$SILENT_PORT" &
SILENT_PID=$!
# Test-only locations: a 503 nginx answers itself and an upstream that times out.
cat >"$WORK/extra.conf" <<EOF
    location = /edge-test/503 {
      return 503;
    }
    location = /edge-test/504 {
      proxy_read_timeout 1s;
      proxy_pass http://127.0.0.1:$SILENT_PORT;
    }
EOF
NGINX_FREE_PORT=free_port
nginx_start "$NG" --primary "127.0.0.1:$PORT" --replica "127.0.0.1:${R_PORT[1]}" \
  --replica "127.0.0.1:${R_PORT[2]}" --extra-server "$WORK/extra.conf" || exit 1
edge() {  # edge METHOD PATH [curl args...]: `call` through nginx (TLS verified)
  local saved=$BASE
  BASE=$EDGE
  call "$1" "$2" "${TLS[@]}" "${@:3}"
  BASE=$saved
}
header() { grep -i "^$1:" <<<"$HEADERS" | tail -n 1 | cut -d' ' -f2- | tr -d '\r'; }

edge GET /healthz
expect_status 200 "healthz through nginx (TLS)"
curl -sS -o /dev/null -w '%{http_code} %{redirect_url}' "$EDGE_HTTP/v1/smiles" \
  >"$WORK/redirect.txt" || true
check "clear text redirects to https (308)" grep -q '^308 https://' "$WORK/redirect.txt"

# ---- generation is spread over both replicas; primary-only routes reach the primary ------
SMILES_ROUTE=/v1/smiles
b1=$(requests 1 $SMILES_ROUTE)
b2=$(requests 2 $SMILES_ROUTE)
b0=$(requests 0 $SMILES_ROUTE)
N=40
for i in $(seq 1 $N); do
  edge GET "/v1/smiles?level=High&count=3&seed=$i" "${A_CLIENT[@]}"
  [[ $STATUS == 200 ]] || expect_status 200 "smiles $i through nginx"
done
d1=$(($(requests 1 $SMILES_ROUTE) - b1))
d2=$(($(requests 2 $SMILES_ROUTE) - b2))
d0=$(($(requests 0 $SMILES_ROUTE) - b0))
log "GET /v1/smiles x$N through nginx: replica1 $d1, replica2 $d2, primary $d0"
check "replica 1 served a fair share ($d1 of $N)" test "$d1" -ge $((N / 4))
check "replica 2 served a fair share ($d2 of $N)" test "$d2" -ge $((N / 4))
check "the replicas served all $N ($d1 + $d2), the primary none ($d0)" \
  test $((d1 + d2)) -eq $N -a "$d0" -eq 0

# primary_route METHOD ROUTE DESCRIPTION STATUS... -- edge args: the call reaches the
# primary only (its counter for ROUTE rises by one, the replicas' do not).
primary_route() {
  local method=$1 route=$2 what=$3
  shift 3
  local want=()
  while [[ $1 != -- ]]; do want+=("$1"); shift; done
  shift
  local p r1 r2
  p=$(requests 0 "$route" "$method"); r1=$(requests 1 "$route" "$method")
  r2=$(requests 2 "$route" "$method")
  edge "$method" "$@"
  local got=$STATUS saved_body=$BODY
  check "$what: status $got in ${want[*]}" bash -c "[[ ' ${want[*]} ' == *' $got '* ]]"
  check "$what reached the primary" test "$(requests 0 "$route" "$method")" -eq $((p + 1))
  check "$what reached no replica" \
    test "$(requests 1 "$route" "$method")" -eq "$r1" -a "$(requests 2 "$route" "$method")" -eq "$r2"
  STATUS=$got
  BODY=$saved_body
}

"$SMILED_BIN" simulate --seed 77 --participants 30 --responses 300 >"$WORK/more.json"
# New participants (a participant rates a face once, issue 15).
jq -c '{responses: [.responses[] | .participant_id += "-s77"]}' "$WORK/more.json" >"$WORK/batch.json"
primary_route POST /v1/responses "ingest through nginx" 200 -- /v1/responses "${A_INGEST[@]}" \
  "${JSON[@]}" --data-binary @"$WORK/batch.json"
check "the batch was accepted" test "$(jqb .accepted)" -gt 0
primary_route GET /v1/model/versions "the version list through nginx" 200 -- /v1/model/versions
jq -c . "$SRC/tests/data/solver_synthetic_rig.json" >"$WORK/rig.json"
primary_route POST /v1/rigs "rig registration through nginx" 200 201 -- /v1/rigs "${A_ADMIN[@]}" \
  "${JSON[@]}" --data-binary @"$WORK/rig.json"
RIG=$(jqb .id)
check "a rig id" grep -q '^rig_' <<<"$RIG"

# ---- X-Request-Id end to end --------------------------------------------------------------
RID="edge-$RANDOM-$RANDOM"
edge GET "/v1/smiles?level=Low&count=1&seed=3" "${A_CLIENT[@]}" -H "X-Request-Id: $RID"
expect_status 200 "smiles with a client request id"
check "the client's X-Request-Id comes back" test "$(header X-Request-Id)" = "$RID"
check "a replica logged the client's request id" \
  bash -c "grep -q -- '$RID' '$WORK/replica1.log' '$WORK/replica2.log'"
edge GET "/v1/smiles?level=Low&count=1&seed=4" "${A_CLIENT[@]}"
NRID=$(header X-Request-Id)
check "without one, nginx's own id (32 hex) reaches smiled and comes back" \
  grep -Eq '^[0-9a-f]{32}$' <<<"$NRID"
check "nginx logged the same id" wait_for 5 grep -q "rid=$NRID " "$NG/access.log"
check "smiled logged nginx's id" bash -c "grep -q -- '$NRID' '$WORK/replica1.log' '$WORK/replica2.log'"

# ---- rig runtime calls ------------------------------------------------------------------------
# The ingest above retrains the primary at any moment; a pinned version makes the answer
# the same wherever it is served, whether or not the replicas have caught up.
direct 0 GET /v1/model
RIG_SMILES="/v1/rigs/$RIG/smiles?level=High&count=2&seed=5&model_version=$(jqb .version)"
edge GET "$RIG_SMILES" "${A_CLIENT[@]}"
expect_status 200 "rig smiles through nginx"
RIG_BODY=$BODY
direct 0 GET "$RIG_SMILES" "${A_CLIENT[@]}"
check "rig smiles through nginx equal the primary's" test "$BODY" = "$RIG_BODY"
TARGET='{"targets":[{"lip_corner_angle":8,"lip_corner_extension":0.46,"dental_show":0.08}]}'
edge POST "/v1/rigs/$RIG/solve" "${A_CLIENT[@]}" "${JSON[@]}" -d "$TARGET"
expect_status 200 "rig solve (POST) through nginx: the body survives a hand-over"
SOLVE_BODY=$BODY
direct 0 POST "/v1/rigs/$RIG/solve" "${A_CLIENT[@]}" "${JSON[@]}" -d "$TARGET"
check "the solve through nginx equals the primary's" test "$BODY" = "$SOLVE_BODY"
direct 1 GET "$RIG_SMILES" "${A_CLIENT[@]}"
expect_status 200 "a replica serves rig smiles"
RR='/v1/rigs/{id}/smiles'
b1=$(requests 1 "$RR"); b2=$(requests 2 "$RR")
for i in $(seq 1 20); do
  edge GET "/v1/rigs/$RIG/smiles?level=High&count=2&seed=$i" "${A_CLIENT[@]}"
  [[ $STATUS == 200 ]] || expect_status 200 "rig smiles $i through nginx"
done
d1=$(($(requests 1 "$RR") - b1)); d2=$(($(requests 2 "$RR") - b2))
log "GET $RR x20 through nginx: replica1 $d1, replica2 $d2"
check "rig smiles spread over both replicas ($d1, $d2)" test "$d1" -ge 5 -a "$d2" -ge 5

# ---- kill -9 of a replica under a paced loop of GETs ----------------------------------------
# One client address (127.0.0.3) at 40 requests/s, under the 50 r/s limit of the location.
LOAD_N=400
mkdir -p "$WORK/load"
curl -s "${TLS[@]}" --interface 127.0.0.3 --rate 40/s "${A_CLIENT[@]}" -o "$WORK/load/#1" \
  -w '%{http_code}\n' "$EDGE/v1/smiles?level=Medium&count=2&seed=[1-$LOAD_N]" \
  >"$WORK/load.txt" 2>"$WORK/load.err" &
LOAD_PID=$!
sleep 2
kill -9 "${R_PID[1]}"
wait "${R_PID[1]}" 2>/dev/null || true
log "kill -9 replica 1 under load"
sleep 3
start_replica 1
check "the restarted replica becomes ready (caught up)" wait_for 30 replica_ready 1
direct 0 GET /v1/model
VNOW=$(jqb .version)
check "the restarted replica serves the primary's version $VNOW" replica_at 1 "$VNOW"
wait "$LOAD_PID" || true
sent=$(wc -l <"$WORK/load.txt")
fivexx=$(grep -c '^5' "$WORK/load.txt" || true)
other=$(grep -vc '^200$' "$WORK/load.txt" || true)
retries=$(grep '^127\.0\.0\.3 ' "$NG/access.log" | grep -c 'ustatus="[^"]*,' || true)
log "kill -9 figures: requests sent $sent, 5xx seen $fivexx (bound $EDGE_MAX_5XX)," \
  "non-200 $other, retries nginx logged $retries"
check "every request of the loop was sent ($sent of $LOAD_N)" test "$sent" -eq $LOAD_N
check "5xx seen ($fivexx) within the bound ($EDGE_MAX_5XX)" test "$fivexx" -le "$EDGE_MAX_5XX"
check "nothing but 200 or 5xx within the bound ($other non-200)" test "$other" -le "$EDGE_MAX_5XX"
check "nginx retried on the other replica at least once ($retries)" test "$retries" -ge 1

# ---- a new model version reaches both replicas within two polls -----------------------------
"$SMILED_BIN" simulate --seed 78 --participants 30 --responses 300 >"$WORK/more2.json"
# New participants (a participant rates a face once, issue 15).
jq -c '{responses: [.responses[] | .participant_id += "-s78"]}' "$WORK/more2.json" >"$WORK/batch2.json"
edge POST /v1/responses "${A_INGEST[@]}" "${JSON[@]}" --data-binary @"$WORK/batch2.json"
expect_status 200 "more responses through nginx"
primary_route POST /v1/model/retrain "retrain (admin) through nginx" 200 201 -- \
  /v1/model/retrain "${A_ADMIN[@]}"
V2=$(jqb .version)
check "a newer version ($V2 > $VNOW)" test "$V2" -gt "$VNOW"
t0=$(date +%s%N)
# The replicas fetch the new snapshot within two polls (1 s of slack for a loaded machine);
# serving it takes the snapshot's rebuild on top (seconds on a busy 2-core machine).
fetched() { [[ $(grep -c "GET /v1/model/versions/$V2 .*status=200" "$WORK/server.log") -ge 2 ]]; }
check "both replicas fetched version $V2 within two polls" wait_for $((2 * POLL + 1)) fetched
t_fetch=$((($(date +%s%N) - t0) / 1000000))
check "replica 1 serves version $V2" wait_for 15 replica_at 1 "$V2"
check "replica 2 serves version $V2" wait_for 15 replica_at 2 "$V2"
log "version $V2: both replicas fetched it $t_fetch ms and served it" \
  "$((($(date +%s%N) - t0) / 1000000)) ms after the retrain answered (poll ${POLL} s)"
all_new=1
for _ in 1 2 3 4; do
  edge GET /v1/model
  [[ $(jqb .version) == "$V2" ]] || all_new=0
done
check "GET /v1/model through nginx answers version $V2 every time" test $all_new = 1

# ---- nginx's own errors are problem+json --------------------------------------------------
expect_edge_problem() {  # expect_edge_problem CODE "description"
  expect_problem "$1" "$2"
  check "$2: not nginx's HTML page" bash -c "! grep -qi '<html' <<<\"\$1\"" _ "$BODY"
}
head -c $((1100 * 1024)) /dev/zero | tr '\0' 'x' >"$WORK/big.bin"
edge POST /v1/responses "${A_INGEST[@]}" "${JSON[@]}" --data-binary @"$WORK/big.bin"
expect_edge_problem 413 "a 1.1 MiB batch (nginx's 1 MiB cap)"
edge GET /edge-test/503
expect_edge_problem 503 "a 503 nginx answers itself"
check "the 503 page carries the request id" test -n "$(header X-Request-Id)"
edge GET /edge-test/504
expect_edge_problem 504 "an upstream that never answers (504)"
# The rate limit, from its own client address: 300 requests at once.
mkdir -p "$WORK/flood"
curl -s "${TLS[@]}" --interface 127.0.0.2 --parallel --parallel-max 25 "${A_CLIENT[@]}" \
  -o "$WORK/flood/#1" -w '%{http_code} %{content_type} %header{retry-after} %{filename_effective}\n' \
  "$EDGE/v1/smiles?level=High&count=1&seed=[1-300]" >"$WORK/flood.txt" 2>/dev/null || true
limited=$(grep -c '^429 ' "$WORK/flood.txt" || true)
log "300 requests at once from one address: $limited answered 429"
check "the rate limit answered 429 ($limited)" test "$limited" -gt 0
# One of the 429s: status, content type, Retry-After, body file.
read -r STATUS CTYPE retry_after file < <(grep '^429 ' "$WORK/flood.txt" | head -n 1) || true
BODY=$(cat "${file:-/dev/null}")
expect_edge_problem 429 "the rate limit"
check "429 says when to retry (Retry-After: ${retry_after:-})" test -n "${retry_after:-}"
# The primary dies: routes only it serves answer 502; generation goes on on the replicas.
stop_server KILL
edge GET /v1/faces
expect_edge_problem 502 "the primary down (502)"
edge GET "/v1/smiles?level=High&count=1&seed=9" "${A_CLIENT[@]}"
expect_status 200 "generation with the primary down (the replicas' last good model)"

nginx_stop
check "nginx logged no [emerg]/[alert]" bash -c "! grep -Eq '\\[(emerg|alert)\\]' '$NG/error.log'"
[[ $FAILURES -eq 0 ]] || { log "nginx error log:"; tail -n 20 "$NG/error.log"; }
finish
