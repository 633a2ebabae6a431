#!/bin/sh
# run-fuzz.sh SRC BUILD CLANGXX [SECONDS]: the fuzz.run CTest test (register.cmake).
# Configures BUILD as a clang build with SMILED_BUILD_FUZZ=ON, builds only the fuzz targets
# (their libraries instrumented with -fsanitize=fuzzer-no-link,address,undefined), then
# runs each target SECONDS over its committed corpus. Exit 77 (skipped) when the toolchain
# cannot build libFuzzer binaries; non-zero on any build failure or crash.
set -eu
src=$1 bin=$2 cxx=$3 secs=${4:-20}
jobs=${SMILED_FUZZ_JOBS:-2}
mkdir -p "$bin"
printf 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }\n' \
  >"$bin/probe.cpp"
if ! "$cxx" -fsanitize=fuzzer,address,undefined "$bin/probe.cpp" -o "$bin/probe" 2>"$bin/probe.log"; then
  echo "fuzz.run: $cxx cannot link -fsanitize=fuzzer (libclang-rt-dev missing?): skipped"
  cat "$bin/probe.log"
  exit 77
fi
cmake -S "$src" -B "$bin" -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" -DSMILED_BUILD_FUZZ=ON -DSMILED_BUILD_TESTS=ON \
  -DSMILED_BUILD_BENCH=OFF -DSMILED_SANITIZE=OFF -DSMILED_WERROR=OFF \
  -DSMILED_FUZZ_SECONDS="$secs" >"$bin/configure.log" 2>&1 || { cat "$bin/configure.log"; exit 1; }
cmake --build "$bin" --target smiled_fuzz -j "$jobs"
rm -rf "$bin/fuzz-work"
rc=0
ctest --test-dir "$bin" -L '^fuzz$' --output-on-failure || rc=$?
# One line a target: executions, rate and new corpus units (from libFuzzer's final stats).
awk '/^[0-9]+\/[0-9]+ Test: / { t = $3 }
     /^stat::number_of_executed_units:/ { n[t] = $2 }
     /^stat::average_exec_per_sec:/ { r[t] = $2 }
     /^stat::new_units_added:/ { u[t] = $2; print "fuzz.run: " t ": " n[t] " executions, " \
       r[t] "/s, " u[t] " new units" }' "$bin/Testing/Temporary/LastTest.log" || true
exit "$rc"
