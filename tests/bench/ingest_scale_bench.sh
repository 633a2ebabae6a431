#!/usr/bin/env bash
# Ingest at scale, end to end through HTTP (DESIGN §7): a fresh server, the 64 sweep faces
# (PUT /v1/faces), then BENCH_RESPONSES simulated responses (default 1,000,000) posted in
# batches of 1,000 over BENCH_CLIENTS parallel curl clients (default 2). Prints the ingest
# rate, the time from the last acknowledged batch to the model that includes it (quiet
# period + training), a forced retrain's duration and the database size.
#   SMILED_BIN=build/release/server/smiled bash tests/bench/ingest_scale_bench.sh
# Environment: BENCH_RESPONSES, BENCH_CLIENTS, SMILED_SYNCHRONOUS (FULL default, NORMAL),
# SMILED_RETRAIN_QUIET (default 2 s). Not a CTest test: it prints figures.
set -euo pipefail

source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
RESPONSES=${BENCH_RESPONSES:-1000000}
CLIENTS=${BENCH_CLIENTS:-2}
SYNC=${SMILED_SYNCHRONOUS:-FULL}
QUIET=${SMILED_RETRAIN_QUIET:-2}
BATCH=1000
bench_init smiled-ingest

# 64 faces, each rated at most once per participant: participants >= responses / 64.
participants=$(((RESPONSES + 39) / 40))
echo "simulating $RESPONSES responses by $participants participants"
"$SMILED_BIN" simulate --responses "$RESPONSES" --participants "$participants" >"$WORK/sim.json"
jq -c '.faces[]' "$WORK/sim.json" >"$WORK/faces.jsonl"
mkdir -p "$WORK/batches"
jq -c '.responses[]' "$WORK/sim.json" | split -l "$BATCH" -d -a 5 - "$WORK/batches/b"
for f in "$WORK"/batches/b*; do
  { printf '{"responses":['; paste -sd, "$f"; printf ']}'; } >"$f.json"
  rm "$f"
done
rm "$WORK/sim.json"

bench_start_server --log-level warn --synchronous "$SYNC" --retrain-quiet "$QUIET"
while read -r face; do
  id=$(jq -r .id <<<"$face")
  curl -fsS -o /dev/null -X PUT -H 'Content-Type: application/json' \
    --data-binary "$(jq -c 'del(.id)' <<<"$face")" "$BASE/v1/faces/$id"
done <"$WORK/faces.jsonl"

post_all() {  # post_all CLIENT: posts every CLIENTS-th batch, fails on any non-200
  local i=0 f
  for f in "$WORK"/batches/*.json; do
    if ((i++ % CLIENTS == $1)); then
      curl -fsS -o /dev/null -H 'Content-Type: application/json' --data-binary "@$f" \
        "$BASE/v1/responses" || { echo "batch $f refused"; return 1; }
    fi
  done
}
t0=$(now)
pids=()
for c in $(seq 0 $((CLIENTS - 1))); do
  post_all "$c" &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
t1=$(now)
stored=$(curl -fsS "$BASE/v1/model" 2>/dev/null | jq -r '.data.responses // empty' || true)
ingest_s=$(elapsed "$t0" "$t1")
echo "ingest: $RESPONSES responses in $ingest_s s ($(awk -v n="$RESPONSES" -v s="$ingest_s" \
  'BEGIN { printf "%.0f", n / s }') responses/s, synchronous=$SYNC, $CLIENTS clients)"

# The model that includes the last batch: published after the quiet period.
for _ in $(seq 1 1200); do
  body=$(curl -fsS "$BASE/v1/model" 2>/dev/null || true)
  n=$(jq -r '.data.responses // 0' <<<"$body" 2>/dev/null || echo 0)
  [[ $n -ge $RESPONSES ]] && break
  sleep 0.05
done
t2=$(now)
echo "last ack -> model with every response: $(elapsed "$t1" "$t2") s (quiet period $QUIET s)" \
  "version $(jq -r .version <<<"$body"), responses $n${stored:+ (model before: $stored)}"
t3=$(now)
curl -fsS -o /dev/null -X POST "$BASE/v1/model/retrain"
t4=$(now)
echo "POST /v1/model/retrain (unchanged data): $(elapsed "$t3" "$t4") s"
echo "database: $(du -sh "$WORK" | cut -f1) in $WORK (WAL included)"
