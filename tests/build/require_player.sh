#!/bin/sh
# require_player.sh CMAKE SRC BIN: the build.require_player test (tests/CMakeLists.txt).
# Configuring with SMILED_REQUIRE_PLAYER=ON and no three.js must fail and say how to fix it;
# the same configure with the option OFF must succeed (the player page then says so).
set -u
cmake=$1 src=$2 bin=$3
rm -rf "$bin"
common="-DSMILED_BUILD_TESTS=OFF -DSMILED_BUILD_BENCH=OFF -DSMILED_THREE_DIR=$bin/no-three"
# shellcheck disable=SC2086
if "$cmake" -S "$src" -B "$bin/on" $common -DSMILED_REQUIRE_PLAYER=ON >"$bin.on.log" 2>&1; then
  echo "FAIL: the configure succeeded without three.js although SMILED_REQUIRE_PLAYER=ON"
  exit 1
fi
if ! grep -q "three.js is not installed at" "$bin.on.log" || ! grep -q "SMILED_REQUIRE_PLAYER is ON" "$bin.on.log"; then
  echo "FAIL: the configure failed, but not for three.js:"
  cat "$bin.on.log"
  exit 1
fi
# shellcheck disable=SC2086
if ! "$cmake" -S "$src" -B "$bin/off" $common -DSMILED_REQUIRE_PLAYER=OFF >"$bin.off.log" 2>&1; then
  echo "FAIL: the configure without the option failed:"
  cat "$bin.off.log"
  exit 1
fi
grep -q "three.js is not installed at" "$bin.off.log" || {
  echo "FAIL: no warning that the player is built without three.js"
  exit 1
}
echo "ok: missing three.js fails the configure with SMILED_REQUIRE_PLAYER=ON, warns without"
rm -rf "$bin"
