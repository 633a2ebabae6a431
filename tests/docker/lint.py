#!/usr/bin/env python3
"""Build-free checks of docker/ (no Docker engine runs on the build machines).

- the Dockerfile's package filters select exactly the build / runtime stages of
  docker/debian-packages.txt (the same list scripts/install-deps.sh reads);
- every COPY source exists in the build context; stages referenced by --from exist;
- the runtime image runs as a non-root USER, has a HEALTHCHECK on /healthz, a VOLUME
  for the database, and an ENTRYPOINT that is the installed binary;
- compose.yaml parses (yamllint) and builds docker/Dockerfile from the repository root.
Exits non-zero naming each problem.
"""
import pathlib
import re
import subprocess
import sys

root = pathlib.Path(__file__).resolve().parents[2]
problems = []


def stage_packages(stage):
    out = []
    for line in (root / "docker/debian-packages.txt").read_text().splitlines():
        fields = line.split()
        if fields and not fields[0].startswith("#") and stage in fields[1:]:
            out.append(fields[0])
    return out


dockerfile = (root / "docker/Dockerfile").read_text()
# Join continuation lines into instructions.
instructions = re.sub(r"\\\n", " ", dockerfile).splitlines()
instructions = [i.strip() for i in instructions if i.strip() and not i.strip().startswith("#")]

stages = [m.group(1) for i in instructions for m in [re.match(r"FROM\s+\S+\s+AS\s+(\S+)", i, re.I)] if m]
if stages != ["build", "runtime"]:
    problems.append(f"expected stages build, runtime; found {stages}")
for i in instructions:
    m = re.match(r"COPY\s+(--from=(\S+)\s+)?(.+)", i)
    if not m:
        continue
    srcs = m.group(3).split()[:-1]
    if m.group(2):
        if m.group(2) not in stages:
            problems.append(f"COPY --from={m.group(2)}: no such stage")
        continue
    for s in srcs:
        if s != "." and not (root / s).exists():
            problems.append(f"COPY source missing from the context: {s}")

for stage in ("build", "runtime"):
    awk = re.search(r"awk '\$1 !~ /\^#/ && / %s/ \{print \$1\}'" % stage, dockerfile)
    if not awk:
        problems.append(f"no package filter for stage {stage}")
    if not stage_packages(stage):
        problems.append(f"stage {stage} selects no packages")

runtime = dockerfile.split("AS runtime", 1)[-1]
user = re.findall(r"^USER\s+(\S+)", runtime, re.M)
if not user or user[-1] in ("root", "0"):
    problems.append("the runtime stage must end as a non-root USER")
if not re.search(r"HEALTHCHECK .*CMD .*?/healthz", re.sub(r"\\\n", " ", runtime)):
    problems.append("no HEALTHCHECK on /healthz")
if "VOLUME" not in runtime:
    problems.append("no VOLUME for the database")
if 'ENTRYPOINT ["/usr/local/bin/smiled"]' not in runtime:
    problems.append("ENTRYPOINT is not the installed smiled binary")
if "curl" not in stage_packages("runtime"):
    problems.append("the HEALTHCHECK uses curl, which the runtime stage does not install")

compose = root / "docker/compose.yaml"
r = subprocess.run(["yamllint", "-d", "{extends: relaxed, rules: {line-length: {max: 100}}}",
                    str(compose)], capture_output=True, text=True)
if r.returncode != 0:
    problems.append("compose.yaml: " + r.stdout.strip())
text = compose.read_text()
if "dockerfile: docker/Dockerfile" not in text or "context: .." not in text:
    problems.append("compose.yaml must build docker/Dockerfile with the repository as context")

for p in problems:
    print("docker lint:", p)
print("docker lint: %d problems" % len(problems))
sys.exit(1 if problems else 0)
