#!/usr/bin/env bash
# Rigs, solves and rig smiles against a real smiled (issue 7, DESIGN §5/§6): uploads
# facecap.rig.json and facecap.glb from $SMILED_RIGS_DIR when present (a small generated
# rig otherwise), solves reachable and unreachable targets, asks for smiles at every level,
# checks determinism, and provokes every documented error status of these routes.
#   SMILED_BIN=build/<dir>/server/smiled bash tests/integration/rigs.sh
source "$(dirname "$0")/lib.sh"

RIGS_DIR=${SMILED_RIGS_DIR:-}
HAVE_FACECAP=0
if [[ -n $RIGS_DIR && -f $RIGS_DIR/facecap.rig.json && -f $RIGS_DIR/facecap.glb ]]; then
  HAVE_FACECAP=1
fi

# A small rig (IPD 6.5) with smile, jaw, stretch and frown shapes.
cat >"$WORK/small.rig.json" <<'EOF'
{"name": "small", "units": "cm",
 "control_points": {"upper_lip": [0, -4.30, 0.5], "lower_lip": [0, -4.32, 0.5],
                    "mouth_corner_left": [2.3, -4.40, 0], "mouth_corner_right": [-2.3, -4.40, 0],
                    "pupil_left": [3.25, 2.6, 0], "pupil_right": [-3.25, 2.6, 0]},
 "blendshapes": [
  {"name": "mouthSmileLeft", "source_name": "mouthSmile_L",
   "deltas": {"mouth_corner_left": [0.6, 0.9, -0.3]}},
  {"name": "mouthSmileRight", "source_name": "mouthSmile_R",
   "deltas": {"mouth_corner_right": [-0.6, 0.9, -0.3]}},
  {"name": "jawOpen", "deltas": {"lower_lip": [0, -1.6, -0.4],
                                 "mouth_corner_left": [-0.1, -0.4, 0],
                                 "mouth_corner_right": [0.1, -0.4, 0]}},
  {"name": "mouthStretchLeft", "deltas": {"mouth_corner_left": [0.5, -0.4, 0]}},
  {"name": "mouthFrownLeft", "deltas": {"mouth_corner_left": [0.1, -0.6, 0]}}]}
EOF

if [[ $HAVE_FACECAP -eq 1 ]]; then
  RIG_FILE=$RIGS_DIR/facecap.rig.json
  log "using the shared facecap rig from $RIGS_DIR"
else
  RIG_FILE=$WORK/small.rig.json
  log "SKIPPED facecap uploads: shared rigs not found at '${RIGS_DIR}'; using a generated rig"
fi

# |a - b| / scale <= tol for each feature of two feature objects (scaled units of the demo
# model: the default sweep ranges 24, 0.18, 0.24).
close_features() {  # close_features JSON_A JSON_B TOL
  jq -e -n --argjson a "$1" --argjson b "$2" --argjson tol "$3" '
    [($a.lip_corner_angle - $b.lip_corner_angle) / 24,
     ($a.lip_corner_extension - $b.lip_corner_extension) / 0.18,
     ($a.dental_show - $b.dental_show) / 0.24] | map(fabs) | max <= $tol' >/dev/null
}

near() {  # near VALUE EXPECTED TOL
  jq -e -n --argjson v "$1" --argjson e "$2" --argjson t "$3" '($v - $e) | fabs <= $t' >/dev/null
}

start_server --demo

# ---- registration -----------------------------------------------------------------------
call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$RIG_FILE"
expect_status 201 "POST /v1/rigs (compact JSON)"
RIG=$(jqb .id)
check "rig id is rig_ + 60 hex (SHA-256, issue 14)" grep -Eq '^rig_[0-9a-f]{60}$' <<<"$RIG"
check "Location header" grep -qi "^location: /v1/rigs/$RIG" <<<"$HEADERS"
check "format json" test "$(jqb .format)" = json
NEUTRAL=$(jqb -c .neutral)
SHAPES=$(jqb '.blendshapes | length')
if [[ $HAVE_FACECAP -eq 1 ]]; then
  check "facecap JSON: 52 shapes" test "$SHAPES" = 52
  check "facecap JSON neutral angle -1.66" near "$(jqb .neutral.lip_corner_angle)" -1.66 0.005
  check "facecap JSON neutral extension 0.3525" \
    near "$(jqb .neutral.lip_corner_extension)" 0.3525 0.00005
  check "facecap JSON neutral dental 0.0027" near "$(jqb .neutral.dental_show)" 0.0027 0.00005
  check "source names kept" test "$(jqb '.source_names.mouthSmileLeft')" = mouthSmile_L
fi

call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$RIG_FILE"
expect_status 200 "POST /v1/rigs again (identical content)"
check "same id on re-post" test "$(jqb .id)" = "$RIG"

call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$WORK/small.rig.json"
check "small rig registered" test "$STATUS" = 201 -o "$STATUS" = 200
SMALL=$(jqb .id)

# Name limits count characters, as the contract's maxLength does, not bytes (probe2): a
# name of 100 two-byte characters is valid, one of 129 is not.
E100=$(printf '\303\251%.0s' $(seq 1 100))
jq --arg n "$E100" '.name = $n' "$WORK/small.rig.json" >"$WORK/e100.rig.json"
call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$WORK/e100.rig.json"
check "100-character (200-byte) rig name accepted ($STATUS)" test "$STATUS" = 201 -o "$STATUS" = 200
jq --arg n "${E100}$(printf '\303\251%.0s' $(seq 1 29))" '.name = $n' "$WORK/small.rig.json" \
  >"$WORK/e129.rig.json"
call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$WORK/e129.rig.json"
expect_problem 422 "129-character rig name"
check "129-character rig name: names the field" test "$(jqb '.errors[0].path')" = name

GLB=""
if [[ $HAVE_FACECAP -eq 1 ]]; then
  # Pupils: the fixed points of facecap.landmarks.json mapped into the glTF world frame.
  PUPILS=$(/usr/bin/python3 - "$RIGS_DIR/facecap.landmarks.json" <<'EOF'
import json, sys
lm = json.load(open(sys.argv[1]))
m = lm["frame"]["rig_to_gltf_scene_matrix_row_major"]
out = []
for eye in ("pupil_left", "pupil_right"):
    p = lm["landmarks"][eye]["point"] + [1.0]
    w = [sum(m[r][c] * p[c] for c in range(4)) for r in range(3)]
    out.append("%s=%s" % (eye, ",".join(repr(v) for v in w)))
print("&".join(out))
EOF
)
  GLB_QUERY="name=facecap&mesh=2&upper_lip=1453&lower_lip=1095&mouth_corner_left=1538&mouth_corner_right=1427&$PUPILS"
  call POST "/v1/rigs?$GLB_QUERY" -H 'Content-Type: model/gltf-binary' \
    --data-binary "@$RIGS_DIR/facecap.glb"
  expect_status 201 "POST /v1/rigs (facecap.glb, meshopt + quantised)"
  GLB=$(jqb .id)
  check "format glb" test "$(jqb .format)" = glb
  check "GLB: 52 shapes" test "$(jqb '.blendshapes | length')" = 52
  check "GLB neutral angle -2.335" near "$(jqb .neutral.lip_corner_angle)" -2.335 0.0005
  check "GLB neutral extension 0.35260" \
    near "$(jqb .neutral.lip_corner_extension)" 0.35260 0.000005
  check "GLB neutral dental 0.002679" near "$(jqb .neutral.dental_show)" 0.002679 0.0000005
  call POST "/v1/rigs?$GLB_QUERY" -H 'Content-Type: model/gltf-binary' \
    --data-binary "@$RIGS_DIR/facecap.glb"
  expect_status 200 "POST the same GLB again"
  check "same GLB id" test "$(jqb .id)" = "$GLB"

  head -c 100000 "$RIGS_DIR/facecap.glb" >"$WORK/truncated.glb"
  call POST "/v1/rigs?$GLB_QUERY" -H 'Content-Type: model/gltf-binary' \
    --data-binary "@$WORK/truncated.glb"
  expect_problem 422 "truncated GLB"
  call POST "/v1/rigs?$GLB_QUERY&mesh=9" -H 'Content-Type: model/gltf-binary' \
    --data-binary "@$RIGS_DIR/facecap.glb"
  expect_problem 422 "GLB mesh given twice"
  call POST "/v1/rigs?${GLB_QUERY/mesh=2/mesh=9}" -H 'Content-Type: model/gltf-binary' \
    --data-binary "@$RIGS_DIR/facecap.glb"
  expect_problem 422 "GLB mesh out of range"
  call POST "/v1/rigs?${GLB_QUERY/upper_lip=1453/upper_lip=99999}" \
    -H 'Content-Type: model/gltf-binary' --data-binary "@$RIGS_DIR/facecap.glb"
  expect_problem 422 "GLB landmark vertex out of range"
fi

call GET /v1/rigs
expect_status 200 "GET /v1/rigs"
check "listed" test "$(jqb --arg id "$RIG" '[.rigs[] | select(.id == $id)] | length')" = 1
check "blendshape_count" \
  test "$(jqb --arg id "$RIG" '.rigs[] | select(.id == $id) | .blendshape_count')" = "$SHAPES"
check "sorted by id" test "$(jqb '[.rigs[].id] == ([.rigs[].id] | sort)')" = true

call GET "/v1/rigs/$RIG"
expect_status 200 "GET /v1/rigs/{id}"
check "neutral served" test "$(jqb -c .neutral)" = "$NEUTRAL"

# ---- solve --------------------------------------------------------------------------------
# Targets: the neutral (reachable by definition), a smile; then what a first solve achieved
# (reachable by definition) must be met to 1e-6 in scaled units.
TARGETS=$(jq -c -n --argjson n "$NEUTRAL" '[$n,
  {lip_corner_angle: 8.0, lip_corner_extension: 0.46, dental_show: 0.08},
  {lip_corner_angle: 11.38, lip_corner_extension: 0.4667, dental_show: 0.2004}]')
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
  -d "{\"targets\": $TARGETS}"
expect_status 200 "POST /v1/rigs/{id}/solve"
check "one solution per target" test "$(jqb '.solutions | length')" = 3
check "weights over every blendshape" test "$(jqb '.solutions[0].weights | length')" = "$SHAPES"
check "neutral reachable" test "$(jqb '.solutions[0].reachable')" = true
check "neutral achieved" close_features "$(jqb -c '.solutions[0].achieved')" "$NEUTRAL" 1e-6
for i in 1 2; do
  if [[ $(jqb ".solutions[$i].reachable") == true ]]; then
    check "target $i achieved" close_features "$(jqb -c ".solutions[$i].achieved")" \
      "$(jq -c ".[$i]" <<<"$TARGETS")" 1e-6
  fi
done
if [[ $HAVE_FACECAP -eq 1 ]]; then
  check "facecap: smile target reachable" test "$(jqb '.solutions[1].reachable')" = true
  check "facecap: smile + jaw target reachable" test "$(jqb '.solutions[2].reachable')" = true
fi
ACHIEVED=$(jqb -c '[.solutions[].achieved]')
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
  -d "{\"targets\": $ACHIEVED, \"options\": {\"regularization\": 0.1, \"max_iterations\": 200}}"
expect_status 200 "solve the achieved points"
for i in 0 1 2; do
  check "achieved point $i reachable" test "$(jqb ".solutions[$i].reachable")" = true
  check "achieved point $i met" close_features "$(jqb -c ".solutions[$i].achieved")" \
    "$(jq -c ".[$i]" <<<"$ACHIEVED")" 1e-6
done

call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d '{"targets":
  [{"lip_corner_angle": 85, "lip_corner_extension": 2.0, "dental_show": 1.5}]}'
expect_status 200 "unreachable target"
check "unreachable: reachable false" test "$(jqb '.solutions[0].reachable')" = false
check "unreachable: residual > 0" test "$(jqb '.solutions[0].residual > 0')" = true

call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d "{\"targets\": $TARGETS,
  \"options\": {\"blendshapes\": [\"mouthSmileLeft\", \"mouthSmileRight\", \"jawOpen\"],
                \"symmetric\": [[\"mouthSmileLeft\", \"mouthSmileRight\"]]}}"
expect_status 200 "solve with subset + symmetric pair"
check "tied pair equal" \
  test "$(jqb '[.solutions[].weights | .mouthSmileLeft == .mouthSmileRight] | all')" = true

call POST /v1/solve -H 'Content-Type: application/json' \
  -d "{\"rig\": $(jq -c . "$WORK/small.rig.json"), \"targets\": $TARGETS}"
expect_status 200 "POST /v1/solve (inline rig)"
INLINE=$BODY
call POST "/v1/rigs/$SMALL/solve" -H 'Content-Type: application/json' -d "{\"targets\": $TARGETS}"
check "inline answers as the registered rig" test "$BODY" = "$INLINE"

# ---- rig smiles -----------------------------------------------------------------------------
call GET /v1/model
expect_status 200 "GET /v1/model"
LEVELS=$(jqb -r '.bins[].label')
check "a model with levels" test -n "$LEVELS"
for level in $LEVELS; do
  call GET "/v1/rigs/$RIG/smiles?level=$level&count=5&seed=42"
  expect_status 200 "rig smiles at $level"
  check "$level: 5 smiles" test "$(jqb '.smiles | length')" = 5
  check "$level: echoes" test "$(jqb '[.rig, .level, .seed] | @csv')" = "\"$RIG\",\"$level\",42"
  check "$level: weights over every blendshape" \
    test "$(jqb "[.smiles[].weights | length == $SHAPES] | all")" = true
  FIRST=$BODY
  call GET "/v1/rigs/$RIG/smiles?level=$level&count=5&seed=42"
  check "$level: same seed, identical body" test "$BODY" = "$FIRST"
done
call GET "/v1/rigs/$RIG/smiles?level=High&count=5&seed=42"
HIGH42=$BODY
call GET "/v1/rigs/$RIG/smiles?level=High&count=5&seed=43"
check "another seed differs" test "$BODY" != "$HIGH42"
call GET "/v1/rigs/$RIG/smiles?level=High&count=3&seed=1&blendshapes=mouthSmileLeft,mouthSmileRight,jawOpen&symmetric=mouthSmileLeft~mouthSmileRight&regularization=0.01&max_iterations=100"
expect_status 200 "rig smiles with solve options"
check "query symmetric pair tied" \
  test "$(jqb '[.smiles[].weights | .mouthSmileLeft == .mouthSmileRight] | all')" = true
call GET "/v1/rigs/$RIG/smiles?level=High&count=2"
expect_status 200 "rig smiles without seed"
check "server-chosen seed returned" test "$(jqb '.seed | type')" = number
if [[ -n $GLB ]]; then
  call GET "/v1/rigs/$GLB/smiles?level=High&count=10&seed=5"
  expect_status 200 "GLB rig smiles"
fi

# ---- issue 20: default smiles look like smiles -------------------------------------------
# Without options: both corners fitted (achieved_right equals achieved within 1 degree and
# 0.01 IPD), the shapes used listed, no antagonist / brow / eye shape above 0.05 at High.
ANTAGONIST='^(mouth(Frown|Pucker|Funnel|Press|Roll|Shrug)|brow|eye|noseSneer|cheekPuff)'
symmetric_smiles() {  # symmetric_smiles RIG_ID LABEL
  local rig=$1 label=$2 level
  for level in $LEVELS; do
    call GET "/v1/rigs/$rig/smiles?level=$level&count=8&seed=20"
    expect_status 200 "$label default smiles at $level"
    check "$label $level: every smile lists its shapes and shape set" \
      test "$(jqb '[.smiles[] | (.shapes | type == "array" and length > 0) and
                    (.shape_set | type == "string")] | all')" = true
    check "$label $level: reachable" test "$(jqb '[.smiles[].reachable] | all')" = true
    check "$label $level: corners agree within 1 deg / 0.01 IPD" \
      test "$(jqb '[.smiles[] | ((.achieved.lip_corner_angle - .achieved_right.lip_corner_angle)
                    | fabs) <= 1 and ((.achieved.lip_corner_extension -
                    .achieved_right.lip_corner_extension) | fabs) <= 0.01] | all')" = true
    log "$label $level: max |angle_L - angle_R| $(jqb '[.smiles[] | (.achieved.lip_corner_angle -
      .achieved_right.lip_corner_angle) | fabs] | max'), shape sets $(jqb -c '[.smiles[].shape_set]')"
    if [[ $level == High ]]; then
      check "$label High: no antagonist or upper-face shape above 0.05" \
        test "$(jqb --arg re "$ANTAGONIST" '[.smiles[].weights | to_entries[] |
                 select(.key | test($re)) | .value] | max // 0 | . <= 0.05')" = true
    fi
  done
}
if [[ $HAVE_FACECAP -eq 1 ]]; then
  symmetric_smiles "$RIG" "facecap"
  [[ -n $GLB ]] && symmetric_smiles "$GLB" "facecap GLB"
  call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d "{\"targets\": $TARGETS}"
  check "default solve: smile shapes first" \
    test "$(jqb -r '.solutions[1].shape_set')" = smile
  check "default solve: the smile set has no antagonist" \
    test "$(jqb --arg re "$ANTAGONIST" '[.solutions[1].shapes[] | select(test($re))] | length')" = 0
  call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
    -d "{\"targets\": $TARGETS, \"options\": {}}"
  expect_status 200 "explicit empty options: the all-shapes solve"
  check "options {}: every shape, no shape set" \
    test "$(jqb "[.solutions[] | (.shapes | length) == $SHAPES and (has(\"shape_set\") | not)] | all")" = true
fi

# ---- per-side targets (left / right overrides of a target) ----------------------------------
# The right corner asked 4 degrees above the left: met to 1e-6 scaled, the left as asked.
if [[ $HAVE_FACECAP -eq 1 ]]; then
  SIDE_T='{"lip_corner_angle": 8.0, "lip_corner_extension": 0.46, "dental_show": 0.08}'
  call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
    -d "{\"targets\": [$(jq -c '. + {right: {lip_corner_angle: 12.0}}' <<<"$SIDE_T")]}"
  expect_status 200 "facecap: right corner 4 degrees above the left"
  check "side override: reachable" test "$(jqb '.solutions[0].reachable')" = true
  check "side override: left as asked" close_features "$(jqb -c '.solutions[0].achieved')" \
    "$SIDE_T" 1e-6
  check "side override: right angle = left + 4 (1e-6 scaled)" \
    near "$(jqb '.solutions[0].achieved_right.lip_corner_angle')" 12.0 "$(jq -n '24 * 1e-6')"
  check "side override: right extension as the target" \
    near "$(jqb '.solutions[0].achieved_right.lip_corner_extension')" 0.46 "$(jq -n '0.18 * 1e-6')"
  log "side override: achieved $(jqb -c '.solutions[0].achieved'), right $(jqb -c '.solutions[0].achieved_right')"
fi
# Overrides equal to the target's own values change nothing: byte-identical answers.
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d "{\"targets\": $TARGETS}"
PLAIN=$BODY
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
  -d "{\"targets\": $(jq -c 'map(. + {left: {lip_corner_angle: .lip_corner_angle},
                                       right: {lip_corner_extension: .lip_corner_extension}})' \
                         <<<"$TARGETS")}"
expect_status 200 "overrides equal to the target"
check "overrides equal to the target: byte-identical answer" test "$BODY" = "$PLAIN"
side_problem() {  # side_problem URL BODY PATH LABEL
  call POST "$1" -H 'Content-Type: application/json' -d "$2"
  expect_problem 422 "$4"
  check "$4 names $3" test "$(jqb -r '.errors[0].path')" = "$3"
}
ONE='{"lip_corner_angle": 8.0, "lip_corner_extension": 0.46, "dental_show": 0.08'
side_problem "/v1/rigs/$RIG/solve" "{\"targets\": [$ONE, \"right\": {\"dental_show\": 0.1}}]}" \
  'targets[0].right.dental_show' "dental_show on one side"
side_problem "/v1/rigs/$RIG/solve" "{\"targets\": [$ONE}, $ONE, \"left\": {\"colour\": 1}}]}" \
  'targets[1].left.colour' "unknown member of a side"
side_problem "/v1/rigs/$RIG/solve" "{\"targets\": [$ONE, \"left\": {\"lip_corner_angle\": 181}}]}" \
  'targets[0].left.lip_corner_angle' "side angle out of range"
side_problem "/v1/rigs/$RIG/solve" "{\"targets\": [$ONE, \"right\": {\"lip_corner_extension\": -1}}]}" \
  'targets[0].right.lip_corner_extension' "negative side extension"
side_problem "/v1/rigs/$RIG/solve" "{\"targets\": [$ONE, \"right\": 3}]}" \
  'targets[0].right' "side that is not an object"
side_problem "/v1/rigs/$RIG/solve" \
  "{\"targets\": [$ONE, \"right\": {\"lip_corner_angle\": 12}}], \"options\": {}}" \
  'targets[0].right' "right override with explicit (left-corner) options"
check "explicit options: says they fit the left corner only" \
  grep -q 'left corner only' <<<"$(jqb -r '.errors[0].message')"
LEFT_ONLY=$(jq -c 'del(.control_points.mouth_corner_right) | .name = "left-only" |
  .blendshapes |= map(del(.deltas.mouth_corner_right)) |
  .blendshapes |= map(select(.deltas | length > 0))' "$WORK/small.rig.json")
side_problem /v1/solve \
  "{\"rig\": $LEFT_ONLY, \"targets\": [$ONE}, $ONE, \"right\": {\"lip_corner_angle\": 12}}]}" \
  'targets[1].right' "right override on a rig without mouth_corner_right"
check "no right corner: a plain reason" grep -q 'no mouth_corner_right' <<<"$(jqb -r '.errors[0].message')"
call POST /v1/solve -H 'Content-Type: application/json' \
  -d "{\"rig\": $LEFT_ONLY, \"targets\": [$ONE, \"left\": {\"lip_corner_angle\": 3}}]}"
expect_status 200 "left override on a rig without mouth_corner_right"

# ---- errors ---------------------------------------------------------------------------------
call GET /v1/rigs/rig_0000000000000000
expect_problem 404 "GET unknown rig"
call DELETE /v1/rigs/rig_0000000000000000
expect_problem 404 "DELETE unknown rig"
call POST /v1/rigs/rig_0000000000000000/solve -H 'Content-Type: application/json' \
  -d "{\"targets\": $TARGETS}"
expect_problem 404 "solve unknown rig"
call GET "/v1/rigs/rig_0000000000000000/smiles?level=High"
expect_problem 404 "smiles unknown rig"
call GET "/v1/rigs/$RIG/smiles?level=High&model_version=9999"
expect_problem 404 "smiles unknown model version"

call POST /v1/rigs -H 'Content-Type: text/plain' -d 'hello'
expect_problem 415 "rig upload with a wrong media type"
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: text/plain' -d '{}'
expect_problem 415 "solve with a wrong media type"
call POST /v1/rigs -H 'Content-Type: application/json' -d '{"control_points": '
expect_problem 400 "malformed JSON rig"
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d '{"targets": ['
expect_problem 400 "malformed JSON solve"

call POST /v1/rigs -H 'Content-Type: application/json' \
  -d "$(jq -c 'del(.control_points.pupil_left) | .name = "broken"' "$WORK/small.rig.json")"
expect_problem 422 "rig without pupil_left"
check "names the missing point" grep -q pupil_left <<<"$(jqb '.errors[0].path')"
call POST /v1/rigs -H 'Content-Type: application/json' \
  -d "$(jq -c '.colour = "red"' "$WORK/small.rig.json")"
expect_problem 422 "rig with an unknown field"
check "names the unknown field" test "$(jqb '.errors[0].path')" = colour
call POST "/v1/rigs?upper_lip=3" -H 'Content-Type: application/json' --data-binary "@$RIG_FILE"
expect_problem 422 "landmarks with a JSON rig"
head -c 4096 /dev/urandom >"$WORK/random.bin"
call POST "/v1/rigs?upper_lip=1&lower_lip=2&mouth_corner_left=3&pupil_left=1,0,0&pupil_right=-1,0,0" \
  -H 'Content-Type: model/gltf-binary' --data-binary "@$WORK/random.bin"
expect_problem 422 "GLB of random bytes"
call POST "/v1/rigs?upper_lip=1" -H 'Content-Type: model/gltf-binary' \
  --data-binary "@$WORK/random.bin"
expect_problem 422 "GLB without its landmarks"
call POST "/v1/rigs?upper_lip=one&lower_lip=2&mouth_corner_left=3&pupil_left=1,0,0&pupil_right=-1,0,0" \
  -H 'Content-Type: model/gltf-binary' --data-binary "@$WORK/random.bin"
expect_problem 422 "GLB with a malformed landmark"
check "names the landmark" test "$(jqb '.errors[0].path')" = query.upper_lip

call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d "{\"targets\": $TARGETS,
  \"options\": {\"blendshapes\": [\"jawOpen\", \"mouthSmileLeft\", \"eyeBlinkNowhere\"]}}"
expect_problem 422 "unknown blendshape in options"
check "names options.blendshapes[2]" test "$(jqb '.errors[0].path')" = 'options.blendshapes[2]'
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' -d "{\"targets\": $TARGETS,
  \"options\": {\"symmetric\": [[\"mouthSmileLeft\", \"nope\"]]}}"
expect_problem 422 "unknown name in symmetric"
check "names options.symmetric[0][1]" test "$(jqb '.errors[0].path')" = 'options.symmetric[0][1]'
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
  -d "{\"targets\": $TARGETS, \"options\": {\"max_iterations\": 0}}"
expect_problem 422 "max_iterations 0"
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
  -d '{"targets": [{"lip_corner_angle": 1, "lip_corner_extension": 0.4}]}'
expect_problem 422 "target without dental_show"
check "names targets[0].dental_show" test "$(jqb '.errors[0].path')" = 'targets[0].dental_show'
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
  -d "$(jq -c -n --argjson n "$NEUTRAL" '{targets: [range(1001) | $n]}')"
expect_problem 422 "1001 targets"
call POST /v1/solve -H 'Content-Type: application/json' -d "{\"targets\": $TARGETS}"
expect_problem 422 "inline solve without a rig"
call POST "/v1/rigs/$RIG/solve?verbose=1" -H 'Content-Type: application/json' \
  -d "{\"targets\": $TARGETS}"
expect_problem 422 "solve with an unknown query parameter"
call GET "/v1/rigs?page=2"
expect_problem 422 "list with an unknown query parameter"
call GET "/v1/rigs/$RIG/smiles?level=High&count=0"
expect_problem 422 "smiles count 0"
call GET "/v1/rigs/$RIG/smiles?level=High&count=1001"
expect_problem 422 "smiles count 1001"
call GET "/v1/rigs/$RIG/smiles?level=Ecstatic"
expect_problem 422 "smiles unknown level"
call GET "/v1/rigs/$RIG/smiles"
expect_problem 422 "smiles without level"
call GET "/v1/rigs/$RIG/smiles?level=High&seed=18446744073709551616"
expect_problem 422 "smiles seed above 2^64-1"
call GET "/v1/rigs/$RIG/smiles?level=High&blendshapes=jawOpen,nope"
expect_problem 422 "smiles unknown blendshape"
call GET "/v1/rigs/$RIG/smiles?level=High&regularization=-1"
expect_problem 422 "smiles negative regularization"

# 413: bodies over the route's cap (decided from Content-Length); 411: chunked bodies.
head -c $((1024 * 1024 + 10)) /dev/zero | tr '\0' ' ' >"$WORK/big.json"
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' --data-binary "@$WORK/big.json"
expect_problem 413 "solve body over 1 MiB"
head -c $((8 * 1024 * 1024 + 10)) /dev/zero | tr '\0' ' ' >"$WORK/huge.json"
call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$WORK/huge.json"
expect_problem 413 "rig upload over 8 MiB"
call POST "/v1/rigs/$RIG/solve" -H 'Content-Type: application/json' \
  -H 'Transfer-Encoding: chunked' -d "{\"targets\": $TARGETS}"
expect_problem 411 "chunked solve body"
call GET "/v1/rigs/$RIG" -H 'Content-Type: application/json' -d '{"x": 1}'
expect_problem 413 "a body on GET /v1/rigs/{id}"

# Delete (a rig of its own: other content, so another id).
call POST /v1/rigs -H 'Content-Type: application/json' \
  -d "$(jq -c '.name = "doomed"' "$WORK/small.rig.json")"
expect_status 201 "register a rig to delete"
DOOMED=$(jqb .id)
call DELETE "/v1/rigs/$DOOMED"
expect_status 204 "DELETE /v1/rigs/{id}"
call GET "/v1/rigs/$DOOMED"
expect_problem 404 "deleted rig is gone"
call GET "/v1/rigs/$DOOMED/smiles?level=High"
expect_problem 404 "deleted rig has no smiles"
call POST "/v1/rigs/$DOOMED/solve" -H 'Content-Type: application/json' -d "{\"targets\": $TARGETS}"
expect_problem 404 "deleted rig cannot be solved"

# Issue 14: an upload racing DELETEs of the same content creates or finds the rig (never 404).
(for _ in $(seq 1 150); do
  curl -s -o /dev/null -X DELETE "$BASE/v1/rigs/$DOOMED" || true
done) &
RACER=$!
RACE_BAD=0
for _ in $(seq 1 150); do
  code=$(curl -s -o /dev/null -w '%{http_code}' -X POST -H 'Content-Type: application/json' \
    --data-binary "@$WORK/small.rig.json" "$BASE/v1/rigs" || echo 000)
  [[ $code == 200 || $code == 201 ]] || RACE_BAD=$((RACE_BAD + 1))
done
wait "$RACER"
check "uploads racing deletes: every answer 200/201 (issue 14)" test "$RACE_BAD" = 0

# Issue 14: unknown and repeated query parameters are 422 on every /v1/ route.
call GET "/v1/render.svg?lip_corner_angle=10&lip_corner_extension=0.4&dental_show=0.1&width=15"
expect_problem 422 "render.svg with an unknown parameter"
check "render.svg names query.width" test "$(jqb '.errors[0].path')" = query.width
FACE_SVG=$(curl -s "$BASE/v1/survey/next?participant_id=rigs-it" | jq -r '.face.svg // empty')
check "survey/next names a face SVG" test -n "$FACE_SVG"
call GET "$FACE_SVG?width=15"
expect_problem 422 "faces/{id}.svg with an unknown parameter"
call GET "$FACE_SVG?size=64"
expect_status 200 "faces/{id}.svg with a known parameter"
call GET "/v1/openapi.json?width=15"
expect_problem 422 "openapi.json with an unknown parameter"
call GET "/v1/rigs/$RIG/smiles?level=High&seed=1&model_version=1&model_version=1"
expect_problem 422 "a parameter repeated with an equal value"
check "repeat names query.model_version" test "$(jqb '.errors[0].path')" = query.model_version
call GET "/v1/render.svg?lip_corner_angle=10&lip_corner_extension=0.4&dental_show=0.1&size=64&size=64"
expect_problem 422 "render.svg with a repeated equal parameter"

# Issue 14: both forms of a model version follow the contract's maximum (2147483647).
call GET "/v1/rigs/$RIG/smiles?level=High&seed=1&model_version=2147483648"
expect_problem 422 "?model_version= above 2^31-1"
call GET "/v1/rigs/$RIG/smiles?level=High&seed=1&model_version=9223372036854775807"
expect_problem 422 "?model_version=2^63-1"
call GET "/v1/rigs/$RIG/smiles?level=High&seed=1&model_version=2147483647"
expect_problem 404 "?model_version= at the maximum, unknown"
call GET /v1/model/versions/2147483648
expect_problem 422 "/v1/model/versions/{v} above 2^31-1"
call GET /v1/model/versions/2147483647
expect_problem 404 "/v1/model/versions/{v} at the maximum, unknown"

# Restart: the rigs survive (reloaded from SQLite) and answer identically.
call GET "/v1/rigs/$RIG/smiles?level=High&count=5&seed=42"
BEFORE=$BODY
stop_server
start_server --demo
call GET "/v1/rigs/$RIG"
expect_status 200 "rig survives a restart"
call GET "/v1/rigs/$RIG/smiles?level=High&count=5&seed=42"
check "identical rig smiles after a restart" test "$BODY" = "$BEFORE"
stop_server

# 401 / 403 with tokens configured.
ADMIN=adm-0123456789abcdef0123456789abcdef
CLIENT=cli-0123456789abcdef0123456789abcdef
PORT=""
start_server --demo --token "admin:$ADMIN" --token "client:$CLIENT"
call GET /v1/rigs
expect_problem 401 "no token"
call POST /v1/rigs -H "Authorization: Bearer $CLIENT" -H 'Content-Type: application/json' \
  --data-binary "@$WORK/small.rig.json"
expect_problem 403 "client token cannot register rigs"
call DELETE "/v1/rigs/$RIG" -H "Authorization: Bearer $CLIENT"
expect_problem 403 "client token cannot delete rigs"
call GET "/v1/rigs/$RIG/smiles?level=High&seed=1" -H "Authorization: Bearer $CLIENT"
expect_status 200 "client token reads rig smiles"
stop_server

# 503: rig smiles without a published model (a fresh, empty database).
PORT=""
DB=$WORK/empty.db start_server
call POST /v1/rigs -H 'Content-Type: application/json' --data-binary "@$WORK/small.rig.json"
expect_status 201 "register on an empty server"
EMPTY_RIG=$(jqb .id)
call GET "/v1/rigs/$EMPTY_RIG/smiles?level=High"
expect_problem 503 "rig smiles before any model"
check "no-model problem type" test "$(jqb .type)" = urn:smiled:problem:no-model
call POST "/v1/rigs/$EMPTY_RIG/solve" -H 'Content-Type: application/json' \
  -d "{\"targets\": $TARGETS}"
expect_status 200 "solve needs no model (default feature scale)"

finish
