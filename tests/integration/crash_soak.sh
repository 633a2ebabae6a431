#!/usr/bin/env bash
# Crash soak of the primary (DESIGN §7): CRASH_SOAK_KILLS (default 100) kill -9s at random
# moments while 4 clients ingest concurrently, with a restart after each. One kill in four
# comes a random 0..2 s after the process started, in start-up (migrations, restoring the
# persisted model); the others a random 0..CRASH_SOAK_UP_MS (default 1000) ms after it
# answered /healthz, while serving, ingesting and training. The soak stops early when
# CRASH_SOAK_BUDGET_S (default 200) seconds are spent (a restart restores the persisted
# model, seconds on a loaded machine) and says so; it needs 20 kills at least. Every client sends batches of responses with client-made ids and resends a
# batch until it is acknowledged (ids make a resend harmless). Checked: every restart that
# got to serve before its kill served a model (republished from the database) at a
# version no older than before; afterwards every acknowledged id is stored exactly once,
# nothing is stored that no client sent, the database passes integrity_check, and a last
# restart serves a model and a retrain publishes all of it.
#   CRASH_SOAK_KILLS=500 SMILED_BIN=build/dev/server/smiled bash tests/integration/crash_soak.sh
# About 2-3 minutes with the default on a 2-core machine.
source "$(dirname "$0")/lib.sh"
unset SMILED_CAPTURE  # thousands of identical ingest answers; ingest.sh captures them

KILLS=${CRASH_SOAK_KILLS:-100}
CLIENTS=4
BATCH=10
UP_MS=${CRASH_SOAK_UP_MS:-1000}
BUDGET_S=${CRASH_SOAK_BUDGET_S:-200}
RETRAIN_QUIET=0.1
RETRAIN_MAX=0.5

# ---- data: faces and a first model before the soak; the rest is ingested during it ------
"$SMILED_BIN" simulate --seed 11 --participants 200 --responses 12000 >"$WORK/sim.json"
start_server
for id in $(jq -r '.faces[].id' "$WORK/sim.json"); do
  jq -c --arg id "$id" '.faces[] | select(.id == $id) | del(.id)' "$WORK/sim.json" >"$WORK/face.json"
  call PUT "/v1/faces/$id" -H 'Content-Type: application/json' --data-binary @"$WORK/face.json"
  [[ $STATUS == 201 ]] || expect_status 201 "PUT face $id"
done
jq -c '{responses: .responses[0:3000]}' "$WORK/sim.json" >"$WORK/seed.json"
for ((i = 0; i < 3000; i += 500)); do
  jq -c --argjson i $i '{responses: .responses[$i:$i + 500]}' "$WORK/seed.json" >"$WORK/batch.json"
  call POST /v1/responses -H 'Content-Type: application/json' --data-binary @"$WORK/batch.json"
  expect_status 200 "seed responses from $i"
done
call POST /v1/model/retrain
check "a first model (201 or already published 200)" test "$STATUS" = 201 -o "$STATUS" = 200
LAST_VERSION=$(jqb .version)
check "a first version" test "$LAST_VERSION" -ge 1

# Each client's batches, one JSON line each: client c takes every CLIENTS-th batch.
mkdir -p "$WORK/clients"
jq -c --argjson b $BATCH '.responses[3000:] | _nwise($b) | {responses: .}' "$WORK/sim.json" |
  awk -v dir="$WORK/clients" -v n=$CLIENTS '{print > (dir "/batches." (NR - 1) % n)}'

client() {  # client C: sends its batches in order, each until acknowledged
  local c=$1 k=0 line
  while IFS= read -r line; do
    [[ -e $WORK/stop ]] && break
    until curl -s -f -o /dev/null --max-time 10 -X POST -H 'Content-Type: application/json' \
      --data-binary "$line" "$BASE/v1/responses" 2>/dev/null; do
      [[ -e $WORK/stop ]] && return 0
      sleep 0.02
    done
    echo "$k" >>"$WORK/clients/acked.$c"
    k=$((k + 1))
  done <"$WORK/clients/batches.$c"
}
CLIENT_PIDS=()
for ((c = 0; c < CLIENTS; c++)); do
  : >"$WORK/clients/acked.$c"
  client $c &
  CLIENT_PIDS+=($!)
done
trap 'touch "$WORK/stop"; for p in "${CLIENT_PIDS[@]}"; do kill "$p" 2>/dev/null || true; done; cleanup' EXIT

# ---- the soak -------------------------------------------------------------------------------
acked_total() { cat "$WORK"/clients/acked.* | wc -l; }
launch() {  # the primary of start_server, without waiting for it
  "$SMILED_BIN" serve --bind 127.0.0.1 --port "$PORT" --db "$WORK/smiled.db" \
    --retrain-quiet "$RETRAIN_QUIET" --retrain-max-staleness "$RETRAIN_MAX" >>"$WORK/server.log" 2>&1 &
  SERVER_PID=$!
}
t_start=$SECONDS
regressed=0
serving=0
newer=0
rand_s() { awk -v r=$RANDOM -v u="$1" 'BEGIN {printf "%.3f", u * r / 32768 / 1000}'; }
healthy() { curl -fsS -o /dev/null --max-time 1 "$BASE/healthz" 2>/dev/null; }
kills=0
for ((i = 1; i <= KILLS; i++)); do
  if ((SECONDS - t_start >= BUDGET_S)); then
    log "time budget of $BUDGET_S s spent after $kills kills (CRASH_SOAK_BUDGET_S for more)"
    break
  fi
  stop_server KILL
  kills=$((kills + 1))
  launch
  if ((RANDOM % 4 == 0)); then
    sleep "$(rand_s 2000)"
  else
    for _ in $(seq 1 300); do healthy && break; sleep 0.1; done
    sleep "$(rand_s "$UP_MS")"
  fi
  # Serving already? Then with a model no older than the last one seen.
  if out=$(curl -s -f --max-time 0.3 "$BASE/v1/model" 2>/dev/null) &&
    v=$(jq -r .version <<<"$out" 2>/dev/null) && [[ $v =~ ^[0-9]+$ ]]; then
    serving=$((serving + 1))
    if ((v < LAST_VERSION)); then
      regressed=$((regressed + 1))
      log "restart $i: version $v after $LAST_VERSION"
    fi
    ((v > LAST_VERSION)) && newer=$((newer + 1))
    ((v > LAST_VERSION)) && LAST_VERSION=$v
  fi
  if ((i % 20 == 0)); then
    log "$i kills in $((SECONDS - t_start)) s, $serving while serving," \
      "$(acked_total) batches acknowledged, version $LAST_VERSION"
  fi
done
stop_server KILL
start_server
call GET /v1/model
expect_status 200 "the last restart serves a model"
check "the last restart's model is no older ($(jqb .version) >= $LAST_VERSION)" \
  test "$(jqb .version)" -ge "$LAST_VERSION"
touch "$WORK/stop"
wait "${CLIENT_PIDS[@]}" 2>/dev/null || true
CLIENT_PIDS=()
acked=$(acked_total)
log "$kills kills in $((SECONDS - t_start)) s: $serving while serving, $((kills - serving))" \
  "in start-up; $acked batches ($((acked * BATCH)) responses) acknowledged;" \
  "$newer restarts served a newer version; last version $LAST_VERSION"
check "no restart served an older version ($regressed did)" test "$regressed" -eq 0
check "at least 20 kills, or all asked for ($kills)" test "$kills" -ge $((KILLS < 20 ? KILLS : 20))
check "most kills came while serving ($serving of $kills)" test "$serving" -ge $((kills / 2))
check "the clients kept ingesting through the soak ($acked batches)" test "$acked" -ge "$kills"

# The data are what was acknowledged: a last retrain publishes it.
call POST /v1/model/retrain
check "a last retrain publishes (201) or is already current (200)" test "$STATUS" = 201 -o "$STATUS" = 200
check "the last version is no older" test "$(jqb .version)" -ge "$LAST_VERSION"
stop_server TERM

# Every acknowledged id exactly once; nothing stored that was not sent.
: >"$WORK/acked-ids.txt"
: >"$WORK/sent-ids.txt"
for ((c = 0; c < CLIENTS; c++)); do
  awk 'NR == FNR {want[$1 + 1] = 1; next} FNR in want' "$WORK/clients/acked.$c" \
    "$WORK/clients/batches.$c" | jq -r '.responses[].id' >>"$WORK/acked-ids.txt"
  jq -r '.responses[].id' "$WORK/clients/batches.$c" >>"$WORK/sent-ids.txt"
done
jq -r '.responses[0:3000][].id' "$WORK/seed.json" >>"$WORK/acked-ids.txt"
jq -r '.responses[0:3000][].id' "$WORK/seed.json" >>"$WORK/sent-ids.txt"
sqlite3 -readonly "$WORK/smiled.db" 'SELECT id FROM responses' | sort >"$WORK/stored-ids.txt"
sort -o "$WORK/acked-ids.txt" "$WORK/acked-ids.txt"
sort -o "$WORK/sent-ids.txt" "$WORK/sent-ids.txt"
n_acked=$(wc -l <"$WORK/acked-ids.txt")
n_stored=$(wc -l <"$WORK/stored-ids.txt")
missing=$(comm -23 "$WORK/acked-ids.txt" "$WORK/stored-ids.txt" | wc -l)
dupes=$(uniq -d "$WORK/stored-ids.txt" | wc -l)
unsent=$(comm -13 "$WORK/sent-ids.txt" "$WORK/stored-ids.txt" | wc -l)
log "acknowledged ids $n_acked, stored $n_stored, acknowledged but missing $missing," \
  "stored twice $dupes, stored but never sent $unsent"
check "every acknowledged id is stored ($missing missing)" test "$missing" -eq 0
check "no id is stored twice ($dupes)" test "$dupes" -eq 0
check "nothing stored that no client sent ($unsent)" test "$unsent" -eq 0
# Stored but unacknowledged: a batch stored at a kill is resent until acknowledged, so
# only the batches in flight at the stop (one a client).
check "at most the in-flight batches stored unacknowledged ($((n_stored - n_acked)))" \
  test $((n_stored - n_acked)) -le $((CLIENTS * BATCH))
check "sqlite integrity_check is ok" \
  test "$(sqlite3 -readonly "$WORK/smiled.db" 'PRAGMA integrity_check')" = ok
finish
