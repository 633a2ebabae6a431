#!/usr/bin/env bash
# kill -9 during a stream of acknowledged batches loses none of them (DESIGN §7):
# after a restart, replaying every acknowledged batch finds each response already stored
# (accepted 0, all duplicates), and the stored total equals what was acknowledged.
source "$(dirname "$0")/lib.sh"

"$SMILED_BIN" simulate >"$WORK/sim.json"
start_server --synchronous FULL
for id in $(jq -r '.faces[].id' "$WORK/sim.json"); do
  jq -c --arg id "$id" '.faces[] | select(.id == $id) | del(.id)' "$WORK/sim.json" >"$WORK/face.json"
  call PUT "/v1/faces/$id" -H 'Content-Type: application/json' --data-binary @"$WORK/face.json"
done
mkdir -p "$WORK/batches" "$WORK/acked"
jq -c '.responses | _nwise(10) | {responses: .}' "$WORK/sim.json" |
  split -l 1 -a 4 -d --additional-suffix=.json - "$WORK/batches/"
n=$(find "$WORK/batches" -name '*.json' | wc -l)

# Two concurrent writers stream batches; each acknowledged batch is recorded.
writer() {
  local parity=$1
  for f in "$WORK"/batches/*.json; do
    local k
    k=$(basename "$f" .json)
    ((10#$k % 2 == parity)) || continue
    if out=$(curl -s -f -X POST -H 'Content-Type: application/json' --data-binary @"$f" \
      "$BASE/v1/responses" 2>/dev/null); then
      echo "$out" >"$WORK/acked/$k.json"
    fi
  done
}
writer 0 &
w0=$!
writer 1 &
w1=$!
sleep 1
kill -9 "$SERVER_PID"
wait "$SERVER_PID" 2>/dev/null || true
SERVER_PID=""
wait $w0 $w1 2>/dev/null || true

acked=$(find "$WORK/acked" -name '*.json' | wc -l)
acked_responses=$(cat "$WORK"/acked/*.json 2>/dev/null | jq -s 'map(.accepted) | add // 0')
log "acknowledged before kill -9: $acked batches, $acked_responses responses"
check "some batches were acknowledged before the kill" test "$acked" -gt 0
check "the kill came before the stream ended" test "$acked" -lt "$n"

start_server
stored=0
call GET /v1/faces
stored=$(jqb '[.faces[].n] | add')
check "stored ($stored) >= acknowledged ($acked_responses)" test "$stored" -ge "$acked_responses"
lost=0
for f in "$WORK"/acked/*.json; do
  k=$(basename "$f" .json)
  call POST /v1/responses -H 'Content-Type: application/json' --data-binary @"$WORK/batches/$k.json"
  if [[ $(jqb .accepted) != 0 ]]; then lost=$((lost + 1)); fi
done
check "no acknowledged batch was lost ($lost lost)" test "$lost" = 0
finish
