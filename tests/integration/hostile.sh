#!/usr/bin/env bash
# Hostile input against a real smiled (issue 8, DESIGN §6, §9): malformed/truncated JSON,
# wrong types, huge numbers, NaN/Infinity, deep nesting, 10 MB bodies, chunked and gzip
# bodies, missing/oversized/duplicate Content-Length, unknown routes and methods, path
# traversal, very long headers and URLs, invalid UTF-8, slowloris, more connections than
# workers + queue, random and truncated glTF uploads, and bad bearer tokens.
# Every case gets its documented 4xx (problem+json) or a closed connection for protocol
# abuse; never a 500, never a hang; after each case the server is up and answers.
source "$(dirname "$0")/lib.sh"

PY=/usr/bin/python3
RAW="$WORK/raw.py"
cat >"$RAW" <<'PYEOF'
# Raw-socket client for what curl cannot send. Prints one line of JSON.
#   raw.py send PORT FILE TIMEOUT        send FILE's bytes, read until close or TIMEOUT
#   raw.py slow PORT INTERVAL LIMIT      send a request line + headers one byte per
#                                        INTERVAL s; report when the server cuts us off
#   raw.py flood PORT HOLD N TIMEOUT     HOLD connections that send half a request, then N
#                                        concurrent full requests; report their statuses
import json, socket, sys, threading, time

def status_of(data):
    if not data.startswith(b"HTTP/1."):
        return 0
    try:
        return int(data.split(b" ", 2)[1])
    except (IndexError, ValueError):
        return -1

def header_of(data, name):
    head = data.split(b"\r\n\r\n", 1)[0].decode("latin-1")
    for line in head.split("\r\n")[1:]:
        k, _, v = line.partition(":")
        if k.strip().lower() == name:
            return v.strip()
    return None

def body_of(data):
    return data.split(b"\r\n\r\n", 1)[1] if b"\r\n\r\n" in data else b""

def read_all(s, deadline):
    data = b""
    while True:
        left = deadline - time.time()
        if left <= 0:
            return data, "timeout"
        s.settimeout(left)
        try:
            chunk = s.recv(65536)
        except socket.timeout:
            return data, "timeout"
        except (ConnectionResetError, BrokenPipeError):
            return data, "reset"
        if not chunk:
            return data, "closed"
        data += chunk
        # One response is enough once its declared body has arrived.
        if b"\r\n\r\n" in data:
            cl = header_of(data, "content-length")
            if cl is not None and cl.isdigit() and len(body_of(data)) >= int(cl):
                return data, "complete"

def report(data, end, t0):
    ctype = header_of(data, "content-type") if data else None
    problem = None
    if ctype and ctype.startswith("application/problem+json"):
        try:
            problem = json.loads(body_of(data)).get("status")
        except ValueError:
            problem = "unparsable"
    return {"status": status_of(data), "end": end, "seconds": round(time.time() - t0, 2),
            "ctype": ctype, "problem_status": problem,
            "retry_after": header_of(data, "retry-after") if data else None,
            "request_id": header_of(data, "x-request-id") if data else None,
            "leak": b"EXCEPTION_WHAT" in data.upper() if data else False}

def send(port, path, timeout):
    payload = open(path, "rb").read()
    t0 = time.time()
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    try:
        s.sendall(payload)
    except (ConnectionResetError, BrokenPipeError):
        pass
    data, end = read_all(s, t0 + timeout)
    s.close()
    return report(data, end, t0)

def slow(port, interval, limit):
    req = b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"a" * 400 + b"\r\n\r\n"
    t0 = time.time()
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    sent, end, data = 0, "limit", b""
    while time.time() - t0 < limit and sent < len(req):
        try:
            s.sendall(req[sent:sent + 1])
            sent += 1
        except (ConnectionResetError, BrokenPipeError):
            end = "reset"
            break
        s.settimeout(interval)
        try:
            chunk = s.recv(65536)
            if not chunk:
                end = "closed"
                break
            data += chunk
        except socket.timeout:
            pass
        except ConnectionResetError:
            end = "reset"
            break
    if end == "limit" and data:
        rest, end = read_all(s, time.time() + 1)
        data += rest
    s.close()
    out = report(data, end, t0)
    out["bytes_sent"] = sent
    return out

def flood(port, hold, n, timeout):
    t0 = time.time()
    held = []
    for _ in range(hold):
        try:
            c = socket.create_connection(("127.0.0.1", port), timeout=5)
            c.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")  # never finished
            held.append(c)
        except OSError:
            pass
    time.sleep(0.3)
    results = [None] * n
    def one(i):
        t = time.time()
        try:
            s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            data, end = read_all(s, t + timeout)
            s.close()
            results[i] = report(data, end, t)
        except OSError as e:
            results[i] = {"status": 0, "end": "error " + str(e), "seconds": time.time() - t}
    threads = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for c in held:
        c.close()
    return {"held": len(held), "results": results, "seconds": round(time.time() - t0, 2)}

mode, port = sys.argv[1], int(sys.argv[2])
if mode == "send":
    print(json.dumps(send(port, sys.argv[3], float(sys.argv[4]))))
elif mode == "slow":
    print(json.dumps(slow(port, float(sys.argv[3]), float(sys.argv[4]))))
elif mode == "flood":
    print(json.dumps(flood(port, int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]))))
PYEOF

CURL_MAX=20
# hcall METHOD PATH [curl args]: lib.sh's `call` (STATUS, BODY, CTYPE, HEADERS, and the
# capture for the OpenAPI check), with two processes instead of ten: this suite makes a few
# hundred requests, on shared CI cores. Every curl is bounded: a hang is a failure.
CAPN=0
hcall() {
  local method=$1 path=$2 meta
  shift 2
  : >"$WORK/h.body"
  : >"$WORK/h.hdr"
  meta=$(curl -sS -o "$WORK/h.body" -D "$WORK/h.hdr" -w '%{http_code} %{content_type}' \
    -X "$method" --max-time "$CURL_MAX" "$@" "$BASE$path" 2>"$WORK/h.err") || true
  STATUS=${meta%% *}
  [[ $STATUS =~ ^[0-9]{3}$ ]] || STATUS=000
  CTYPE=${meta#"$STATUS"}
  CTYPE=${CTYPE# }
  BODY=$(<"$WORK/h.body")
  HEADERS=$(<"$WORK/h.hdr")
  if [[ -n ${SMILED_CAPTURE:-} && $STATUS != 000 ]]; then
    mkdir -p "$SMILED_CAPTURE"
    CAPN=$((CAPN + 1))
    local name
    printf -v name '%s/hostile-h%05d.json' "$SMILED_CAPTURE" "$CAPN"
    jq -n --arg m "$method" --arg p "${path%%\?*}" --arg q "$path" --argjson s "$STATUS" \
      --arg c "$CTYPE" --rawfile b "$WORK/h.body" \
      '{method:$m, path:$p, url:$q, status:$s, content_type:$c, body:$b}' >"$name" || true
  fi
}
# An answer the OpenAPI check cannot place (a path no template matches answered 400): the
# suite still checks it is problem+json, but it is not captured.
hcall_nocap() { SMILED_CAPTURE='' hcall "$@"; }

# Predicates for `check` (bash only, no processes).
in_list() { [[ " $2 " == *" $1 "* ]]; }
body_status_is() { [[ $BODY =~ \"status\":([0-9]+) && ${BASH_REMATCH[1]} == "$1" ]]; }
hdr_match() {  # hdr_match REGEX: a response header line matches, case-insensitively
  local r=1 line
  shopt -s nocasematch
  while IFS= read -r line; do
    if [[ ${line%$'\r'} =~ ^$1 ]]; then
      r=0
      break
    fi
  done <<<"$HEADERS"
  shopt -u nocasematch
  return $r
}
no_hdr() { ! hdr_match "$1"; }
body_lacks() { [[ $BODY != *"$1"* ]]; }
seconds_below() { [[ -n $1 ]] && awk -v a="$1" -v b="$2" 'BEGIN { exit !(a < b) }'; }

RAWOUT=""
raw_send() {  # raw_send TIMEOUT: sends $WORK/raw.bin
  RAWOUT=$("$PY" "$RAW" send "$PORT" "$WORK/raw.bin" "$1")
}
rawq() { jq -r "$@" <<<"$RAWOUT"; }

# The server is up and answers a valid request; every 5th time also a real generation.
ALIVE_N=0
alive() {
  local what=$1
  ALIVE_N=$((ALIVE_N + 1))
  check "$what: server process still running" kill -0 "$SERVER_PID"
  hcall GET /healthz
  expect_status 200 "$what: then GET /healthz"
  if ((ALIVE_N % 5 == 0)); then
    hcall GET '/v1/smiles?level=High&count=1'
    expect_status 200 "$what: then GET /v1/smiles"
    check "$what: a generated point" test "$(jqb '.points | length')" = 1
  fi
}

# A problem+json answer with one of the allowed statuses and no internals.
expect_one_of() {  # expect_one_of "codes" description
  local codes=$1 what=$2
  check "$what: status $STATUS in {$codes}" in_list "$STATUS" "$codes"
  check "$what: problem+json" test "${CTYPE%%;*}" = application/problem+json
  check "$what: problem status matches" body_status_is "$STATUS"
  check "$what: no EXCEPTION_WHAT" no_hdr 'exception_what'
  check "$what: X-Request-Id" hdr_match 'x-request-id:'
}
# A raw answer: a 4xx problem in `codes`, or (if allowed) a closed connection.
expect_raw() {  # expect_raw "codes" description [closed-ok]
  local codes=$1 what=$2 closed_ok=${3:-}
  local st
  st=$(rawq .status)
  log "  $what -> status $st ($(rawq .end), $(rawq .seconds)s)"
  if [[ $st == 0 && -n $closed_ok ]]; then
    check "$what: connection closed, not held ($(rawq .end))" in_list "$(rawq .end)" "closed reset"
  else
    check "$what: status $st in {$codes}" in_list "$st" "$codes"
    check "$what: problem+json body" test "$(rawq .problem_status)" = "$st"
    check "$what: no EXCEPTION_WHAT" test "$(rawq .leak)" = false
  fi
}

JSON=(-H 'Content-Type: application/json')
RESP_OK='{"id":"0d9f3c5e-7a51-4c1e-9b1e-2f6a9c1d4e77","face_id":"f000","participant_id":"p-hostile","quality":6,"intent":"happy","created_at":"2026-12-12T10:15:00Z"}'
FACE_OK='{"features":{"lip_corner_angle":8.0,"lip_corner_extension":0.46,"dental_show":0.08},"label":"hostile"}'

start_server --demo --threads 2 --max-queued 2 --read-timeout 2
alive "start"
# posting to a body route, answered by a problem: post_json PATH BODY CODES DESCRIPTION
post_json() {
  local method=$1 path=$2 body=$3 codes=$4 what=$5
  printf '%s' "$body" >"$WORK/req.json"
  hcall "$method" "$path" "${JSON[@]}" --data-binary @"$WORK/req.json"
  log "  $what -> $STATUS"
  expect_one_of "$codes" "$what"
  alive "$what"
}

# ---- malformed and truncated JSON ---------------------------------------------------
log "malformed and truncated JSON"
post_json POST /v1/responses '{"responses": [' 400 "truncated JSON"
post_json POST /v1/responses "{\"responses\":[${RESP_OK:0:60}" 400 "JSON truncated mid-string"
post_json POST /v1/responses '{"responses": [}' 400 "malformed JSON"
post_json POST /v1/responses "{'responses': []}" 400 "single-quoted JSON"
post_json POST /v1/responses '{"responses": []} trailing' 400 "trailing garbage"
post_json POST /v1/responses '' 400 "empty body with Content-Type json"
post_json PUT /v1/faces/fx '{"features": {"lip_corner_angle": 1,}}' 400 "trailing comma"
post_json POST /v1/solve '{"rig": ' 400 "solve: truncated"
post_json POST /v1/rigs '{"name": "x", "control_points": {' 400 "rig: truncated"

# ---- wrong types ------------------------------------------------------------------------
log "wrong types"
post_json POST /v1/responses '[]' 422 "body is an array"
post_json POST /v1/responses '"responses"' 422 "body is a string"
post_json POST /v1/responses 'null' 422 "body is null"
post_json POST /v1/responses '{"responses": "x"}' 422 "responses is a string"
post_json POST /v1/responses '{"responses": {}}' 422 "responses is an object"
post_json POST /v1/responses '{"responses": [1, null, "x", []]}' 422 "items of wrong types"
post_json POST /v1/responses "{\"responses\":[${RESP_OK/\"quality\":6/\"quality\":\"6\"}]}" 422 \
  "quality is a string"
post_json POST /v1/responses "{\"responses\":[${RESP_OK/\"quality\":6/\"quality\":6.5}]}" 422 \
  "quality is fractional"
post_json POST /v1/responses "{\"responses\":[${RESP_OK/\"quality\":6/\"quality\":true}]}" 422 \
  "quality is a boolean"
post_json POST /v1/responses "{\"responses\":[${RESP_OK/\"face_id\":\"f000\"/\"face_id\":7}]}" \
  422 "face_id is a number"
post_json PUT /v1/faces/fx '{"features": [8, 0.46, 0.08]}' 422 "features is an array"
post_json PUT /v1/faces/fx '{"features": {"lip_corner_angle": "8", "lip_corner_extension": 0.4, "dental_show": 0}}' \
  422 "feature is a string"
post_json PUT /v1/faces/fx "${FACE_OK/\"hostile\"/123}" 422 "label is a number"
post_json POST /v1/solve '{"rig": [], "targets": []}' 422 "solve: rig is an array"
post_json POST /v1/rigs '{"control_points": "x", "blendshapes": 3}' 422 "rig: wrong types"

# ---- huge numbers, NaN, Infinity --------------------------------------------------------
log "huge numbers, NaN, Infinity"
post_json POST /v1/responses "{\"responses\":[${RESP_OK/\"quality\":6/\"quality\":1e400}]}" \
  "400 422" "quality 1e400"
post_json POST /v1/responses \
  "{\"responses\":[${RESP_OK/\"quality\":6/\"quality\":18446744073709551617}]}" 422 \
  "quality 2^64+1"
post_json POST /v1/responses \
  "{\"responses\":[${RESP_OK/\"quality\":6/\"quality\":18446744073709551615}]}" 422 \
  "quality 2^64-1"
post_json POST /v1/responses \
  "{\"responses\":[${RESP_OK/\"quality\":6/\"quality\":-9223372036854775809}]}" 422 \
  "quality -2^63-1"
post_json PUT /v1/faces/fx "${FACE_OK/8.0/1e400}" "400 422" "feature 1e400"
post_json PUT /v1/faces/fx "${FACE_OK/8.0/NaN}" 400 "feature NaN literal"
post_json PUT /v1/faces/fx "${FACE_OK/8.0/Infinity}" 400 "feature Infinity literal"
post_json PUT /v1/faces/fx "${FACE_OK/8.0/-Infinity}" 400 "feature -Infinity literal"
for q in 'count=18446744073709551617' 'count=1e400' 'count=-1' 'count=NaN' \
  'seed=18446744073709551617' 'seed=-1' 'm=99999999999999999999' 'r=Infinity' 'r=nan' \
  't=1e400' 'count=100000000'; do
  hcall GET "/v1/smiles?level=High&$q"
  log "  smiles $q -> $STATUS"
  expect_one_of "400 422" "GET /v1/smiles?$q"
done
alive "huge query numbers"
hcall GET '/v1/model/tradeoff?level=High&m_min=1&m_max=18446744073709551617'
expect_one_of "400 422" "tradeoff m_max 2^64+1"
hcall GET '/v1/render.svg?lip_corner_angle=NaN&lip_corner_extension=1e400&dental_show=0'
expect_one_of "400 422" "render.svg NaN / 1e400"
alive "tradeoff/render numbers"

# ---- deep nesting -----------------------------------------------------------------------
log "deep nesting"
deep=$(printf '%*s' 10000 '' | tr ' ' '[')
post_json POST /v1/responses "$deep" 400 "10,000 ["
post_json POST /v1/responses "{\"responses\":$deep" 400 "10,000 [ inside an object"
deepobj=$(for _ in $(seq 1 5000); do printf '{"a":'; done)
post_json POST /v1/solve "$deepobj" 400 "5,000 nested objects"
post_json PUT /v1/faces/fx "{\"features\":$(printf '%*s' 100 '' | tr ' ' '[')1$(printf '%*s' 100 '' | tr ' ' ']')}" \
  400 "100 nested arrays, balanced"

# ---- bodies: 10 MB, chunked, gzip ---------------------------------------------------------
log "10 MB, chunked and gzip bodies"
head -c $((10 << 20)) /dev/zero | tr '\0' ' ' >"$WORK/big.json"
for route in /v1/responses /v1/solve /v1/rigs; do
  hcall POST "$route" "${JSON[@]}" --data-binary @"$WORK/big.json"
  log "  10 MB to $route -> $STATUS"
  expect_one_of 413 "10 MB body to $route"
  alive "10 MB body to $route"
done
hcall PUT /v1/faces/fx "${JSON[@]}" --data-binary @"$WORK/big.json"
expect_one_of 413 "10 MB body to PUT /v1/faces"
hcall_nocap GET /healthz --data-binary @"$WORK/big.json" -X GET
log "  10 MB body on GET /healthz -> $STATUS"
expect_one_of 413 "10 MB body on a route without a body"
alive "10 MB bodies"

printf '%s' "{\"responses\":[$RESP_OK]}" >"$WORK/one.json"
hcall POST /v1/responses "${JSON[@]}" -H 'Transfer-Encoding: chunked' --data-binary @"$WORK/one.json"
log "  chunked body -> $STATUS"
expect_one_of 411 "chunked body on POST /v1/responses"
alive "chunked body"
hcall GET /healthz -H 'Transfer-Encoding: chunked' --data-binary @"$WORK/one.json" -X GET
log "  chunked body on GET -> $STATUS"
expect_one_of "411 413" "chunked body on GET /healthz"
alive "chunked GET"
gzip -c "$WORK/one.json" >"$WORK/one.json.gz"
hcall POST /v1/responses "${JSON[@]}" -H 'Content-Encoding: gzip' --data-binary @"$WORK/one.json.gz"
log "  gzip body -> $STATUS"
expect_one_of 415 "gzip body"
# A gzip bomb: 10 MB of spaces compress to ~10 kB; the edge must refuse before inflating.
gzip -c "$WORK/big.json" >"$WORK/big.json.gz"
hcall POST /v1/rigs "${JSON[@]}" -H 'Content-Encoding: gzip' --data-binary @"$WORK/big.json.gz"
log "  gzip bomb -> $STATUS"
expect_one_of 415 "gzip bomb (10 MB in ~10 kB)"
for enc in br deflate identity 'gzip, gzip'; do
  hcall POST /v1/responses "${JSON[@]}" -H "Content-Encoding: $enc" --data-binary @"$WORK/one.json"
  log "  Content-Encoding $enc -> $STATUS"
  expect_one_of 415 "Content-Encoding: $enc"
done
alive "compressed bodies"

# ---- Content-Length abuse (raw sockets) ------------------------------------------------------
log "Content-Length abuse"
body=$(cat "$WORK/one.json")
printf 'POST /v1/responses HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nConnection: close\r\n\r\n%s' "$body" >"$WORK/raw.bin"
raw_send 6
expect_raw 411 "no Content-Length on a body route" closed-ok
alive "no Content-Length"
printf 'POST /v1/responses HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 99999999999999999999999\r\nConnection: close\r\n\r\n%s' "$body" >"$WORK/raw.bin"
raw_send 6
expect_raw "400 413" "Content-Length 10^23" closed-ok
alive "huge Content-Length"
printf 'POST /v1/responses HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 104857600\r\nConnection: close\r\n\r\n%s' "$body" >"$WORK/raw.bin"
raw_send 6
expect_raw 413 "Content-Length 100 MB, small body" closed-ok
alive "100 MB Content-Length"
# Duplicate (also equal) Content-Length and CL + TE: tests/server/admission_test.cpp.
for cl in -1 ' 12abc' '0x10' '1,1' '+5'; do
  printf 'POST /v1/responses HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: %s\r\nConnection: close\r\n\r\n%s' "$cl" "$body" >"$WORK/raw.bin"
  raw_send 6
  expect_raw 400 "Content-Length '$cl'" closed-ok
done
alive "malformed Content-Length"
# Content-Length larger than what is sent: the body read must end at the read timeout.
printf 'POST /v1/responses HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 5000\r\nConnection: close\r\n\r\n{"responses":' >"$WORK/raw.bin"
raw_send 12
log "  short body -> status $(rawq .status), $(rawq .end) after $(rawq .seconds)s"
check "short body: the connection does not outlive the read timeout (2 s) by much" \
  seconds_below "$(rawq .seconds)" 8
check "short body: answered or closed, not held" test "$(rawq .end)" != timeout
if [[ $(rawq .status) != 0 ]]; then expect_raw "400 408" "short body"; fi
alive "body shorter than Content-Length"

# ---- unknown routes and methods ---------------------------------------------------------------
log "unknown routes and methods"
for p in /v1/nothing /v2/smiles /v1/smiles/extra /etc/passwd /v1/faces/x/y /.env /admin; do
  hcall GET "$p"
  log "  GET $p -> $STATUS"
  expect_one_of 404 "GET $p"
done
for m in PATCH PUT DELETE; do
  hcall "$m" /v1/smiles
  log "  $m /v1/smiles -> $STATUS"
  expect_one_of 405 "$m /v1/smiles"
  check "$m /v1/smiles: Allow header" hdr_match 'allow:.*GET'
done
hcall POST /healthz "${JSON[@]}" --data-binary '{}'
expect_one_of "405 413" "POST /healthz with a body"
hcall_nocap BREW /healthz
log "  BREW /healthz -> $STATUS"
expect_one_of "400 405 501" "unknown method BREW"
printf 'G@T /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw "400 405 501" "invalid method token" closed-ok
printf 'GARBAGE\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw "400" "garbage request line" closed-ok
printf 'GET /healthz HTTP/9.9\r\nHost: x\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw "200 400 505" "HTTP/9.9" closed-ok
printf '\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03' >"$WORK/raw.bin"
raw_send 6
# No line end ever comes: the read timeout answers 408 (a plain-HTTP answer is harmless).
expect_raw "400 408" "a TLS ClientHello" closed-ok
alive "unknown methods"

# ---- Host header (RFC 9112 §3.2) -------------------------------------------------------------
log "Host header"
printf 'GET /healthz HTTP/1.1\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "HTTP/1.1 without Host"
printf 'GET /healthz HTTP/1.1\r\nHost: a\r\nHost: b\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "HTTP/1.1 with two Host fields"
printf 'GET /healthz HTTP/1.0\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
check "HTTP/1.0 without Host: 200 (got $(rawq .status))" test "$(rawq .status)" = 200
# An invalid Host value, a control byte in any field value, whitespace before the colon.
printf 'GET /healthz HTTP/1.1\r\nHost: a b\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "Host with a space"
printf 'GET /healthz HTTP/1.1\r\nHost: a\001b\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "Host with a control byte"
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\nX-A: a\000b\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "NUL in a header value"
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\nUser-Agent: \033[31mred\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "ESC in a header value"
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\nX-A : 1\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "whitespace before the colon"
printf 'GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:%s\r\nConnection: close\r\n\r\n' "$PORT" >"$WORK/raw.bin"
raw_send 6
check "Host with a port: 200 (got $(rawq .status))" test "$(rawq .status)" = 200
# A C1 control in the path (U+009B, an 8-bit CSI), raw or percent-encoded.
printf 'GET /v1/faces/\302\23331m HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "C1 control in the path"
printf 'GET /v1/faces/%%C2%%9B31m HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' >"$WORK/raw.bin"
raw_send 6
expect_raw 400 "percent-encoded C1 control in the path"
alive "Host header"

# ---- junk request lines: bounded metrics, UTF-8 /metrics, escaped access log -----------------
log "junk request lines"
junk() {  # junk FROM TO: for each i, one request line of each junk kind
  "$PY" - "$PORT" "$1" "$2" <<'PYEOF'
import socket, sys
port, a, b = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
for i in range(a, b):
    for line in (b"T%dX /healthz HTTP/1.1" % i, b"\xff%d /healthz HTTP/1.1" % i,
                 b"\x1b[31mG%d /healthz HTTP/1.1" % i, b"GET /junk%d HTTP/1.1" % i):
        s = socket.create_connection(("127.0.0.1", port), timeout=5)
        s.sendall(line + b"\r\nHost: x\r\nConnection: close\r\n\r\n")
        while s.recv(65536):
            pass
        s.close()
PYEOF
}
series() { grep -c '^smiled_http_' "$WORK/h.body"; }
utf8_file() { "$PY" -c 'import sys; open(sys.argv[1], "rb").read().decode("utf-8")' "$1"; }
junk 0 1
hcall_nocap GET /metrics
hcall_nocap GET /metrics  # now /metrics counts itself too
series0=$(series)
junk 1 150
hcall_nocap GET /metrics
series1=$(series)
log "  http series: $series0 before, $series1 after 600 junk requests"
check "junk: /metrics answers 200" test "$STATUS" = 200
check "junk: the series count stays fixed ($series0 -> $series1)" test "$series0" = "$series1"
check "junk: /metrics is valid UTF-8" utf8_file "$WORK/h.body"
check "junk: no junk method is a label" body_lacks 'T7X'
check "junk: junk methods count as other" grep -q 'method="other"' "$WORK/h.body"
no_esc_in() { ! grep -q $'\x1b' "$1"; }
# The text log shows the ESC as \x1b, and the peer even though the line did not parse.
junk_line_has_peer() { grep -aF '\x1b[31mG7 ' "$1" | grep -q 'remote_addr=127\.0\.0\.1 '; }
check "junk: the access log has no raw ESC byte" no_esc_in "$WORK/server.log"
check "junk: the access log names the peer on junk lines" junk_line_has_peer "$WORK/server.log"
alive "junk request lines"

# ---- path traversal, NUL, invalid UTF-8 in paths ---------------------------------------------
log "path traversal and bad paths"
for p in '/v1/../etc/passwd' '/v1/%2e%2e/etc/passwd' '/v1/%2E%2E/%2E%2E/etc/passwd' \
  '/v1/faces/..%2f..%2fetc%2fpasswd' '/survey/../../etc/passwd' '/survey/%2e%2e%2f%2e%2e%2fetc%2fpasswd' \
  '/common/..%5c..%5cetc%5cpasswd' '/v1/./smiles' '/v1/faces/%00' '/v1/faces/f000%00.svg' \
  '/healthz%00' '/v1/faces/%ff%fe' '/v1/faces/%c0%ae%c0%ae' '/v1/faces/%e2%82' '/v1/faces/%0d%0aX-Injected:%201' \
  '/v1/faces/%'; do
  hcall_nocap GET "$p" --path-as-is
  log "  GET $p -> $STATUS"
  expect_one_of "400 404" "GET $p"
  check "GET $p: no file contents" body_lacks "root:"
  check "GET $p: no injected header" no_hdr 'x-injected'
done
alive "path traversal"

# ---- very long headers and URLs ----------------------------------------------------------------
log "long headers and URLs"
long=$(head -c 100000 /dev/zero | tr '\0' 'a')
hcall GET /healthz -H "X-Long: $long"
log "  100 kB header -> $STATUS"
expect_one_of 431 "100 kB header"
hdrs=()
for i in $(seq 1 300); do hdrs+=(-H "X-H$i: v"); done
hcall GET /healthz "${hdrs[@]}"
log "  300 headers -> $STATUS"
expect_one_of 431 "300 header fields"
alive "long headers"
hcall GET "/v1/faces/$(head -c 9000 /dev/zero | tr '\0' 'a')"
log "  9000-byte path -> $STATUS"
expect_one_of 414 "9000-byte path"
hcall GET "/v1/faces/$(head -c 3000 /dev/zero | tr '\0' 'a')"
log "  3000-byte path -> $STATUS"
expect_one_of "414" "3000-byte path"
hcall GET "/v1/smiles?level=High&x=$(head -c 20000 /dev/zero | tr '\0' 'a')"
log "  20 kB query -> $STATUS"
expect_one_of "414 422 431" "20 kB query string"
hcall GET "/v1/smiles?$(for i in $(seq 1 2000); do printf 'a%d=1&' "$i"; done)level=High"
log "  2000 query parameters -> $STATUS"
expect_one_of "414 422" "2000 query parameters"
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: %s\r\nConnection: close\r\n\r\n' \
  "$(head -c 1000000 /dev/zero | tr '\0' 'b')" >"$WORK/raw.bin"
raw_send 10
expect_raw 431 "1 MB header line (raw)" closed-ok
# A request line beyond the header cap, and one that never ends, get an answer (not a
# silent close): httplib writes nothing when the first line fails (issue 14 probe).
printf 'GET /%s HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' \
  "$(head -c 70000 /dev/zero | tr '\0' 'a')" >"$WORK/raw.bin"
raw_send 10
expect_raw 431 "70 kB request line (raw)"
printf 'GET /heal' >"$WORK/raw.bin"
raw_send 6
expect_raw 408 "request line cut short (raw)"
alive "long URLs"

# ---- invalid UTF-8 in JSON strings -----------------------------------------------------------
log "invalid UTF-8 in JSON"
printf '{"features":{"lip_corner_angle":8,"lip_corner_extension":0.4,"dental_show":0},"label":"\xff\xfe\xc0\xaf"}' >"$WORK/bad8.json"
hcall PUT /v1/faces/futf8 "${JSON[@]}" --data-binary @"$WORK/bad8.json"
log "  invalid UTF-8 label -> $STATUS"
expect_one_of "400 422" "invalid UTF-8 in a label"
printf '{"responses":[{"id":"0d9f3c5e-7a51-4c1e-9b1e-2f6a9c1d4e77","face_id":"f000","participant_id":"p\xed\xa0\x80","quality":6,"intent":"happy","created_at":"2026-12-12T10:15:00Z"}]}' >"$WORK/bad8.json"
hcall POST /v1/responses "${JSON[@]}" --data-binary @"$WORK/bad8.json"
log "  UTF-8 surrogate in participant_id -> $STATUS"
expect_one_of "400 422" "UTF-8-encoded surrogate"
post_json PUT /v1/faces/futf8 "${FACE_OK/hostile/\\ud800}" "200 201 400 422" "lone surrogate escape"
printf '{"responses":[],"\x00":1}' >"$WORK/bad8.json"
hcall POST /v1/responses "${JSON[@]}" --data-binary @"$WORK/bad8.json"
expect_one_of "400 422" "NUL byte in a JSON key"
printf '\xef\xbb\xbf{"responses":[]}' >"$WORK/bad8.json"
hcall POST /v1/responses "${JSON[@]}" --data-binary @"$WORK/bad8.json"
expect_one_of "400 422" "UTF-8 BOM before the object"
hcall_nocap GET "/v1/smiles?level=%ff%fe&count=1"
expect_one_of "400 404 422" "invalid UTF-8 in a query value"
alive "invalid UTF-8"

# ---- wrong Content-Type ------------------------------------------------------------------------
hcall POST /v1/responses -H 'Content-Type: text/plain' --data-binary @"$WORK/one.json"
expect_one_of 415 "text/plain body"
hcall POST /v1/responses -H 'Content-Type: application/x-www-form-urlencoded' --data-binary @"$WORK/one.json"
log "  form-urlencoded body -> $STATUS"
expect_one_of 415 "form body"
# Multipart and mixed-case form media types: tests/server/admission_test.cpp.
alive "content types"

# ---- glTF uploads -------------------------------------------------------------------------------
log "glTF uploads"
GLB_Q='name=hostile&upper_lip=1&lower_lip=2&mouth_corner_left=3&mouth_corner_right=4&pupil_left=5&pupil_right=6'
GLB=(-H 'Content-Type: model/gltf-binary')
head -c 4096 /dev/urandom >"$WORK/random.glb"
hcall POST "/v1/rigs?$GLB_Q" "${GLB[@]}" --data-binary @"$WORK/random.glb"
log "  4 kB random bytes -> $STATUS"
expect_one_of 422 "random bytes as GLB"
{ printf 'glTF\x02\x00\x00\x00\xff\xff\xff\x7f\xff\xff\xff\x7fJSON'; head -c 200 /dev/urandom; } >"$WORK/magic.glb"
hcall POST "/v1/rigs?$GLB_Q" "${GLB[@]}" --data-binary @"$WORK/magic.glb"
log "  glTF magic + huge chunk length -> $STATUS"
expect_one_of 422 "GLB magic with bogus lengths"
printf 'glTF' >"$WORK/tiny.glb"
hcall POST "/v1/rigs?$GLB_Q" "${GLB[@]}" --data-binary @"$WORK/tiny.glb"
expect_one_of 422 "4-byte GLB"
hcall POST "/v1/rigs?$GLB_Q" "${GLB[@]}" --data-binary ''
expect_one_of "411 422" "empty GLB"
alive "random GLB"
FACECAP=${SMILED_RIGS_DIR:-}/facecap.glb
if [[ -f $FACECAP ]]; then
  size=$(stat -c %s "$FACECAP")
  FQ='name=facecap&mesh=2&upper_lip=1453&lower_lip=1095&mouth_corner_left=1538&mouth_corner_right=1427&pupil_left=node:grp_eyeRight&pupil_right=node:grp_eyeLeft'
  for cut in 12 20 1000 $((size / 2)) $((size - 1)); do
    head -c "$cut" "$FACECAP" >"$WORK/cut.glb"
    hcall POST "/v1/rigs?$FQ" "${GLB[@]}" --data-binary @"$WORK/cut.glb"
    log "  facecap.glb cut to $cut of $size bytes -> $STATUS"
    expect_one_of 422 "facecap.glb truncated to $cut bytes"
  done
  # Bytes flipped in the middle (binary chunk) and in the JSON chunk.
  "$PY" - "$FACECAP" "$WORK/flip.glb" <<'PYEOF'
import random, sys
data = bytearray(open(sys.argv[1], "rb").read())
rng = random.Random(8)
for _ in range(200):
    i = rng.randrange(20, len(data))
    data[i] = rng.randrange(256)
open(sys.argv[2], "wb").write(data)
PYEOF
  hcall POST "/v1/rigs?$FQ" "${GLB[@]}" --data-binary @"$WORK/flip.glb"
  log "  facecap.glb with 200 random bytes changed -> $STATUS"
  check "flipped facecap.glb: not a 5xx ($STATUS)" test "${STATUS:0:1}" != 5
  check "flipped facecap.glb: answered" test "$STATUS" != 000
  hcall POST "/v1/rigs?${FQ/mesh=2/mesh=99}" "${GLB[@]}" --data-binary @"$FACECAP"
  log "  facecap.glb mesh=99 -> $STATUS"
  expect_one_of 422 "facecap.glb with a mesh that does not exist"
  hcall POST "/v1/rigs?${FQ/upper_lip=1453/upper_lip=99999999}" "${GLB[@]}" --data-binary @"$FACECAP"
  log "  facecap.glb vertex 99999999 -> $STATUS"
  expect_one_of 422 "facecap.glb with a vertex past the mesh"
  hcall POST "/v1/rigs?$FQ" "${GLB[@]}" --data-binary @"$FACECAP"
  log "  intact facecap.glb -> $STATUS"
  check "intact facecap.glb registers (200/201): $STATUS" in_list "$STATUS" "200 201"
  alive "facecap.glb uploads"
else
  log "  (no \$SMILED_RIGS_DIR/facecap.glb: truncated-facecap cases skipped)"
fi

# ---- slowloris ---------------------------------------------------------------------------------
log "slowloris (one byte per 0.5 s; --read-timeout 2)"
RAWOUT=$("$PY" "$RAW" slow "$PORT" 0.5 20)
log "  slow headers -> status $(rawq .status), $(rawq .end) after $(rawq .seconds)s, $(rawq .bytes_sent) bytes sent"
check "slowloris: cut off (not served to the end)" test "$(rawq .end)" != limit
check "slowloris: cut within ~read timeout (< 6 s, took $(rawq .seconds)s)" \
  seconds_below "$(rawq .seconds)" 6
if [[ $(rawq .status) != 0 ]]; then expect_raw 408 "slowloris answer"; fi
alive "slowloris"
# Several at once, then the server still serves.
slow_pids=()
for i in 1 2 3 4; do
  "$PY" "$RAW" slow "$PORT" 0.5 20 >"$WORK/slow.$i.json" &
  slow_pids+=($!)
done
sleep 1
hcall GET /healthz
log "  healthz during 4 slow clients -> $STATUS"
check "healthz during slow clients is answered (200 or 503): $STATUS" in_list "$STATUS" "200 503"
wait "${slow_pids[@]}"
for f in "$WORK"/slow.*.json; do
  check "parallel slowloris $(basename "$f"): cut in < 6 s" \
    "$PY" -c "import json,sys; r=json.load(open('$f')); sys.exit(0 if r['end']!='limit' and r['seconds']<6 else 1)"
done
alive "parallel slowloris"

# ---- more connections than workers + queue ------------------------------------------------------
log "capacity: 6 stalled connections + 20 concurrent requests (--threads 2 --max-queued 2)"
RAWOUT=$("$PY" "$RAW" flood "$PORT" 6 20 15)
n503=$(rawq '[.results[] | select(.status == 503)] | length')
n200=$(rawq '[.results[] | select(.status == 200)] | length')
nbad=$(rawq '[.results[] | select(.status != 503 and .status != 200)] | length')
nra=$(rawq '[.results[] | select(.status == 503 and .retry_after != null)] | length')
nprob=$(rawq '[.results[] | select(.status == 503 and .problem_status == 503)] | length')
slowest=$(rawq '[.results[].seconds] | max')
log "  held $(rawq .held): $n200 x 200, $n503 x 503 ($nra with Retry-After), $nbad other; slowest ${slowest}s"
check "capacity: some 503" test "$n503" -gt 0
check "capacity: every 503 has Retry-After" test "$nra" = "$n503"
check "capacity: every 503 is problem+json" test "$nprob" = "$n503"
check "capacity: only 200 or 503 ($nbad others: $(rawq -c '[.results[] | select(.status != 503 and .status != 200)]'))" \
  test "$nbad" = 0
check "capacity: nothing hung (slowest ${slowest}s < 15)" seconds_below "$slowest" 14.9
sleep 0.5
alive "capacity flood"
# Many plain concurrent curls: all answered, none hang.
par_pids=()
for i in $(seq 1 30); do
  curl -s -o /dev/null -w '%{http_code}\n' --max-time 15 "$BASE/v1/smiles?level=High&count=1" >"$WORK/par.$i" &
  par_pids+=($!)
done
wait "${par_pids[@]}"
codes=$(cat "$WORK"/par.* | sort | uniq -c | tr -s ' ' | tr '\n' ';')
log "  30 concurrent GET /v1/smiles: $codes"
check "30 concurrent: only 200/503 ($codes)" bash -c '! grep -vqE "^(200|503)$" "$@"' _ "$WORK"/par.*
alive "30 concurrent"

# ---- features outside the contract's ranges (last: an accepted one would skew the model)
post_json PUT /v1/faces/fr "${FACE_OK/8.0/1e308}" 422 "feature 1e308 (finite, beyond [-180, 180])"
post_json PUT /v1/faces/fr "${FACE_OK/8.0/181}" 422 "lip_corner_angle 181 (beyond [-180, 180])"
post_json PUT /v1/faces/fr "${FACE_OK/0.46/-1}" 422 "lip_corner_extension -1 (below 0)"

# ---- tokens -------------------------------------------------------------------------------------
log "bearer tokens (second server)"
stop_server
ADMIN=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
CLIENT=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
INGEST=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
DB="$WORK/tokens.db" start_server --demo --threads 2 --max-queued 2 --read-timeout 2 \
  --token "admin:$ADMIN" --token "client:$CLIENT" --token "ingest:$INGEST"
auth_case() {  # auth_case CODE description METHOD PATH [curl args]
  local code=$1 what=$2 method=$3 path=$4
  shift 4
  hcall "$method" "$path" "$@"
  log "  $what -> $STATUS"
  if [[ $code == 2* ]]; then
    check "$what: $code" test "$STATUS" = "$code"
  else
    expect_one_of "$code" "$what"
  fi
  if [[ $code == 401 ]]; then
    check "$what: WWW-Authenticate: Bearer" hdr_match 'www-authenticate: *bearer'
  fi
}
auth_case 200 "healthz without a token" GET /healthz
auth_case 401 "smiles without a token" GET '/v1/smiles?level=High&count=1'
auth_case 401 "smiles with an unknown token" GET '/v1/smiles?level=High&count=1' \
  -H "Authorization: Bearer ${CLIENT:0:31}x"
# Basic instead of Bearer, empty bearer, prefix / suffix of a token:
# tests/server/admission_test.cpp.
auth_case 401 "8 kB token" GET '/v1/smiles?level=High&count=1' \
  -H "Authorization: Bearer $(head -c 8000 /dev/zero | tr '\0' 'A')"
auth_case 200 "admin token on a client route" GET /v1/rigs -H "Authorization: Bearer $ADMIN"
auth_case 200 "client token on a client route" GET /v1/rigs -H "Authorization: Bearer $CLIENT"
auth_case 403 "client token on an admin route" PUT /v1/faces/fa "${JSON[@]}" \
  -H "Authorization: Bearer $CLIENT" --data-binary "$FACE_OK"
auth_case 403 "ingest token on an admin route" PUT /v1/faces/fa "${JSON[@]}" \
  -H "Authorization: Bearer $INGEST" --data-binary "$FACE_OK"
auth_case 403 "client token on an ingest route" POST /v1/responses "${JSON[@]}" \
  -H "Authorization: Bearer $CLIENT" --data-binary @"$WORK/one.json"
auth_case 403 "ingest token on a client route" GET /v1/rigs -H "Authorization: Bearer $INGEST"
# survey/next is the tablet's call (it leases faces): the ingest role, as POST /v1/responses.
NEXT='/v1/survey/next?participant_id=it-auth&count=3&tablet_id=it-tab'
auth_case 401 "survey/next without a token" GET "$NEXT"
auth_case 403 "client token on survey/next" GET "$NEXT" -H "Authorization: Bearer $CLIENT"
auth_case 200 "ingest token on survey/next" GET "$NEXT" -H "Authorization: Bearer $INGEST"
auth_case 200 "admin token on survey/next" GET "$NEXT" -H "Authorization: Bearer $ADMIN"
auth_case 401 "no token on an admin route" POST /v1/model/retrain
auth_case 401 "a bad token before the body is checked" POST /v1/responses "${JSON[@]}" \
  -H "Authorization: Bearer nope" --data-binary @"$WORK/big.json"
auth_case 201 "admin token on an admin route" PUT /v1/faces/fa "${JSON[@]}" \
  -H "Authorization: Bearer $ADMIN" --data-binary "$FACE_OK"
hcall GET /healthz
expect_status 200 "tokens: healthz at the end"
check "tokens: server still running" kill -0 "$SERVER_PID"

check "no 5xx other than 503 in the access log" \
  bash -c '! grep -E "\[access\].* status=5[0-9]{2}" "$1" | grep -qv " status=503"' _ "$WORK/server.log"
finish
