#!/bin/sh
# Fails listing every C++ file of the repository that clang-format would change.
# Usage: scripts/check-format.sh [clang-format] (from the repository root)
cf=${1:-clang-format}
bad=0
for f in $(git ls-files '*.cpp' '*.h' '*.hpp' '*.cc' 2>/dev/null || find core server tests -name '*.cpp' -o -name '*.h'); do
  [ -f "$f" ] || continue
  if ! "$cf" --dry-run --Werror "$f" >/dev/null 2>&1; then
    echo "not formatted: $f (run: $cf -i $f)"
    bad=1
  fi
done
[ $bad -eq 0 ] && echo "format: all files formatted"
exit $bad
