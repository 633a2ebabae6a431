#!/usr/bin/env bash
# The adaptive survey against the sweep on the simulator (DESIGN §12): for each policy
# (sweep; adaptive with each acquisition rule) and seed, `smiled simulate --policy` runs the
# whole survey loop in-process (simulated raters answer what survey/next hands out, retrain
# every BENCH_RETRAIN responses) and measures the served model at each checkpoint: per level,
# the true precision of the default calibrated call (region = pvl at c = 0.9, against the
# simulator's truth function), its variety and mean confidence. Prints every run, then a table
# of the means over seeds (policy × N × level). The sweep also runs to 10,000, the size of
# the report's survey: the goal is adaptive at 4,000 >= sweep at 10,000 at every level.
#   SMILED_BIN=build/dev/server/smiled bash tests/bench/adaptive_bench.sh
# Environment: BENCH_SEEDS (default "1 2 3"), BENCH_N (default "1000 2000 4000 8000"),
# BENCH_POLICIES (default "sweep adaptive:misclassification adaptive:straddle"),
# BENCH_RETRAIN (default 500), BENCH_SAMPLES (fidelity samples, default 2000),
# BENCH_JOBS (runs at once, default 1). Not a CTest test: it prints figures.
set -euo pipefail

: "${SMILED_BIN:?SMILED_BIN must name the smiled executable}"
SEEDS=${BENCH_SEEDS:-1 2 3}
NS=${BENCH_N:-1000 2000 4000 8000}
POLICIES=${BENCH_POLICIES:-sweep adaptive:misclassification adaptive:straddle}
RETRAIN=${BENCH_RETRAIN:-500}
SAMPLES=${BENCH_SAMPLES:-2000}
JOBS=${BENCH_JOBS:-1}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/smiled-adaptive-bench.XXXXXX")
trap 'rm -rf "$WORK"' EXIT

max_n=0
for n in $NS; do ((n > max_n)) && max_n=$n; done

run() {  # run POLICY[:RULE] SEED
  local policy=${1%%:*} rule=misclassification marks=${NS// /,} total=$max_n
  [[ $1 == *:* ]] && rule=${1#*:}
  if [[ $policy == sweep ]]; then
    marks="$marks,10000"
    ((total < 10000)) && total=10000
  fi
  local start=$SECONDS
  "$SMILED_BIN" simulate --policy "$policy" --adaptive-rule "$rule" --seed "$2" \
    --responses "$total" --checkpoints "$marks" --retrain-every "$RETRAIN" \
    --samples "$SAMPLES" >"$WORK/run-${1/:/-}-$2.txt"
  echo "# $1 seed $2: $((SECONDS - start)) s" >>"$WORK/run-${1/:/-}-$2.txt"
}

for p in $POLICIES; do
  for s in $SEEDS; do
    while (($(jobs -rp | wc -l) >= JOBS)); do wait -n; done
    run "$p" "$s" &
  done
done
wait

for f in "$WORK"/run-*.txt; do
  echo "== $(basename "$f" .txt)"
  cat "$f"
done

echo
echo "== means over seeds ($SEEDS): true precision / variety / mean confidence of the default call"
python3 - "$WORK" <<'PY'
import collections, glob, os, re, sys
rows = collections.defaultdict(list)  # (policy, n, level) -> [(tp, var, conf)]
for path in sorted(glob.glob(os.path.join(sys.argv[1], "run-*.txt"))):
    policy = re.match(r"run-(.*)-\d+\.txt", os.path.basename(path)).group(1)
    n = None
    for line in open(path):
        m = re.match(r"policy=\S+ responses=(\d+)", line)
        if m:
            n = int(m.group(1))
            continue
        m = re.match(r"\s+(\S+)\s+true_precision=(\S+) variety=(\S+) mean_confidence=(\S+)", line)
        if m and n is not None:
            rows[(policy, n, m.group(1))].append(tuple(float(x) for x in m.groups()[1:]))
        elif n is not None and re.match(r"\s+(\S+)\s+empty region", line):
            rows[(policy, n, line.split()[0])].append((float("nan"),) * 3)
levels = ["None", "Low", "Medium", "High"]
print(f"{'policy':<28} {'N':>6} " + " ".join(f"{l:>22}" for l in levels))
for policy, n in sorted({(p, n) for p, n, _ in rows}, key=lambda k: (k[0], k[1])):
    cells = []
    for l in levels:
        v = rows.get((policy, n, l))
        if not v:
            cells.append(f"{'-':>22}")
            continue
        mean = [sum(x[i] for x in v) / len(v) for i in range(3)]
        cells.append(f"{mean[0]:.3f}/{mean[1]:.3f}/{mean[2]:.3f} ({len(v)})".rjust(22))
    print(f"{policy:<28} {n:>6} " + " ".join(cells))
PY
