#!/usr/bin/env bash
# smiled's two set-up commands (README):
#   scripts/dev.sh run    install what is missing, build (Release), start `smiled serve --demo`
#                         on 127.0.0.1:8080 with the built-in simulated survey
#   scripts/dev.sh test   install what is missing, build, run every test: unit, server,
#                         integration, browser, fuzz, format, and the unit tests again under
#                         AddressSanitizer + UndefinedBehaviorSanitizer. Exits non-zero on
#                         any failure and ends with the line "N passed, N failed".
# Environment: JOBS (parallel build jobs, default: cores), SMILED_RIGS_DIR (shared rigs),
# and every SMILED_* flag of `smiled serve` for `run`.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
jobs=${JOBS:-$(nproc)}
cmd=${1:-}

configure() {  # configure <dir> <cmake args...>
  local dir=$1
  shift
  cmake -S "$root" -B "$dir" -DCMAKE_BUILD_TYPE=Release -DSMILED_REQUIRE_PLAYER=ON "$@" \
    >"$dir.configure.log" 2>&1 || {
    cat "$dir.configure.log"
    return 1
  }
}

case "$cmd" in
  run)
    shift
    "$root/scripts/install-deps.sh" build runtime
    mkdir -p build
    configure build/release -DSMILED_BUILD_TESTS=OFF -DSMILED_BUILD_BENCH=OFF
    cmake --build build/release --target smiled -j "$jobs"
    mkdir -p var
    exec build/release/server/smiled serve --demo --bind "${SMILED_BIND:-127.0.0.1}" \
      --port "${SMILED_PORT:-8080}" --db "${SMILED_DB:-$root/var/smiled.db}" "$@"
    ;;
  test)
    "$root/scripts/install-deps.sh" build runtime test
    mkdir -p build
    total_pass=0
    total_fail=0
    status=0
    run_ctest() {  # run_ctest <build dir> <ctest args...>
      local dir=$1
      shift
      local log="$dir.ctest.log"
      set +e
      (cd "$dir" && ctest --output-on-failure --timeout 900 "$@") 2>&1 | tee "$log"
      local rc=${PIPESTATUS[0]}
      set -e
      local line
      line=$(grep -E 'tests passed, [0-9]+ tests failed out of [0-9]+' "$log" | tail -n 1 || true)
      if [[ $line =~ ([0-9]+)\ tests\ failed\ out\ of\ ([0-9]+) ]]; then
        local failed=${BASH_REMATCH[1]} all=${BASH_REMATCH[2]}
        local skipped
        skipped=$(grep -cE '\*\*\*Skipped|Not Run' "$log" || true)
        total_fail=$((total_fail + failed))
        total_pass=$((total_pass + all - failed - skipped))
      fi
      [[ $rc -eq 0 ]] || status=1
    }
    echo "== Release build: all tests"
    configure build/release
    cmake --build build/release -j "$jobs"
    run_ctest build/release -j "$jobs"
    echo "== ASan+UBSan build: unit tests"
    # -O1 -g1 (line tables for the sanitizers' stack traces) compiles in half the time of
    # RelWithDebInfo's -O2 -g; only the two unit-test executables are built.
    configure build/asan -DSMILED_SANITIZE=ON -DSMILED_BUILD_BENCH=OFF \
      -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG"
    cmake --build build/asan --target core_tests server_tests -j "$jobs"
    ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
      run_ctest build/asan -L unit -j "$jobs"
    echo "tests: $total_pass passed, $total_fail failed"
    exit $status
    ;;
  *)
    echo "usage: scripts/dev.sh run|test" >&2
    exit 2
    ;;
esac
