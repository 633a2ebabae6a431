#!/usr/bin/env bash
# Shared helpers of the integration scripts: each script starts its own real `smiled`
# on a free loopback port with a fresh database, talks to it with curl, and stops it.
#   SMILED_BIN     the smiled executable (CTest passes it)
#   SMILED_CAPTURE optional folder: every response fetched through `call` is saved there
#                  as JSON {method, path, status, content_type, body} for the OpenAPI check
set -euo pipefail

: "${SMILED_BIN:?SMILED_BIN must name the smiled executable}"
WORK=$(mktemp -d "${TMPDIR:-/tmp}/smiled-it.XXXXXX")
SERVER_PID=""
PORT=""
BASE=""
FAILURES=0
CHECKS=0

cleanup() {
  if [[ -n $SERVER_PID ]] && kill -0 "$SERVER_PID" 2>/dev/null; then
    kill -TERM "$SERVER_PID" 2>/dev/null || true
    wait "$SERVER_PID" 2>/dev/null || true
  fi
  if [[ $FAILURES -eq 0 && -z ${KEEP_WORK:-} ]]; then rm -rf "$WORK"; fi
}
trap cleanup EXIT

log() { printf '[%s] %s\n' "$(basename "$0")" "$*"; }

free_port() {
  /usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1]); s.close()'
}

# start_server [flags...]: starts smiled serve on a free port, waits for /healthz.
start_server() {
  PORT=${PORT:-$(free_port)}
  BASE="http://127.0.0.1:$PORT"
  "$SMILED_BIN" serve --bind 127.0.0.1 --port "$PORT" --db "${DB:-$WORK/smiled.db}" \
    --retrain-quiet "${RETRAIN_QUIET:-0.2}" --retrain-max-staleness "${RETRAIN_MAX:-2}" \
    "$@" >>"$WORK/server.log" 2>&1 &
  SERVER_PID=$!
  for _ in $(seq 1 300); do
    if curl -fsS -o /dev/null "$BASE/healthz" 2>/dev/null; then return 0; fi
    if ! kill -0 "$SERVER_PID" 2>/dev/null; then
      log "server exited during start-up:"; tail -n 30 "$WORK/server.log"; exit 1
    fi
    sleep 0.1
  done
  log "server did not become healthy"; tail -n 30 "$WORK/server.log"; exit 1
}

stop_server() {  # stop_server [signal]
  local sig=${1:-TERM}
  if [[ -n $SERVER_PID ]]; then
    kill "-$sig" "$SERVER_PID" 2>/dev/null || true
    wait "$SERVER_PID" 2>/dev/null || true
    SERVER_PID=""
  fi
}

# call METHOD PATH [curl args...]: sets STATUS, BODY, CTYPE, HEADERS.
call() {
  local method=$1 path=$2
  shift 2
  local out="$WORK/body.$$" hdr="$WORK/hdr.$$"
  rm -f "$out" "$hdr"
  STATUS=$(curl -sS -o "$out" -D "$hdr" -w '%{http_code}' -X "$method" "$@" "$BASE$path" || echo 000)
  [[ -f $out ]] || : >"$out"  # curl writes no file for an empty body
  BODY=$(cat "$out" 2>/dev/null || true)
  HEADERS=$(cat "$hdr" 2>/dev/null || true)
  CTYPE=$(grep -i '^content-type:' "$hdr" | tail -n 1 | cut -d' ' -f2- | tr -d '\r' || true)
  if [[ -n ${SMILED_CAPTURE:-} ]]; then
    mkdir -p "$SMILED_CAPTURE"
    local n
    n=$(find "$SMILED_CAPTURE" -type f | wc -l)
    jq -n --arg m "$method" --arg p "${path%%\?*}" --arg q "$path" --argjson s "$STATUS" \
      --arg c "$CTYPE" --rawfile b "$out" \
      '{method:$m, path:$p, url:$q, status:$s, content_type:$c, body:$b}' \
      >"$SMILED_CAPTURE/$(basename "$0" .sh)-$(printf '%05d' "$n").json" || true
  fi
}

check() {  # check "description" <test command...>
  local what=$1
  shift
  CHECKS=$((CHECKS + 1))
  if "$@"; then
    :
  else
    FAILURES=$((FAILURES + 1))
    log "FAIL: $what (status=$STATUS body=${BODY:0:400})"
  fi
}

expect_status() {  # expect_status CODE "description"
  check "$2: expected $1" test "$STATUS" = "$1"
}

expect_problem() {  # expect_problem CODE "description": status + problem+json body
  expect_status "$1" "$2"
  check "$2: problem+json content type" test "${CTYPE%%;*}" = "application/problem+json"
  check "$2: problem body has status $1" test "$(jq -r .status <<<"$BODY" 2>/dev/null)" = "$1"
}

jqb() { jq -r "$@" <<<"$BODY"; }

finish() {
  log "$CHECKS checks, $FAILURES failed"
  if [[ $FAILURES -ne 0 ]]; then
    log "work dir kept: $WORK"; tail -n 40 "$WORK/server.log"
    exit 1
  fi
}
