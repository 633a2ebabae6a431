# Shared by the HTTP bench scripts (rig_http_bench.sh, ingest_scale_bench.sh); source it
# after `set -euo pipefail`. It checks SMILED_BIN, makes a work directory that an EXIT trap
# removes (stopping the server first), and starts `smiled serve` on a free loopback port.
#   source "$(dirname "$0")/lib.sh"; bench_init smiled-bench
#   bench_start_server --demo --log-level warn   # sets PORT, BASE, SERVER_PID
# Figures are printed, never checked: these are not CTest tests.

: "${SMILED_BIN:?SMILED_BIN must name the smiled executable}"
SERVER_PID=""
WORK=""

bench_cleanup() {
  if [[ -n $SERVER_PID ]]; then
    kill -TERM "$SERVER_PID" 2>/dev/null || true
    wait "$SERVER_PID" 2>/dev/null || true
  fi
  if [[ -n $WORK ]]; then rm -rf "$WORK"; fi
}

# bench_init PREFIX: the work directory ($WORK, under $TMPDIR) and the cleanup trap.
bench_init() {
  WORK=$(mktemp -d "${TMPDIR:-/tmp}/$1.XXXXXX")
  trap bench_cleanup EXIT
}

bench_free_port() {
  /usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1]); s.close()'
}

# bench_start_server [serve flags...]: smiled serve with a fresh $WORK/smiled.db, its log in
# $WORK/server.log; returns once /healthz answers, fails (with the log's tail) after 30 s or
# when the server exits.
bench_start_server() {
  PORT=$(bench_free_port)
  BASE="http://127.0.0.1:$PORT"
  "$SMILED_BIN" serve --bind 127.0.0.1 --port "$PORT" --db "$WORK/smiled.db" "$@" \
    >"$WORK/server.log" 2>&1 &
  SERVER_PID=$!
  local _
  for _ in $(seq 1 300); do
    curl -fsS -o /dev/null "$BASE/healthz" 2>/dev/null && return 0
    kill -0 "$SERVER_PID" 2>/dev/null || break
    sleep 0.1
  done
  echo "server not ready on $BASE"
  tail -n 20 "$WORK/server.log"
  return 1
}

now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", b - a }'; }
