#!/usr/bin/env bash
# Ingest → automatic retrain → model with bins and ANOVA → smiles at every level;
# replays and conflicts; every documented error of the ingest routes; a restart keeps the
# data and serves the same model version with byte-identical smiles.
source "$(dirname "$0")/lib.sh"
# This script checks the sweep's order of survey/next (the default policy) and that a
# retrain of unchanged data changes nothing. The adaptive policy creates stimuli from
# survey/next, which is new data; it has its own tests (tests/server/adaptive_*_test.cpp).

"$SMILED_BIN" simulate >"$WORK/sim.json"
check "simulate prints faces" test "$(jq '.faces | length' "$WORK/sim.json")" = 64
check "simulate prints about 10000 responses" test "$(jq '.responses | length' "$WORK/sim.json")" -ge 9000
check "simulate is deterministic" cmp -s "$WORK/sim.json" <("$SMILED_BIN" simulate)

start_server
call GET /readyz
expect_problem 503 "readyz before any data"
call GET "/v1/smiles?level=High&count=1"
expect_problem 503 "smiles before a model"
check "no-model problem type" test "$(jqb .type)" = "urn:smiled:problem:no-model"
# Issue 18: an empty server tells the survey there is nothing to rate yet (faces: 0).
call GET "/v1/survey/next?participant_id=it-early&count=5"
expect_problem 404 "survey next on an empty server"
check "empty server: survey-complete with faces 0" \
  jq -e '.type == "urn:smiled:problem:survey-complete" and .faces == 0' <<<"$BODY" >/dev/null

# Faces through PUT /v1/faces/{id}.
for id in $(jq -r '.faces[].id' "$WORK/sim.json"); do
  jq -c --arg id "$id" '.faces[] | select(.id == $id) | del(.id)' "$WORK/sim.json" >"$WORK/face.json"
  call PUT "/v1/faces/$id" -H 'Content-Type: application/json' --data-binary @"$WORK/face.json"
  [[ $STATUS == 201 ]] || expect_status 201 "PUT face $id"
done
call PUT /v1/faces/f000 -H 'Content-Type: application/json' --data-binary @"$WORK/face.json"
expect_status 200 "PUT an existing face again"
call GET /v1/faces
expect_status 200 "GET faces"
check "64 faces listed" test "$(jqb '.faces | length')" = 64
check "all pending before responses" test "$(jqb '[.faces[] | select(.status == "pending")] | length')" = 64

# Responses in batches of 500.
total=$(jq '.responses | length' "$WORK/sim.json")
for ((i = 0; i < total; i += 500)); do
  jq -c --argjson i $i '{responses: .responses[$i:$i+500]}' "$WORK/sim.json" >"$WORK/batch.json"
  call POST /v1/responses -H 'Content-Type: application/json' --data-binary @"$WORK/batch.json"
  [[ $STATUS == 200 ]] || expect_status 200 "batch at $i"
done
# A replay is harmless and counted.
call POST /v1/responses -H 'Content-Type: application/json' --data-binary @"$WORK/batch.json"
expect_status 200 "replay of a batch"
check "replay counts duplicates" test "$(jqb .duplicates)" = "$(jq '.responses | length' "$WORK/batch.json")"
check "replay accepts nothing" test "$(jqb .accepted)" = 0

# The same id with other content is a conflict, and nothing of that batch is stored.
conflict=$(jq -c '.responses[0] | .quality = (if .quality == 7 then 1 else 7 end)' "$WORK/batch.json")
fresh='{"id":"11111111-2222-4333-8444-555555555555","face_id":"f001","participant_id":"it-p1","quality":5,"intent":"happy","created_at":"2026-12-12T10:15:00Z"}'
call POST /v1/responses -H 'Content-Type: application/json' -d "{\"responses\":[$fresh,$conflict]}"
expect_problem 409 "same id, other content"
check "409 names the item" test "$(jqb '.errors[0].path')" = "responses[1].id"
call POST /v1/responses -H 'Content-Type: application/json' -d "{\"responses\":[$fresh]}"
check "the conflicting batch stored nothing" test "$(jqb .accepted)" = 1

# Every bad item is listed in one 422.
bad='{"responses":[{"id":"nope","face_id":"f001","participant_id":"p","quality":9,"intent":"smug","created_at":"yesterday"},{"id":"21111111-2222-4333-8444-555555555555","face_id":"zzz","participant_id":"p","quality":3,"intent":"happy","created_at":"2026-12-12T10:15:00Z"}]}'
call POST /v1/responses -H 'Content-Type: application/json' -d "$bad"
expect_problem 422 "invalid items"
check "422 lists responses[0].quality" jq -e '[.errors[].path] | index("responses[0].quality")' <<<"$BODY" >/dev/null
check "422 lists responses[0].intent" jq -e '[.errors[].path] | index("responses[0].intent")' <<<"$BODY" >/dev/null
check "422 lists responses[0].created_at" jq -e '[.errors[].path] | index("responses[0].created_at")' <<<"$BODY" >/dev/null
check "422 lists responses[0].id" jq -e '[.errors[].path] | index("responses[0].id")' <<<"$BODY" >/dev/null
check "422 lists responses[1].face_id (unknown face)" jq -e '[.errors[].path] | index("responses[1].face_id")' <<<"$BODY" >/dev/null
check "422 detail counts the errors" test "$(jqb .detail)" = "$(jqb '.errors | length') invalid field(s); nothing was stored"
two_unknown='{"responses":[{"id":"41111111-2222-4333-8444-555555555555","face_id":"nope1","participant_id":"p","quality":3,"intent":"happy","created_at":"2026-12-12T10:15:00Z"},{"id":"51111111-2222-4333-8444-555555555555","face_id":"nope2","participant_id":"p","quality":3,"intent":"happy","created_at":"2026-12-12T10:15:00Z"}]}'
call POST /v1/responses -H 'Content-Type: application/json' -d "$two_unknown"
expect_problem 422 "two unknown faces"
check "422 lists both unknown faces" test "$(jqb -c '[.errors[].path]')" = '["responses[0].face_id","responses[1].face_id"]'
call POST /v1/responses -H 'Content-Type: application/json' -d '{"responses":[{"id":"31111111-2222-4333-8444-555555555555","face_id":"nosuch","participant_id":"p","quality":3,"intent":"happy","created_at":"2026-12-12T10:15:00Z"}]}'
expect_problem 422 "unknown face"
call POST /v1/responses -H 'Content-Type: application/json' -d '{"responses":[]}'
expect_problem 422 "empty batch"
call POST /v1/responses -H 'Content-Type: application/json' -d '{"responses": 3}'
expect_problem 422 "responses not an array"
call POST /v1/responses -H 'Content-Type: application/json' -d '{"responses":[{"id":'
expect_problem 400 "truncated JSON"
call POST /v1/responses -H 'Content-Type: text/plain' -d '{"responses":[]}'
expect_problem 415 "wrong content type"
# Response ids are UUIDs, compared without case (issue 14).
post_one() { call POST /v1/responses -H 'Content-Type: application/json' -d "{\"responses\":[$1]}"; }
# One participant per UUID (in lower case): a participant rates f002 once (issue 15).
item() {  # item ID CREATED_AT QUALITY [EXTRA_JSON_MEMBERS]
  printf '{"id":"%s","face_id":"f002","participant_id":"it-case-%s","quality":%s,"intent":"happy","created_at":"%s"%s}' \
    "$1" "${1,,}" "$3" "$2" "${4:+,$4}"
}
call GET /v1/faces/f002
n_before=$(jqb .n)
post_one "$(item 7aaaaaaa-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4)"
check "a lower-case id is accepted" test "$(jqb .accepted)" = 1
post_one "$(item 7AAAAAAA-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4)"
expect_status 200 "the same UUID in upper case"
check "the upper-case UUID is a duplicate" test "$(jqb -c '[.accepted, .duplicates]')" = '[0,1]'
post_one "$(item 7AAAAAAA-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 5)"
expect_problem 409 "the upper-case UUID with another quality"
check "409 names the upper-case item" test "$(jqb '.errors[0].path')" = "responses[0].id"
call GET /v1/faces/f002
check "the UUID is counted once" test "$(jqb .n)" = $((n_before + 1))

# Impossible dates are refused; a leap second is valid; replays compare instants (issue 14).
for when in 2026-02-30T00:00:00Z 2026-04-31T12:00:00Z 2100-02-29T00:00:00Z; do
  post_one "$(item 7bbbbbbb-2222-4333-8444-555555555555 "$when" 4)"
  expect_problem 422 "created_at $when"
  check "422 names created_at for $when" test "$(jqb -c '[.errors[].path]')" = '["responses[0].created_at"]'
done
post_one "$(item 7ccccccc-2222-4333-8444-555555555555 2016-12-31T23:59:60Z 4)"
expect_status 200 "a leap second"
post_one "$(item 7ddddddd-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4)"
expect_status 200 "a response at 10:15Z"
post_one "$(item 7ddddddd-2222-4333-8444-555555555555 2026-12-12T11:15:00+01:00 4)"
expect_status 200 "the same instant written with an offset"
check "the same instant is a duplicate" test "$(jqb .duplicates)" = 1
post_one "$(item 7ddddddd-2222-4333-8444-555555555555 2026-12-12T10:15:00+01:00 4)"
expect_problem 409 "another instant"

# A 409 lists every conflicting id (issue 14).
call POST /v1/responses -H 'Content-Type: application/json' -d "{\"responses\":[$(item 7ddddddd-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 6),$(item 7eeeeeee-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4),$(item 7AAAAAAA-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 1)]}"
expect_problem 409 "two conflicting ids in one batch"
check "409 lists both conflicting ids" test "$(jqb -c '[.errors[].path]')" = '["responses[0].id","responses[2].id"]'
post_one "$(item 7eeeeeee-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4)"
check "the conflicting batch stored nothing" test "$(jqb .accepted)" = 1

# The same UUID twice in one batch (case differs): counted once; with other content a 409
# naming the earlier item, not "already stored" (probe, issue 14).
call GET /v1/faces/f002
n_before=$(jqb .n)
call POST /v1/responses -H 'Content-Type: application/json' -d "{\"responses\":[$(item 7abababa-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4),$(item 7ABABABA-2222-4333-8444-555555555555 2026-12-12T10:15:00.000Z 4)]}"
check "one UUID twice in a batch: accepted once" test "$(jqb -c '[.accepted, .duplicates]')" = '[1,1]'
call GET /v1/faces/f002
check "one UUID twice in a batch: counted once" test "$(jqb .n)" = $((n_before + 1))
call POST /v1/responses -H 'Content-Type: application/json' -d "{\"responses\":[$(item 7acacaca-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4),$(item 7ACACACA-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 5)]}"
expect_problem 409 "one UUID twice in a batch with another quality"
check "409 names the later item" test "$(jqb -c '[.errors[].path]')" = '["responses[1].id"]'
check "409 says it repeats the earlier item" jq -e '.errors[0].message | contains("repeats responses[0] of this batch")' <<<"$BODY" >/dev/null
post_one "$(item 7acacaca-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 5)"
check "the in-batch conflict stored nothing" test "$(jqb .accepted)" = 1

# One rating per participant and face (issue 15): a new id for a face the participant has
# rated is a 409 naming face_id, and nothing of its batch is stored.
call GET /v1/faces/f002
n_before=$(jqb .n)
again=$(item 7dadadad-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 3 | jq -c '.participant_id = "it-case-7ddddddd-2222-4333-8444-555555555555"')
post_one "$again"
expect_problem 409 "a second rating of f002 by one participant"
check "409 already-rated names face_id" test "$(jqb -c '[.type, .errors[0].path]')" = '["urn:smiled:problem:already-rated","responses[0].face_id"]'
call GET /v1/faces/f002
check "the second rating is not counted" test "$(jqb .n)" = "$n_before"

# shown_ms: optional, bounded, stored, part of the replay comparison (issue 18).
post_one "$(item 7fffffff-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4 '"shown_ms":1500')"
expect_status 200 "a response with shown_ms"
post_one "$(item 7fffffff-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4 '"shown_ms":1500')"
check "the same shown_ms is a duplicate" test "$(jqb -c '[.accepted, .duplicates]')" = '[0,1]'
post_one "$(item 7fffffff-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4 '"shown_ms":1501')"
expect_problem 409 "another shown_ms"
post_one "$(item 7fffffff-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4)"
expect_problem 409 "shown_ms left out on a replay"
for bad_ms in -1 86400001 1.5 '"12"' null; do
  post_one "$(item 70000000-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4 "\"shown_ms\":$bad_ms")"
  expect_problem 422 "shown_ms $bad_ms"
  check "422 names shown_ms for $bad_ms" test "$(jqb -c '[.errors[].path]')" = '["responses[0].shown_ms"]'
done
post_one "$(item 70000000-2222-4333-8444-555555555555 2026-12-12T10:15:00Z 4 '"shown_ms":86400000')"
expect_status 200 "the largest shown_ms"

call PUT /v1/faces/f999 -H 'Content-Type: application/json' -d '{"features":{"lip_corner_angle":"x","lip_corner_extension":0.4,"dental_show":0}}'
expect_problem 422 "face with a string feature"
check "names the feature" test "$(jqb '.errors[0].path')" = "features.lip_corner_angle"
call PUT /v1/faces/f001 -H 'Content-Type: application/json' -d '{"features":{"lip_corner_angle":1,"lip_corner_extension":0.4,"dental_show":0}}'
expect_problem 409 "changing a rated face's features"

# The debounced trainer publishes a model.
for _ in $(seq 1 100); do
  call GET /v1/model
  [[ $STATUS == 200 ]] && break
  sleep 0.2
done
expect_status 200 "a model after ingest"
# Wait until the trainer has caught up with every ingest (state idle twice in a row).
for _ in $(seq 1 100); do
  call GET /v1/model
  if [[ $(jqb .training.state) == idle ]]; then
    sleep 0.5
    call GET /v1/model
    [[ $(jqb .training.state) == idle ]] && break
  fi
  sleep 0.2
done
# GET /v1/model is revalidated with its ETag.
call GET /v1/model
etag=$(grep -i '^etag:' <<<"$HEADERS" | cut -d' ' -f2- | tr -d '\r')
check "GET /v1/model has an ETag" test -n "$etag"
call GET /v1/model -H "If-None-Match: $etag"
expect_status 304 "GET /v1/model revalidated"
call GET /v1/model -H 'If-None-Match: "other"'
expect_status 200 "GET /v1/model with another ETag"
version=$(jqb .version)
check "4 bins" test "$(jqb '.bins | length')" = 4
check "labels None..High" test "$(jqb '[.bins[].label] | join(",")')" = "None,Low,Medium,High"
check "ANOVA significant" jq -e '.anova.p < 0.001' <<<"$BODY" >/dev/null
check "adjacent post-hoc pairs significant" jq -e '[.posthoc.pairs[] | select(.adjacent) | .significant] | all' <<<"$BODY" >/dev/null
check "r auto on the 4x4x4 sweep" jq -e '(.pvl.defaults.r - 0.495) | fabs < 0.001' <<<"$BODY" >/dev/null
check "training status reported" test "$(jqb .training.state)" != null
call GET /readyz
expect_status 200 "ready with a model"
call GET /v1/faces/f017
expect_status 200 "one face"
check "face has aggregates" jq -e '.n > 0 and .se > 0' <<<"$BODY" >/dev/null
call GET "/v1/faces?status=used"
check "used faces have bins" jq -e '[.faces[].bin] | all(. != null)' <<<"$BODY" >/dev/null
call GET /v1/survey/next?participant_id=it-new
expect_status 200 "survey next"
check "survey next names a face" test "$(jqb .face.id)" != null
call GET /v1/survey/next
expect_problem 422 "survey next without participant"
# Issue 18: ?count=N lists the next N faces (the first is the one count=1 gives), the same
# for the same data and tablet; 1..50, anything else a 422 naming query.count.
call GET "/v1/survey/next?participant_id=it-new&count=5&tablet_id=it-tab"
expect_status 200 "survey next count=5"
check "count=5: 5 distinct faces" jq -e '(.faces | length) == 5 and ([.faces[].id] | unique | length) == 5' <<<"$BODY" >/dev/null
check "count=5: face is the first of faces" jq -e '.face == .faces[0]' <<<"$BODY" >/dev/null
five=$BODY
call GET "/v1/survey/next?participant_id=it-new&count=5&tablet_id=it-tab"
check "count=5 is deterministic" test "$BODY" = "$five"
call GET "/v1/survey/next?participant_id=it-new&tablet_id=it-tab"
check "no count: one face, the first of count=5" \
  test "$(jqb '[(.faces | length), .face.id] | @csv')" = "1,$(jq -r '.faces[0].id | @json' <<<"$five")"
# Issue 15: a tablet holds its latest answer only (the count=1 above freed four faces); asked
# again it gets its own face first and the same five. Another tablet of the participant is
# not handed the faces out with it-tab.
call GET /v1/faces
nfaces=$(jqb '.faces | length')
call GET "/v1/survey/next?participant_id=it-new&count=5&tablet_id=it-tab"
check "count=5 again after count=1: the same five" test "$BODY" = "$five"
check "remaining: every face is unrated" test "$(jqb .remaining)" = "$nfaces"
call GET "/v1/survey/next?participant_id=it-new&count=5&tablet_id=it-tab2"
check "another tablet: none of it-tab's faces" \
  jq -e --argjson five "$five" '[.faces[].id] - [$five.faces[].id] | length == 5' <<<"$BODY" >/dev/null
call GET "/v1/survey/next?participant_id=it-new&count=50"
check "count=50: 50 faces" test "$(jqb '.faces | length')" = 50
for bad in 0 51 -1 x 1.5 ""; do
  call GET "/v1/survey/next?participant_id=it-new&count=$bad"
  expect_problem 422 "survey next count=$bad"
  check "count=$bad names query.count" test "$(jqb '.errors[0].path')" = "query.count"
done
call GET "/v1/survey/next?participant_id=it-new&count=1&count=2"
expect_problem 422 "survey next with count twice"
# Issue 18: the participant id rule is served once, and is the one applied.
call GET /v1/survey/config
expect_status 200 "survey config"
check "config: participant id pattern" test "$(jqb '.participant_id.pattern')" = '^[A-Za-z0-9._:@-]{1,128}$'
check "config: participant id max length" test "$(jqb '.participant_id.max_length')" = 128
check "config: participant id rule in words" jq -e '.participant_id.rule | test("128")' <<<"$BODY" >/dev/null
call GET "/v1/survey/next?participant_id=a@b:c"
expect_status 200 "survey next accepts @ and :"
call GET "/v1/survey/next?participant_id=$(printf 'x%.0s' {1..129})"
expect_problem 422 "survey next: a 129-character participant id"

for level in None Low Medium High 0 3; do
  call GET "/v1/smiles?level=$level&count=5&seed=42"
  expect_status 200 "smiles at $level"
  check "5 points at $level" test "$(jqb '.points | length')" = 5
done
call GET "/v1/smiles?level=High&count=20&seed=7"
first=$BODY
call GET "/v1/smiles?level=High&count=20&seed=7"
check "same seed, same points" test "$BODY" = "$first"
call GET "/v1/smiles?level=Ecstatic&count=1"
expect_problem 422 "unknown level"
call GET "/v1/smiles?level=High&count=1001"
expect_problem 422 "count too large"
call GET "/v1/smiles?level=High&count=1&seed=18446744073709551616"
expect_problem 422 "seed beyond 64 bits"
call GET "/v1/smiles?level=High&count=1&seed=18446744073709551615"
expect_status 200 "the largest seed"
call GET "/v1/smiles?level=High&count=1&t=2"
expect_problem 422 "t out of range"
call GET "/v1/smiles?level=High&count=1&bogus=1"
expect_problem 422 "unknown parameter"
call GET "/v1/smiles?level=High&count=3&seed=1&m=1&n=40"
expect_problem 422 "empty region"
check "empty region carries the parameters" test "$(jqb -c '[.params.m, .params.n]')" = '[1,40]'
call GET "/v1/smiles?level=Ecstatic&count=1"
check "unknown level lists the levels" jqb -e '.levels | index("High")'
call GET "/v1/smiles?level=High&count=5&seed=3&m=auto"
expect_status 200 "m = auto"
check "m = auto says so" test "$(jqb .params.m_rule)" = auto
auto_m=$(jqb .params.m)
auto_points=$(jqb -c .points)
call GET "/v1/model/tradeoff?level=High"
check "m = auto is the tradeoff's auto_m" test "$(jqb .auto_m)" = "$auto_m"
call GET "/v1/smiles?level=High&count=5&seed=3&m=$auto_m"
check "an explicit m is fixed" test "$(jqb .params.m_rule)" = fixed
check "m = auto samples as that m" test "$(jqb -c .points)" = "$auto_points"
call GET "/v1/smiles?level=High&count=1&m=most"
expect_problem 422 "m neither a number nor auto"
check "bad m names query.m" test "$(jqb '.errors[0].path')" = query.m
call GET "/v1/smiles?level=High&count=3&seed=1&model_version=999"
expect_problem 404 "unknown model version"
call GET "/v1/model/tradeoff?level=High&m_min=1&m_max=6"
expect_status 200 "tradeoff"
check "6 tradeoff points" test "$(jqb '.points | length')" = 6
call GET /v1/model/versions
check "versions listed" jq -e '.versions | length >= 1' <<<"$BODY" >/dev/null
call GET "/v1/model/versions/$version"
expect_status 200 "a version by number"
etag=$(grep -i '^etag:' <<<"$HEADERS" | cut -d' ' -f2- | tr -d '\r')
call GET "/v1/model/versions/$version" -H "If-None-Match: $etag"
expect_status 304 "conditional GET of a version"
call POST /v1/model/retrain
check "retrain of unchanged data answers 200" test "$STATUS" = 200

# A restart serves the same version and the same points.
call GET "/v1/smiles?level=Medium&count=10&seed=99"
before=$BODY
stop_server TERM
start_server
call GET /v1/model
check "same version after restart" test "$(jqb .version)" = "$version"
call GET "/v1/smiles?level=Medium&count=10&seed=99"
check "same points after restart" test "$BODY" = "$before"
call GET "/v1/smiles?level=Medium&count=10&seed=99&model_version=$version"
check "pinned version answers the same" test "$BODY" = "$before"
call GET /v1/faces/f001
check "responses survive the restart" jq -e '.n > 0' <<<"$BODY" >/dev/null

finish
