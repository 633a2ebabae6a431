#!/usr/bin/env bash
# Throughput through a real nginx (Debian nginx and wrk; DESIGN §10, §14): one primary,
# two replicas, docker/nginx.conf rendered for loopback (docker/render_nginx.py) with TLS,
# once with one replica in its generation upstream and once with both. Measures, with
# wrk -t2 -cC -dD over HTTPS:
#   GET /healthz (the primary, the baseline of the ratios), GET /v1/smiles count=1 and
#   count=10, GET /v1/rigs/{id}/smiles count=10
# and prints a table of requests/s and the ratio to /healthz through the same nginx, plus
# /healthz and the rig call straight to the primary (no nginx) for the proxy's cost.
# The bench config drops the per-address rate limit (wrk is one address: it would measure
# 429s). When the replicas answer 421 for rig calls (a build that does not serve them
# yet), nginx hands each rig call to the primary: the rig rows then measure the primary
# path (plus the replica's 421), and the script says so.
# On a 2-core machine everything (nginx, wrk, three servers) shares two cores, so the
# ratios show nginx's overhead more than scaling.
#   SMILED_BIN=build/dev/server/smiled bash tests/bench/nginx_bench.sh
# Environment: BENCH_DURATION (default 10s), BENCH_CONNECTIONS (default 16), BENCH_THREADS
# (wrk threads, default 2), SMILED_RIGS_DIR (facecap.rig.json when present). Not a CTest
# test: it prints figures.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
source "$here/lib.sh"
SRC=$(cd "$here/../.." && pwd)
source "$SRC/tests/integration/lib_nginx.bash"
NGINX_FREE_PORT=bench_free_port
DURATION=${BENCH_DURATION:-10s}
C=${BENCH_CONNECTIONS:-16}
WRK_THREADS=${BENCH_THREADS:-2}
POLL=1

bench_init smiled-nginx-bench
R_PIDS=()
bench_nginx_cleanup() {
  nginx_stop
  for p in "${R_PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done
  bench_cleanup
}
trap bench_nginx_cleanup EXIT

bench_start_server --demo --log-level warn
PRIMARY=$BASE
R_PORTS=()
for n in 1 2; do
  p=$(bench_free_port)
  mkdir -p "$WORK/replica$n"
  (cd "$WORK/replica$n" && exec "$SMILED_BIN" serve --bind 127.0.0.1 --port "$p" \
    --replica-of "$PRIMARY" --replica-poll "$POLL" --log-level warn) >"$WORK/replica$n.log" 2>&1 &
  R_PIDS+=($!)
  R_PORTS+=("$p")
done
for p in "${R_PORTS[@]}"; do
  for _ in $(seq 1 300); do
    curl -fsS -o /dev/null "http://127.0.0.1:$p/readyz" 2>/dev/null && break
    sleep 0.1
  done
  curl -fsS -o /dev/null "http://127.0.0.1:$p/readyz" || { echo "replica on $p not ready"; exit 1; }
done

RIG_FILE=$SRC/tests/data/solver_synthetic_rig.json
[[ -n ${SMILED_RIGS_DIR:-} && -f $SMILED_RIGS_DIR/facecap.rig.json ]] &&
  RIG_FILE=$SMILED_RIGS_DIR/facecap.rig.json
RIG=$(curl -fsS -H 'Content-Type: application/json' --data-binary "@$RIG_FILE" "$PRIMARY/v1/rigs" |
  jq -r .id)
RIG_PATH="/v1/rigs/$RIG/smiles?level=High&count=10"
rig_status=$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:${R_PORTS[0]}$RIG_PATH")
if [[ $rig_status == 421 ]]; then
  RIG_NOTE="replicas answer 421 for rig calls: the rig rows through nginx measure the primary path (replica 421, then the primary)"
else
  RIG_NOTE="replicas serve rig calls (a replica answered $rig_status)"
fi

# wrk_rps URL → requests/s; non-2xx answers and socket errors are appended as a note.
wrk_rps() {
  local out rps errs
  out=$(wrk "-t$WRK_THREADS" "-c$C" "-d$DURATION" "$1")
  rps=$(awk '/^Requests\/sec:/ {print $2}' <<<"$out")
  errs=$(grep -E 'Non-2xx|Socket errors' <<<"$out" | tr -s ' ' | paste -sd ';' || true)
  echo "$rps${errs:+ ($errs)}"
}

ROWS=()
row() {  # row SETUP CALL URL: one measured row
  local r
  r=$(wrk_rps "$3")
  ROWS+=("$1|$2|$r")
}
measure() {  # measure SETUP: the four calls through the nginx now running
  local base=${EDGE/localhost/127.0.0.1}
  row "$1" "GET /healthz" "$base/healthz"
  row "$1" "GET /v1/smiles count=1" "$base/v1/smiles?level=High&count=1"
  row "$1" "GET /v1/smiles count=10" "$base/v1/smiles?level=High&count=10"
  row "$1" "GET /v1/rigs/{id}/smiles count=10" "$base$RIG_PATH"
}

row "direct (no nginx)" "GET /healthz" "$PRIMARY/healthz"
row "direct (no nginx)" "GET /v1/rigs/{id}/smiles count=10" "$PRIMARY$RIG_PATH"
nginx_start "$WORK/nginx1" --primary "127.0.0.1:${PORT}" --replica "127.0.0.1:${R_PORTS[0]}" \
  --without-rate-limit
measure "nginx, 1 replica"
nginx_stop
nginx_start "$WORK/nginx2" --primary "127.0.0.1:${PORT}" --replica "127.0.0.1:${R_PORTS[0]}" \
  --replica "127.0.0.1:${R_PORTS[1]}" --without-rate-limit
measure "nginx, 2 replicas"
nginx_stop

echo "wrk -t$WRK_THREADS -c$C -d$DURATION over HTTPS; $(nproc) cores; rig $(basename "$RIG_FILE"); $RIG_NOTE"
printf '%s\n' "${ROWS[@]}" | awk -F'|' '
  { setup[NR] = $1; call[NR] = $2; split($3, a, " "); rps[NR] = a[1]; note[NR] = substr($3, length(a[1]) + 2)
    if ($2 == "GET /healthz") health[$1] = a[1] }
  END {
    printf "| %-18s | %-34s | %10s | %-11s | %s\n", "setup", "call", "req/s", "/ healthz", "errors"
    printf "|%s|%s|%s|%s|\n", "--------------------", "------------------------------------", "------------", "-------------"
    for (i = 1; i <= NR; i++)
      printf "| %-18s | %-34s | %10.0f | %-11.3f | %s\n", setup[i], call[i], rps[i], rps[i] / health[setup[i]], note[i]
  }'
