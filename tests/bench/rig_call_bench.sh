#!/usr/bin/env bash
# The cost of the runtime rig call against the plain generation call (issue 17, "A cheaper
# runtime call"), with wrk (Debian `wrk`): the demo model, facecap registered as compact JSON,
# then for each wrk setting (-t1 -c1 and -t2 -c8 by default) and each call
#   GET /healthz
#   GET /v1/smiles?level=High&count=10
#   GET /v1/rigs/{id}/smiles?level=High&count=1
#   GET /v1/rigs/{id}/smiles?level=High&count=10
# BENCH_RUNS wrk runs (default 3), printed each, and their median req/s; then the ratio of
# the rig call at count=10 to /v1/smiles at count=10 (the issue's goal: >= 0.3).
#   SMILED_BIN=build/<dir>/server/smiled bash tests/bench/rig_call_bench.sh
# Environment: SMILED_RIGS_DIR (default ../shared/rigs; facecap.rig.json is needed),
# BENCH_DURATION (default 10s), BENCH_RUNS (default 3), BENCH_SETTINGS (default "1:1 2:8",
# wrk threads:connections), BENCH_PAIRS (default 0): that many pairs more per setting, each a
# run of /v1/smiles then one of the rig call at count=10, back to back, with the ratio of
# each pair and their median (on a shared machine load changes within a minute; a pair's two
# runs see much the same). Not a CTest test: it prints figures (the machine may be shared;
# the ratios of one run are steadier than its absolute figures).
set -euo pipefail

source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
DURATION=${BENCH_DURATION:-10s}
RUNS=${BENCH_RUNS:-3}
PAIRS=${BENCH_PAIRS:-0}
SETTINGS=${BENCH_SETTINGS:-"1:1 2:8"}
RIGS_DIR=${SMILED_RIGS_DIR:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)/shared/rigs}
RIG_FILE=$RIGS_DIR/facecap.rig.json
[[ -f $RIG_FILE ]] || { echo "no $RIG_FILE (set SMILED_RIGS_DIR)"; exit 1; }

bench_init smiled-rig-call
bench_start_server --demo --log-level warn
curl -fsS -o /dev/null "$BASE/v1/smiles?level=High&count=1" || {
  echo "server not ready"; tail -n 20 "$WORK/server.log"; exit 1
}
RIG=$(curl -fsS -H 'Content-Type: application/json' --data-binary "@$RIG_FILE" "$BASE/v1/rigs" |
  jq -r .id)
echo "rig: $RIG (facecap.rig.json), wrk -d$DURATION, $RUNS runs each, $(nproc) cores," \
  "load $(cut -d' ' -f1-3 /proc/loadavg)"

# median VALUES...: the middle value (the lower middle of an even count).
median() { printf '%s\n' "$@" | sort -g | awk '{ v[NR] = $1 } END { print v[int((NR + 1) / 2)] }'; }

# run NAME PATH THREADS CONNECTIONS → prints a row; sets RPS to the median req/s.
run() {
  local name=$1 path=$2 t=$3 c=$4 out all=() i
  for ((i = 0; i < RUNS; ++i)); do
    out=$(wrk "-t$t" "-c$c" "-d$DURATION" "$BASE$path")
    if grep -qE 'Non-2xx|Socket errors' <<<"$out"; then
      echo "$name: errors: $(grep -E 'Non-2xx|Socket errors' <<<"$out" | tr -s ' ')"
    fi
    all+=("$(awk '/^Requests\/sec:/ {print $2}' <<<"$out")")
  done
  RPS=$(median "${all[@]}")
  printf '%-36s -t%s -c%-2s median %9s req/s  (%s)\n' "$name" "$t" "$c" "$RPS" "${all[*]}"
}

for setting in $SETTINGS; do
  t=${setting%%:*}
  c=${setting##*:}
  run "GET /healthz" /healthz "$t" "$c"
  health=$RPS
  run "GET /v1/smiles count=10" "/v1/smiles?level=High&count=10" "$t" "$c"
  smiles=$RPS
  run "GET /v1/rigs/{id}/smiles count=1" "/v1/rigs/$RIG/smiles?level=High&count=1" "$t" "$c"
  rig1=$RPS
  run "GET /v1/rigs/{id}/smiles count=10" "/v1/rigs/$RIG/smiles?level=High&count=10" "$t" "$c"
  rig10=$RPS
  awk -v h="$health" -v s="$smiles" -v r1="$rig1" -v r10="$rig10" -v t="$t" -v c="$c" 'BEGIN {
    printf "ratios -t%s -c%s: rig count=10 / smiles count=10 %.3f (goal >= 0.3), " \
           "rig count=1 / healthz %.3f, rig count=10 / healthz %.3f\n", t, c, r10 / s, r1 / h,
           r10 / h }'
done

# rps PATH THREADS CONNECTIONS → one wrk run's req/s.
rps() { wrk "-t$2" "-c$3" "-d$DURATION" "$BASE$1" | awk '/^Requests\/sec:/ {print $2}'; }

for setting in $SETTINGS; do
  ((PAIRS > 0)) || break
  t=${setting%%:*}
  c=${setting##*:}
  ratios=()
  for ((i = 0; i < PAIRS; ++i)); do
    smiles=$(rps "/v1/smiles?level=High&count=10" "$t" "$c")
    rig10=$(rps "/v1/rigs/$RIG/smiles?level=High&count=10" "$t" "$c")
    ratios+=("$(awk -v s="$smiles" -v r="$rig10" 'BEGIN { printf "%.3f", r / s }')")
    printf 'pair -t%s -c%-2s smiles count=10 %9s req/s, rig count=10 %9s req/s, ratio %s\n' \
      "$t" "$c" "$smiles" "$rig10" "${ratios[-1]}"
  done
  echo "paired ratios -t$t -c$c: rig count=10 / smiles count=10 median $(median "${ratios[@]}")" \
    "(${ratios[*]}; goal >= 0.3)"
done
