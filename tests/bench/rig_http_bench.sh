#!/usr/bin/env bash
# HTTP throughput and latency of the runtime calls (issue 7), with wrk (Debian `wrk`):
# GET /healthz, GET /v1/smiles?level=High&count=1 and
# GET /v1/rigs/{id}/smiles?level=High&count=10, at 16 and 64 keep-alive connections
# (wrk -t2 -cN -d10s --latency), then the ratio smiles/healthz of requests per second.
#   SMILED_BIN=build/<dir>/server/smiled bash tests/bench/rig_http_bench.sh
# Environment: SMILED_RIGS_DIR (facecap.rig.json is used when present, a small generated
# rig otherwise), BENCH_DURATION (default 10s), BENCH_CONNECTIONS (default "16 64"),
# BENCH_THREADS (wrk threads, default 2), SMILED_THREADS (server workers, default: the
# server's default). Not a CTest test: it prints figures.
set -euo pipefail

source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
DURATION=${BENCH_DURATION:-10s}
CONNECTIONS=${BENCH_CONNECTIONS:-"16 64"}
WRK_THREADS=${BENCH_THREADS:-2}
bench_init smiled-bench
extra=()
if [[ -n ${SMILED_THREADS:-} ]]; then extra+=(--threads "$SMILED_THREADS"); fi
bench_start_server --demo --log-level warn "${extra[@]}"
curl -fsS -o /dev/null "$BASE/v1/smiles?level=High&count=1" || {
  echo "server not ready"; tail -n 20 "$WORK/server.log"; exit 1
}

if [[ -n ${SMILED_RIGS_DIR:-} && -f $SMILED_RIGS_DIR/facecap.rig.json ]]; then
  RIG_FILE=$SMILED_RIGS_DIR/facecap.rig.json
else
  RIG_FILE=$WORK/small.rig.json
  cat >"$RIG_FILE" <<'EOF'
{"name": "small",
 "control_points": {"upper_lip": [0, -4.30, 0.5], "lower_lip": [0, -4.32, 0.5],
                    "mouth_corner_left": [2.3, -4.40, 0], "pupil_left": [3.25, 2.6, 0],
                    "pupil_right": [-3.25, 2.6, 0]},
 "blendshapes": [
  {"name": "mouthSmileLeft", "deltas": {"mouth_corner_left": [0.6, 0.9, -0.3]}},
  {"name": "jawOpen", "deltas": {"lower_lip": [0, -1.6, -0.4], "mouth_corner_left": [-0.1, -0.4, 0]}},
  {"name": "mouthStretchLeft", "deltas": {"mouth_corner_left": [0.5, -0.4, 0]}},
  {"name": "mouthFrownLeft", "deltas": {"mouth_corner_left": [0.1, -0.6, 0]}}]}
EOF
fi
RIG=$(curl -fsS -H 'Content-Type: application/json' --data-binary "@$RIG_FILE" "$BASE/v1/rigs" |
  jq -r .id)
echo "rig: $RIG ($(basename "$RIG_FILE")), wrk -t$WRK_THREADS -d$DURATION --latency, $(nproc) cores"

# run NAME PATH CONNECTIONS → prints a row; sets RPS.
run() {
  local name=$1 path=$2 c=$3 out
  out=$(wrk "-t$WRK_THREADS" "-c$c" "-d$DURATION" --latency "$BASE$path")
  RPS=$(awk '/^Requests\/sec:/ {print $2}' <<<"$out")
  local p50 p99 errors
  p50=$(awk '$1 == "50%" {print $2}' <<<"$out")
  p99=$(awk '$1 == "99%" {print $2}' <<<"$out")
  errors=$(grep -E 'Non-2xx|Socket errors' <<<"$out" | tr -s ' ' | paste -sd ';' || true)
  printf '%-34s c=%-3s %10s req/s  p50 %8s  p99 %8s  %s\n' "$name" "$c" "$RPS" "$p50" "$p99" \
    "$errors"
}

for c in $CONNECTIONS; do
  run "GET /healthz" /healthz "$c"
  health=$RPS
  run "GET /v1/smiles count=1" "/v1/smiles?level=High&count=1" "$c"
  smiles=$RPS
  run "GET /v1/rigs/{id}/smiles count=10" "/v1/rigs/$RIG/smiles?level=High&count=10" "$c"
  rig=$RPS
  awk -v h="$health" -v s="$smiles" -v r="$rig" -v c="$c" 'BEGIN {
    printf "ratio c=%s: smiles/healthz %.3f, rig smiles/healthz %.3f (goal >= 0.8)\n",
           c, s / h, r / h }'
done
