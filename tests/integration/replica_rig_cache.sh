#!/usr/bin/env bash
# A replica's rig cache charged for what it holds (issue 17): a replica at --rig-cache-mb 1
# serving 31 facecap-size rigs (4 rounds, 124 calls of GET /v1/rigs/{id}/smiles) keeps all
# 31 and fetches each once. Charged the pool's bound (~1 MiB a facecap rig) it held one.
# Without $SMILED_RIGS_DIR/facecap.rig.json it says SKIPPED and passes.
source "$(dirname "$0")/lib.sh"

RIG_FILE=${SMILED_RIGS_DIR:-}/facecap.rig.json
if [[ ! -f $RIG_FILE ]]; then
  log "SKIPPED: shared rigs not found at '${SMILED_RIGS_DIR:-}'"
  exit 0
fi

REPLICA_PID=""
stop_replica() {  # SIGTERM, then wait: a clean stop
  [[ -z $REPLICA_PID ]] || { kill -TERM "$REPLICA_PID" 2>/dev/null; wait "$REPLICA_PID"; }
  REPLICA_PID=""
}
trap 'stop_replica; cleanup' EXIT

start_server --demo
PRIMARY=$BASE
RPORT=$(free_port)
REPLICA="http://127.0.0.1:$RPORT"
mkdir -p "$WORK/replica-cwd"
(cd "$WORK/replica-cwd" && exec "$SMILED_BIN" serve --bind 127.0.0.1 --port "$RPORT" \
  --replica-of "$PRIMARY" --replica-poll 1 --rig-cache-mb 1) >>"$WORK/replica.log" 2>&1 &
REPLICA_PID=$!

IDS=()
for k in $(seq 100 130); do
  jq -c --arg n "facecap-$k" '.name = $n' "$RIG_FILE" >"$WORK/rig.json"
  call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$WORK/rig.json"
  [[ $STATUS == 201 ]] || check "rig facecap-$k registered: 201, got $STATUS" false
  IDS+=("$(jqb .id)")
done
check "31 rigs registered" test "${#IDS[@]}" = 31

replica_ready() { curl -fsS -o /dev/null "$REPLICA/readyz" 2>/dev/null; }
for _ in $(seq 1 600); do replica_ready && break; sleep 0.1; done
check "replica ready" replica_ready

BASE=$REPLICA
bad=0
for round in 1 2 3 4; do
  for id in "${IDS[@]}"; do
    call GET "/v1/rigs/$id/smiles?level=High&count=10&seed=42"
    [[ $STATUS == 200 ]] || bad=$((bad + 1))
  done
done
check "124 rig calls on the replica answered 200" test "$bad" = 0
call GET /metrics
FETCHES=$(awk '$1 == "smiled_replica_rig_fetches_total" {print $2}' <<<"$BODY")
CACHED=$(awk '$1 == "smiled_rigs_cached" {print $2}' <<<"$BODY")
log "replica at --rig-cache-mb 1: $FETCHES fetches for 124 calls on 31 rigs, $CACHED cached"
check "each rig fetched once (31)" test "$FETCHES" = 31
check "all 31 rigs stay cached" test "$CACHED" = 31
BASE=$PRIMARY

check "no crash" kill -0 "$REPLICA_PID"
stop_replica
check "replica log has no error lines" bash -c "! grep -Eq '\\[(error|critical)\\]' '$WORK/replica.log'"

finish
