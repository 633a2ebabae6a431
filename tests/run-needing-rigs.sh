#!/bin/sh
# Runs a test that needs the shared rigs; exits 77 (CTest: skipped) with a visible
# SKIPPED line when $SMILED_RIGS_DIR does not exist.
if [ ! -d "${SMILED_RIGS_DIR:-}" ]; then
  echo "SKIPPED: shared rigs not found at '${SMILED_RIGS_DIR:-}' (set SMILED_RIGS_DIR)"
  exit 77
fi
exec "$@"
