#!/usr/bin/env bash
# GLB animations for facecap (issue 16): GET /v1/rigs/{id}/animations?format=gltf on the
# shared facecap.glb (registered from the GLB) against the same query as JSON, at count 1
# and 10, 30 fps, default timing: answer size in bytes and the median / best wall time of
# BENCH_RUNS sequential calls (curl time_total, one keep-alive-free call each, on loopback).
#   SMILED_BIN=build/<dir>/server/smiled SMILED_RIGS_DIR=../shared/rigs \
#     bash tests/bench/glb_animation_bench.sh
# Environment: BENCH_RUNS (default 20). Not a CTest test: it prints figures.
set -euo pipefail

source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
RUNS=${BENCH_RUNS:-20}
RIGS=${SMILED_RIGS_DIR:-$(dirname "${BASH_SOURCE[0]}")/../../../shared/rigs}
[[ -f $RIGS/facecap.glb ]] || { echo "facecap.glb not found in $RIGS (SMILED_RIGS_DIR)"; exit 1; }
bench_init smiled-glb-bench
bench_start_server --demo --log-level warn
until curl -fsS -o /dev/null "$BASE/readyz"; do sleep 0.5; done
QUERY="name=facecap&mesh=2&upper_lip=1453&lower_lip=1095&mouth_corner_left=1538"
QUERY+="&mouth_corner_right=1427&pupil_left=node:grp_eyeRight&pupil_right=node:grp_eyeLeft"
RIG=$(curl -fsS -X POST -H 'Content-Type: model/gltf-binary' --data-binary "@$RIGS/facecap.glb" \
  "$BASE/v1/rigs?$QUERY" | jq -r .id)
echo "facecap.glb: $(stat -c %s "$RIGS/facecap.glb") bytes, rig $RIG, $RUNS runs, $(nproc) cores"

# measure LABEL PATH → "LABEL size N bytes, median X ms, best Y ms"
measure() {
  local label=$1 path=$2 times=() size=""
  for ((i = 0; i < RUNS; i++)); do
    read -r code bytes t < <(curl -sS -o "$WORK/answer" -w '%{http_code} %{size_download} %{time_total}\n' \
      "$BASE$path")
    [[ $code == 200 ]] || { echo "$label: HTTP $code"; head -c 400 "$WORK/answer"; exit 1; }
    size=$bytes
    times+=("$t")
  done
  printf '%s\n' "${times[@]}" | sort -g | awk -v label="$label" -v size="$size" '
    { t[NR] = $1 } END {
      m = (NR % 2) ? t[(NR + 1) / 2] : (t[NR / 2] + t[NR / 2 + 1]) / 2
      printf "%-28s %10d bytes  median %7.2f ms  best %7.2f ms\n", label, size, m * 1e3, t[1] * 1e3 }'
}

for count in 1 10; do
  path="/v1/rigs/$RIG/animations?level=High&count=$count&seed=3&fps=30"
  measure "count=$count JSON" "$path"
  measure "count=$count format=gltf" "$path&format=gltf"
done
