#!/usr/bin/env bash
# The perception model and calibrated generation over HTTP (DESIGN §11, issue 13): GET
# /v1/model's "perception" section, GET /v1/smiles with min_confidence and region
# (confidence and quality per point, estimated precision and variety per answer; c = 0 with
# region = pvl gives the report's points), the empty-region 422, GET and POST /v1/predict,
# the trade-off curve's estimated precision and m_auto_by, and 422s naming the field.
source "$(dirname "$0")/lib.sh"

start_server --demo
call GET /readyz
expect_status 200 "readyz with the demo survey"

# ---- the model reports its perception model ----------------------------------------------
call GET /v1/model
expect_status 200 "model"
check "perception is available" test "$(jqb .perception.available)" = true
check "kernel" test "$(jqb .perception.kernel)" = matern52_ard
check "three length scales" test "$(jqb '.perception.hyperparameters.length_scales | length')" = 3
check "log marginal likelihood is a number" test "$(jqb '.perception.log_marginal_likelihood | type')" = number
check "LOO coverage in [0,1]" jq -e '.perception.loo.coverage90 >= 0 and .perception.loo.coverage90 <= 1' <<<"$BODY" >/dev/null
check "default c is 0.9" test "$(jqb .perception.min_confidence)" = 0.9
check "k-1 boundaries" jq -e '(.perception.boundaries | length) == (.bins | length) - 1' <<<"$BODY" >/dev/null
check "High has its default estimates" jq -e '.perception.levels.High.pvl.estimated_precision.value > 0.5' <<<"$BODY" >/dev/null
check "every face has its se" jq -e '[.training_set[] | .se >= 0] | all' <<<"$BODY" >/dev/null

# ---- generation ---------------------------------------------------------------------------
call GET "/v1/smiles?level=High&count=5&seed=7"
expect_status 200 "default smiles"
check "default c" test "$(jqb .min_confidence)" = 0.9
check "default region" test "$(jqb .region)" = pvl
check "five points" test "$(jqb '.points | length')" = 5
check "every point is confident" jq -e '[.points[] | .confidence >= 0.9] | all' <<<"$BODY" >/dev/null
check "every point has a quality" jq -e '[.points[] | (.quality.mean | type) == "number" and .quality.sd >= 0] | all' <<<"$BODY" >/dev/null
check "estimated precision" jq -e '.estimated_precision.value >= 0.9 and .estimated_precision.se >= 0' <<<"$BODY" >/dev/null
check "variety" jq -e '.variety > 0' <<<"$BODY" >/dev/null
first=$(jq -c '[.points[] | .lip_corner_angle]' <<<"$BODY")
call GET "/v1/smiles?level=High&count=5&seed=7"
check "deterministic per seed" test "$(jq -c '[.points[] | .lip_corner_angle]' <<<"$BODY")" = "$first"

call GET "/v1/smiles?level=Medium&count=4&seed=3&min_confidence=0&region=pvl"
expect_status 200 "the report's setting"
check "c = 0" test "$(jqb .min_confidence)" = 0
check "report points carry confidence too" jq -e '[.points[] | .confidence >= 0 and .confidence <= 1] | all' <<<"$BODY" >/dev/null

call GET "/v1/smiles?level=Low&count=3&seed=2&region=perception&min_confidence=0.8"
expect_status 200 "region=perception"
check "region echoed" test "$(jqb .region)" = perception
check "perception points are confident" jq -e '[.points[] | .confidence >= 0.8] | all' <<<"$BODY" >/dev/null

# An empty calibrated region (a 422 naming min_confidence, the level, c and the best
# confidence) needs noisy data: the demo survey is confident enough everywhere; see
# tests/server/model_perception_test.cpp. An empty PVL region keeps its query.level 422.
call GET "/v1/smiles?level=High&count=3&seed=1&m=1&n=40"
expect_problem 422 "an empty PVL region at the default c"
check "empty PVL region names the level" test "$(jqb '.errors[0].path')" = query.level
check "empty PVL region names its level" test "$(jqb .level)" = High

for bad in "min_confidence=1" "min_confidence=-0.1" "min_confidence=abc" "region=box" "m_auto_by=guess"; do
  call GET "/v1/smiles?level=High&count=1&$bad"
  expect_problem 422 "smiles $bad"
  check "smiles $bad names the field" test "$(jqb '.errors[0].path')" = "query.${bad%%=*}"
done

# ---- predict ------------------------------------------------------------------------------
call GET "/v1/predict?lip_corner_angle=16&lip_corner_extension=0.52&dental_show=0.08"
expect_status 200 "predict one point"
check "quality mean" jq -e '.quality.mean > 4' <<<"$BODY" >/dev/null
check "a confidence per level" jq -e '(.confidence | length) == 4' <<<"$BODY" >/dev/null
check "confidences sum to 1" jq -e '([.confidence[]] | add) > 0.999 and ([.confidence[]] | add) < 1.001' <<<"$BODY" >/dev/null
check "the likeliest level" test "$(jqb .level)" = High

call GET "/v1/predict?lip_corner_angle=16&lip_corner_extension=0.52"
expect_problem 422 "predict without dental_show"
check "names dental_show" test "$(jqb '.errors[0].path')" = query.dental_show
call GET "/v1/predict?lip_corner_angle=91&lip_corner_extension=0.52&dental_show=0"
expect_problem 422 "predict out of bounds"
check "names the angle" test "$(jqb '.errors[0].path')" = query.lip_corner_angle
call GET "/v1/predict?lip_corner_angle=1&lip_corner_extension=0.5&dental_show=0&x=1"
expect_problem 422 "predict with an unknown parameter"

call POST /v1/predict -H 'Content-Type: application/json' \
  --data '{"points":[{"lip_corner_angle":-8,"lip_corner_extension":0.34,"dental_show":0},{"lip_corner_angle":16,"lip_corner_extension":0.52,"dental_show":0.08}]}'
expect_status 200 "predict a batch"
check "two predictions" test "$(jqb '.predictions | length')" = 2
check "low then high" jq -e '.predictions[0].quality.mean < .predictions[1].quality.mean' <<<"$BODY" >/dev/null
call POST /v1/predict -H 'Content-Type: application/json' \
  --data '{"points":[{"lip_corner_angle":-8,"lip_corner_extension":3,"dental_show":0}]}'
expect_problem 422 "predict batch out of bounds"
check "names the point's field" test "$(jqb '.errors[0].path')" = "points[0].lip_corner_extension"
call POST /v1/predict -H 'Content-Type: application/json' --data '{"points":[]}'
expect_problem 422 "predict an empty batch"
call POST /v1/predict -H 'Content-Type: application/json' \
  --data "{\"points\":[$(printf '{"lip_corner_angle":0,"lip_corner_extension":0.4,"dental_show":0},%.0s' $(seq 1 1000))$(printf '{"lip_corner_angle":0,"lip_corner_extension":0.4,"dental_show":0}')]}"
expect_problem 422 "predict 1001 points"

# ---- the trade-off curve's estimated precision --------------------------------------------
call GET "/v1/model/tradeoff?level=High&m_min=4&m_max=8"
expect_status 200 "tradeoff"
check "an estimate per m" jq -e '[.points[] | .estimated.estimated_precision.value >= 0] | all' <<<"$BODY" >/dev/null
# seconds is the whole computation: hold-one-out plus the estimates (regression: it was the
# hold-one-out part only, under 1 s of a 40 s curve at 2,000 faces).
check "seconds = holdout_seconds + estimated_seconds, both timed" \
  jq -e '.estimated_seconds > 0 and .holdout_seconds > 0 and
         ((.seconds - .holdout_seconds - .estimated_seconds) | fabs) < 1e-9' <<<"$BODY" >/dev/null
call GET "/v1/smiles?level=High&count=2&seed=1&m=auto&m_auto_by=estimated&min_confidence=0"
expect_status 200 "m = auto by estimated precision"
check "params say which" test "$(jqb .params.m_auto_by)" = estimated
check "m rule auto" test "$(jqb .params.m_rule)" = auto

# ---- smiled simulate --fidelity -------------------------------------------------------------
out=$("$SMILED_BIN" simulate --fidelity --samples 200)
check "fidelity prints 12 rows (4 levels x 3 settings)" test "$(grep -cE '^(None|Low|Medium|High) ' <<<"$out")" = 12
check "fidelity says SIMULATED" grep -q SIMULATED <<<"$out"
"$SMILED_BIN" simulate --fidelity --min-confidence 1 >/dev/null 2>&1 && rc=0 || rc=$?
check "fidelity refuses c = 1" test "$rc" = 2

finish
