#!/usr/bin/env bash
# GET /v1/model/calibration (issue 13 item 4, the dashboard's LOO calibration plot): 503
# no-model with Retry-After before the first model (as GET /v1/model), and GET
# /v1/model/versions says why without a 503; with the demo model one row per used face
# (observed mean and se, LOO mean, sd and 90 % interval), RMSE and coverage that agree with
# GET /v1/model's perception.loo; model_version= pins a version (404 for an unknown one);
# unknown parameters are a 422.
source "$(dirname "$0")/lib.sh"

# ---- no model yet ------------------------------------------------------------------------
start_server
call GET /v1/model/calibration
expect_problem 503 "calibration before the first model"
check "no-model problem type" test "$(jqb .type)" = urn:smiled:problem:no-model
check "Retry-After on the 503" grep -qi '^retry-after: 5' <<<"$HEADERS"
call GET /v1/model/versions
expect_status 200 "versions before the first model"
check "no versions yet" test "$(jqb '.versions | length')" = 0
check "versions carry the trainer's status" jq -e '.training.state | type == "string"' <<<"$BODY"
stop_server

# ---- the demo model ----------------------------------------------------------------------
DB="$WORK/demo.db" start_server --demo
for _ in $(seq 1 600); do
  call GET /readyz
  [[ $STATUS == 200 ]] && break
  sleep 0.2
done
expect_status 200 "readyz with the demo survey"
call GET /v1/model
MODEL=$BODY
VERSION=$(jq -r .version <<<"$MODEL")
USED=$(jq -r '.data.used' <<<"$MODEL")

call GET /v1/model/calibration
expect_status 200 "calibration of the demo model"
check "model_version echoed" test "$(jqb .model_version)" = "$VERSION"
check "one row per used face" test "$(jqb '.faces | length')" = "$USED"
check "every row has finite LOO mean and positive sd" \
  jq -e '[.faces[] | (.loo.mean | type == "number") and .loo.sd > 0] | all' <<<"$BODY"
check "interval is mean ± 1.645 sd" \
  jq -e '[.faces[] | ((.loo.upper90 - .loo.mean) - 1.6448536 * .loo.sd | fabs) < 1e-6] | all' <<<"$BODY"
check "observed means on the rating scale" \
  jq -e '[.faces[] | .observed.mean >= 1 and .observed.mean <= 7 and .observed.se > 0] | all' <<<"$BODY"
check "LOO predictions track the observations (rmse < 1)" jq -e '.rmse > 0 and .rmse < 1' <<<"$BODY"
check "rmse agrees with the model document" \
  jq -e --argjson m "$MODEL" '(.rmse - $m.perception.loo.rmse | fabs) < 1e-9' <<<"$BODY"
check "coverage90 agrees with the model document" \
  jq -e --argjson m "$MODEL" '(.coverage90 - $m.perception.loo.coverage90 | fabs) < 1e-9' <<<"$BODY"
check "coverage90 is the share of rows inside90" \
  jq -e '(([.faces[] | select(.inside90)] | length) / (.faces | length) - .coverage90 | fabs) < 1e-9' <<<"$BODY"
check "rows name their bins" jq -e '[.faces[] | .bin | type == "string"] | all' <<<"$BODY"

call GET "/v1/model/calibration?model_version=$VERSION"
expect_status 200 "calibration of a pinned version"
check "pinned version echoed" test "$(jqb .model_version)" = "$VERSION"
call GET "/v1/model/calibration?model_version=999"
expect_problem 404 "calibration of an unknown version"
call GET "/v1/model/calibration?model_version=abc"
expect_problem 422 "calibration of a malformed version"
call GET "/v1/model/calibration?x=1"
expect_problem 422 "calibration with an unknown parameter"
check "the 422 names the parameter" jq -e '[.errors[].path] | index("query.x") != null' <<<"$BODY"
call POST /v1/model/calibration
check "POST is not allowed" test "$STATUS" = 405
finish
