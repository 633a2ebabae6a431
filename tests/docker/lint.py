#!/usr/bin/env python3
"""Build-free checks of docker/ (no Docker engine runs on the build machines).

- the Dockerfile's package filters select exactly the build / runtime stages of
  docker/debian-packages.txt (the same list scripts/install-deps.sh reads);
- every COPY source exists in the build context; stages referenced by --from exist;
- the runtime image runs as a non-root USER, has a HEALTHCHECK on /healthz, a VOLUME
  for the database, and an ENTRYPOINT that is the installed binary;
- compose.yaml parses (yamllint) and builds docker/Dockerfile from the repository root;
- the DESIGN §10 topology: one primary, at least two replicas whose --replica-of names the
  primary service, nginx (official image) with docker/nginx.conf mounted; every upstream
  host in nginx.conf is a compose service, every proxy_pass an upstream; the limits smiled
  relies on are set (body size = the server's --max-body-bytes default, client timeouts,
  buffering, rate limit on /v1/smiles, X-Request-Id passed on);
- `nginx -t` accepts nginx.conf (upstream hosts as 127.0.0.1, a throw-away certificate),
  when nginx is installed (skipped otherwise, said so).
Exits non-zero naming each problem.
"""
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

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



def check_topology(services):
    """The primary + replicas + nginx structure of compose.yaml (DESIGN §10)."""
    def command(svc):
        c = svc.get("command") or []
        return c.split() if isinstance(c, str) else [str(x) for x in c]

    smiled = {n: s for n, s in services.items()
              if (s.get("build") or {}).get("dockerfile") == "docker/Dockerfile"}
    replicas = {n: s for n, s in smiled.items() if "--replica-of" in command(s)}
    primaries = [n for n in smiled if n not in replicas]
    if len(primaries) != 1:
        problems.append(f"compose.yaml: expected one primary smiled service, found {primaries}")
    if len(replicas) < 2:
        problems.append(f"compose.yaml: expected at least two replicas, found {sorted(replicas)}")
    for name, svc in replicas.items():
        args = command(svc)
        url = args[args.index("--replica-of") + 1] if args.index("--replica-of") + 1 < len(args) \
            else ""
        m = re.match(r"https?://([^/:]+)(:(\d+))?/?$", url)
        if not m or m.group(1) not in primaries:
            problems.append(f"compose.yaml: {name} --replica-of {url!r} is not the primary service")
        elif (m.group(3) or "80") != "8080":
            problems.append(f"compose.yaml: {name} --replica-of {url!r}: the image listens on 8080")
        if any("smiled-data" in str(v) for v in svc.get("volumes") or []):
            problems.append(f"compose.yaml: replica {name} mounts the database volume")
    for name in primaries:
        if not any(":/var/lib/smiled" in str(v) for v in services[name].get("volumes") or []):
            problems.append(f"compose.yaml: primary {name} keeps its database on no volume")
    proxies = [n for n, s in services.items() if str(s.get("image", "")).startswith("nginx:")]
    if len(proxies) != 1:
        problems.append(f"compose.yaml: expected one nginx service (official image), found {proxies}")
        return
    vols = [str(v) for v in services[proxies[0]].get("volumes") or []]
    if not any(re.match(r"(\./)?nginx\.conf:/etc/nginx/nginx\.conf(:ro)?$", v) for v in vols):
        problems.append("compose.yaml: nginx does not mount ./nginx.conf at /etc/nginx/nginx.conf")
    return vols


def check_nginx(conf, services, nginx_volumes):
    upstreams = set(re.findall(r"^\s*upstream\s+(\S+)\s*\{", conf, re.M))
    hosts = re.findall(r"^\s*server\s+([A-Za-z0-9_.-]+):\d+", conf, re.M)
    if not hosts:
        problems.append("nginx.conf: no upstream servers")
    for h in hosts:
        if h not in services:
            problems.append(f"nginx.conf: upstream host {h} is not a compose service")
    for target in re.findall(r"proxy_pass\s+https?://([^/;\s]+)", conf):
        if target not in upstreams:
            problems.append(f"nginx.conf: proxy_pass to {target}, which is no upstream")
    body = re.search(r"max_body_bytes\s*=\s*(\d+)u?\s*<<\s*(\d+)",
                     (root / "server/config.h").read_text())
    cap_mib = int(body.group(1)) << int(body.group(2)) >> 20 if body else None
    http_level = re.search(r"^  client_max_body_size\s+(\d+)m;", conf, re.M)
    if not http_level or cap_mib is None or int(http_level.group(1)) != cap_mib:
        problems.append(f"nginx.conf: client_max_body_size must be {cap_mib}m, the server's "
                        "--max-body-bytes default")
    for directive in ("client_body_timeout", "client_header_timeout", "proxy_buffering on",
                      "proxy_request_buffering on", "listen 443 ssl",
                      "proxy_set_header X-Request-Id"):
        if not re.search(r"^\s*%s\b" % re.escape(directive), conf, re.M):
            problems.append(f"nginx.conf: no {directive}")
    smiles = re.search(r"location = /v1/smiles \{([^}]*)\}", conf)
    if not smiles or "limit_req " not in smiles.group(1):
        problems.append("nginx.conf: GET /v1/smiles is not rate limited (limit_req)")
    mounts = [m.group(1) for v in nginx_volumes for m in [re.search(r":(/[^:]+)(:ro|:rw)?$", v)]
              if m]
    for path in re.findall(r"^\s*ssl_certificate(?:_key)?\s+(\S+);", conf, re.M):
        if not any(path.startswith(m.rstrip("/") + "/") for m in mounts):
            problems.append(f"nginx.conf: {path} is on no volume mounted into nginx")


def nginx_syntax(conf, services):
    nginx = shutil.which("nginx") or shutil.which("nginx", path="/usr/sbin:/sbin")
    openssl = shutil.which("openssl")
    if not nginx or not openssl:
        print("docker lint: SKIPPED nginx -t (nginx or openssl not installed)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        for name in services:  # the upstream hosts resolve only inside compose
            conf = re.sub(r"(^\s*server\s+)%s:" % re.escape(name), r"\g<1>127.0.0.1:", conf,
                          flags=re.M)
        conf = conf.replace("/etc/nginx/certs/", tmp + "/")
        r = subprocess.run([openssl, "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days",
                            "1", "-subj", "/CN=localhost", "-keyout", tmp + "/tls.key", "-out",
                            tmp + "/tls.crt"], capture_output=True, text=True)
        if r.returncode != 0:
            problems.append("openssl could not make a test certificate: " + r.stderr.strip())
            return
        pathlib.Path(tmp, "nginx.conf").write_text(conf)
        r = subprocess.run([nginx, "-t", "-q", "-c", tmp + "/nginx.conf", "-p", tmp + "/",
                            "-g", "pid %s/nginx.pid;" % tmp], capture_output=True, text=True)
        if r.returncode != 0:
            problems.append("nginx -t: " + (r.stderr or r.stdout).strip())
        else:
            print("docker lint: nginx -t accepts docker/nginx.conf")


try:
    import yaml  # python3-yaml, which yamllint depends on
except ImportError:
    yaml = None
    problems.append("python3-yaml is missing (it comes with yamllint)")
if yaml is not None:
    try:
        doc = yaml.safe_load(text) or {}
    except yaml.YAMLError as e:
        doc = {}
        problems.append(f"compose.yaml does not parse: {e}")
    services = doc.get("services") or {}
    nginx_volumes = check_topology(services)
    conf_path = root / "docker/nginx.conf"
    if not conf_path.exists():
        problems.append("docker/nginx.conf is missing")
    elif nginx_volumes is not None:
        conf = conf_path.read_text()
        check_nginx(conf, services, nginx_volumes)
        nginx_syntax(conf, services)

for p in problems:
    print("docker lint:", p)
print("docker lint: %d problems" % len(problems))
sys.exit(1 if problems else 0)
