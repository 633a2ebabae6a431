#!/usr/bin/env python3
"""Renders docker/nginx.conf for another network: the same locations, limits and error
pages, with the upstream servers, listen ports, certificate folder and log/temp paths
replaced. Used by tests/integration/nginx.sh and tests/bench/nginx_bench.sh (loopback
ports, a throw-away certificate) and by tests/k8s (the Kubernetes Services).

  render_nginx.py --primary HOST:PORT --replica HOST:PORT [--replica HOST:PORT ...]
                  [--certs DIR] [--http LISTEN] [--https LISTEN] [--prefix DIR]
                  [--user NAME] [--extra-server FILE] [--conf docker/nginx.conf]
                  [--configmap NAME] [--without-rate-limit]

--prefix DIR puts the pid file, logs and every temp path under DIR (nginx run as any user
with `nginx -p DIR -c DIR/nginx.conf`); --extra-server FILE adds its text inside the TLS
server block (test-only locations); --without-rate-limit drops the limit_req lines (a
benchmark from one client address measures nginx, not 429s); --configmap NAME wraps the result in a Kubernetes
ConfigMap of that name (key nginx.conf), as docker/k8s/nginx-configmap.yaml is made:
  docker/render_nginx.py --primary smiled-primary:8080 --replica smiled-replica:8080 \
    --configmap smiled-nginx >docker/k8s/nginx-configmap.yaml
The rendered file goes to stdout. Fails, naming it,
when a part it must replace is not found: a change to nginx.conf then shows here at once.
"""
import argparse
import pathlib
import re
import sys


def fail(msg):
    sys.exit("render_nginx: " + msg)


def sub_once(pattern, repl, text, what, flags=re.M):
    new, n = re.subn(pattern, repl, text, flags=flags)
    if n == 0:
        fail(f"{what}: not found in nginx.conf")
    return new


def upstream_block(text, name):
    m = re.search(r"^(\s*upstream\s+%s\s*\{)(.*?)(^\s*\})" % re.escape(name), text, re.M | re.S)
    if not m:
        fail(f"upstream {name}: not found")
    return m


def render(conf, args):
    # smiled_primary: its one server line.
    m = upstream_block(conf, "smiled_primary")
    body = sub_once(r"^(\s*server\s+)\S+?(:\d+)?(\s|;)", r"\g<1>%s\3" % args.primary, m.group(2),
                    "upstream smiled_primary server")
    conf = conf[:m.start(2)] + body + conf[m.end(2):]
    # smiled_generation: one line per replica (with the parameters of the first one), the
    # primary as backup.
    m = upstream_block(conf, "smiled_generation")
    lines = m.group(2).splitlines(keepends=True)
    replica_lines = [l for l in lines if re.match(r"\s*server\s", l) and "backup" not in l]
    backup_lines = [l for l in lines if re.match(r"\s*server\s", l) and "backup" in l]
    if not replica_lines or len(backup_lines) != 1:
        fail("upstream smiled_generation: expected replica servers and one backup")
    template = replica_lines[0]
    new_lines = []
    for l in lines:
        if l is replica_lines[0]:
            for r in args.replica:
                new_lines.append(re.sub(r"(server\s+)\S+?(:\d+)?(\s|;)", r"\g<1>%s\3" % r, template,
                                        count=1))
        elif l in replica_lines:
            continue
        elif l is backup_lines[0]:
            new_lines.append(re.sub(r"(server\s+)\S+?(:\d+)?(\s|;)", r"\g<1>%s\3" % args.primary,
                                    l, count=1))
        else:
            new_lines.append(l)
    conf = conf[:m.start(2)] + "".join(new_lines) + conf[m.end(2):]

    if args.certs:
        conf = sub_once(r"/etc/nginx/certs/", args.certs.rstrip("/") + "/", conf,
                        "certificate paths")
    if args.http:
        conf = sub_once(r"^(\s*listen\s+)80;", r"\g<1>%s;" % args.http, conf, "listen 80")
    if args.https:
        conf = sub_once(r"^(\s*listen\s+)443 ssl;", r"\g<1>%s ssl;" % args.https, conf,
                        "listen 443 ssl")
    if args.prefix:
        p = args.prefix.rstrip("/")
        conf = sub_once(r"^error_log\s+\S+", "error_log %s/error.log" % p, conf, "error_log")
        conf = sub_once(r"^(\s*access_log\s+)/dev/stdout", r"\g<1>%s/access.log" % p, conf,
                        "access_log /dev/stdout")
        temps = "".join("  %s_temp_path %s/%s_temp;\n" % (t, p, t)
                        for t in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"))
        conf = sub_once(r"^http\s*\{\n", "http {\n" + temps, conf, "http block")
        conf = "pid %s/nginx.pid;\n" % p + conf
    if args.without_rate_limit:
        conf = sub_once(r"^\s*limit_req\s+zone=.*\n", "", conf, "limit_req")
    if args.user:
        conf = "user %s;\n" % args.user + conf
    if args.extra_server:
        extra = pathlib.Path(args.extra_server).read_text()
        conf = sub_once(r"^(\s*listen\s+\S+\s+ssl;\n)", lambda mm: mm.group(1) + extra, conf,
                        "TLS server block")
    return conf


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conf", default=str(pathlib.Path(__file__).with_name("nginx.conf")))
    ap.add_argument("--primary", required=True, help="HOST:PORT of the primary")
    ap.add_argument("--replica", action="append", required=True, help="HOST:PORT of a replica")
    ap.add_argument("--certs", help="folder of tls.crt and tls.key")
    ap.add_argument("--http", help="listen address of the clear-text server (e.g. 127.0.0.1:8080)")
    ap.add_argument("--https", help="listen address of the TLS server")
    ap.add_argument("--prefix", help="folder for pid, logs and temp paths")
    ap.add_argument("--user", help="user the workers run as (when started as root)")
    ap.add_argument("--extra-server", help="file of directives added to the TLS server block")
    ap.add_argument("--without-rate-limit", action="store_true", help="drop the limit_req lines")
    ap.add_argument("--configmap", help="wrap the result in a Kubernetes ConfigMap of this name")
    args = ap.parse_args()
    conf = render(pathlib.Path(args.conf).read_text(), args)
    if args.configmap:
        conf = configmap(args.configmap, conf)
    sys.stdout.write(conf)


def configmap(name, conf):
    """A ConfigMap manifest holding `conf` as the key nginx.conf (a YAML literal block)."""
    if any(line != line.rstrip() for line in conf.splitlines()):
        fail("trailing white space would break the YAML literal block")
    body = "".join(("    " + line).rstrip() + "\n" for line in conf.splitlines())
    return ("# Generated from docker/nginx.conf by docker/render_nginx.py (see its --configmap);\n"
            "# tests/k8s checks that it is current. Do not edit by hand.\n"
            "apiVersion: v1\nkind: ConfigMap\nmetadata:\n  name: %s\n"
            "  labels:\n    app.kubernetes.io/name: smiled\n"
            "    app.kubernetes.io/component: nginx\n"
            "data:\n  nginx.conf: |\n%s" % (name, body))


if __name__ == "__main__":
    main()
