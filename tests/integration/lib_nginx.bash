# nginx in front of smiled on loopback, for tests/integration/nginx.sh and
# tests/bench/nginx_bench.sh: docker/nginx.conf rendered by docker/render_nginx.py into a
# folder of its own (pid, logs, temp paths there, so it runs as root or not), TLS with a
# throw-away certificate from openssl, nginx as a foreground child of the script.
#   source tests/integration/lib_nginx.bash
#   nginx_start DIR [render_nginx.py args: --primary, --replica, ...]
#     sets NGINX_PID, EDGE (https://localhost:PORT), EDGE_HTTP (http://127.0.0.1:PORT),
#     TLS (curl args that verify the certificate); DIR/access.log, DIR/error.log
#   nginx_stop
# Needs SRC (the repository root) and free_port-like NGINX_FREE_PORT (a command).
NGINX=$(command -v nginx || echo /usr/sbin/nginx)
NGINX_PID=""

nginx_start() {
  local dir=$1
  shift
  mkdir -p "$dir"
  openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost \
    -addext "subjectAltName=DNS:localhost" -keyout "$dir/tls.key" -out "$dir/tls.crt" 2>/dev/null
  local http_port https_port user_args=()
  http_port=$($NGINX_FREE_PORT)
  https_port=$($NGINX_FREE_PORT)
  [[ $(id -u) -eq 0 ]] && user_args=(--user root)  # workers as root only when started as root
  /usr/bin/python3 "$SRC/docker/render_nginx.py" --conf "$SRC/docker/nginx.conf" \
    --certs "$dir" --http "127.0.0.1:$http_port" --https "127.0.0.1:$https_port" --prefix "$dir" \
    "${user_args[@]}" "$@" >"$dir/nginx.conf"
  "$NGINX" -t -q -p "$dir" -c "$dir/nginx.conf" -e "$dir/error.log"
  "$NGINX" -p "$dir" -c "$dir/nginx.conf" -e "$dir/error.log" -g 'daemon off;' &
  NGINX_PID=$!
  EDGE="https://localhost:$https_port"
  EDGE_HTTP="http://127.0.0.1:$http_port"
  TLS=(--cacert "$dir/tls.crt" --resolve "localhost:$https_port:127.0.0.1")
  local _
  for _ in $(seq 1 100); do
    curl -fsS -o /dev/null "$EDGE_HTTP/nginx-health" 2>/dev/null && return 0
    kill -0 "$NGINX_PID" 2>/dev/null || break
    sleep 0.1
  done
  echo "nginx did not start:"
  tail -n 20 "$dir/error.log"
  return 1
}

nginx_stop() {
  if [[ -n $NGINX_PID ]] && kill -0 "$NGINX_PID" 2>/dev/null; then
    kill -QUIT "$NGINX_PID" 2>/dev/null || true
    wait "$NGINX_PID" 2>/dev/null || true
  fi
  NGINX_PID=""
}
