# Generated from docker/nginx.conf by docker/render_nginx.py (see its --configmap);
# tests/k8s checks that it is current. Do not edit by hand.
apiVersion: v1
kind: ConfigMap
metadata:
  name: smiled-nginx
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: nginx
data:
  nginx.conf: |
    # nginx in front of smiled (DESIGN §9, §10), for docker/compose.yaml (official nginx image,
    # mounted at /etc/nginx/nginx.conf). TLS terminates here; the certificate and key come from
    # the volume mounted at /etc/nginx/certs (tls.crt, tls.key).
    #
    # Routing: generation and model reads (GET /v1/smiles, POST /v1/solve, /v1/predict,
    # GET /v1/model, /v1/model/versions/{v}, /v1/model/tradeoff, /v1/model/calibration,
    # /v1/render.svg) are balanced over the replicas, with the primary as the backup; the rig
    # runtime calls (GET /v1/rigs/{id}/smiles and /animations, POST /v1/rigs/{id}/solve) too, handed to the
    # primary when a replica answers 421 (a replica build that does not serve them yet);
    # everything else (ingest, faces, survey, rig registration and listing, retrain, the
    # version list, web pages) goes to the primary, which owns SQLite. A replica answers 421
    # on primary-only routes, so a mistake here shows at once.
    #
    # Idempotent calls are retried on the next replica when one is down (proxy_next_upstream:
    # connection errors, timeouts, 502/503); every error nginx itself answers (413, 429, 502,
    # 503, 504) is application/problem+json like smiled's own, never nginx's HTML page.
    # tests/integration/nginx.sh runs this file (rendered by docker/render_nginx.py) in front
    # of a real primary and two replicas.
    worker_processes auto;
    error_log /dev/stderr warn;

    events {
      worker_connections 1024;
    }

    http {
      default_type application/octet-stream;
      # Which upstream answered and with what: "10.0.0.2:8080, 10.0.0.3:8080" and "502, 200"
      # when a call was retried on the next one; " : " after an internal redirect (the 421
      # hand-over to the primary).
      log_format smiled '$remote_addr "$request" $status $body_bytes_sent '
                        'rid=$smiled_request_id upstream="$upstream_addr" '
                        'ustatus="$upstream_status" rt=$request_time';
      access_log /dev/stdout smiled;
      server_tokens off;
      sendfile on;
      tcp_nodelay on;

      # Slow clients are nginx's problem, not a smiled worker's: whole request bodies are
      # read before they are forwarded, answers are buffered (DESIGN §9).
      client_header_timeout 10s;
      client_body_timeout 10s;
      send_timeout 10s;
      keepalive_timeout 30s;
      large_client_header_buffers 4 8k;
      # The server's caps: 8 MiB for rig uploads and inline solves (--max-body-bytes), about
      # 1 MiB for a batch of responses (see the location); smiled checks them again exactly.
      client_max_body_size 8m;
      client_body_buffer_size 128k;
      proxy_request_buffering on;
      proxy_buffering on;
      proxy_buffers 16 16k;
      proxy_busy_buffers_size 32k;
      proxy_http_version 1.1;
      proxy_connect_timeout 2s;
      proxy_send_timeout 15s;
      proxy_read_timeout 30s;

      # X-Request-Id: the client's, else nginx's own; smiled echoes a valid one.
      map $http_x_request_id $smiled_request_id {
        default $http_x_request_id;
        "" $request_id;
      }
      proxy_set_header Host $host;
      proxy_set_header Connection "";
      proxy_set_header X-Request-Id $smiled_request_id;
      proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
      proxy_set_header X-Forwarded-Proto $scheme;

      # Generation is cheap but not free: per client address, bursts allowed.
      limit_req_zone $binary_remote_addr zone=smiled_generation:10m rate=50r/s;
      limit_req_status 429;

      upstream smiled_primary {
        server smiled-primary:8080;
        keepalive 16;
      }

      upstream smiled_generation {
        server smiled-replica:8080 max_fails=3 fail_timeout=10s;
        server smiled-primary:8080 backup;
        keepalive 32;
      }

      server {
        listen 80;
        # The compose healthcheck; nothing else is served in clear text.
        location = /nginx-health {
          access_log off;
          default_type text/plain;
          return 200 "ok\n";
        }
        location / {
          return 308 https://$host$request_uri;
        }
      }

      server {
        listen 443 ssl;
        ssl_certificate /etc/nginx/certs/tls.crt;
        ssl_certificate_key /etc/nginx/certs/tls.key;
        ssl_protocols TLSv1.2 TLSv1.3;
        ssl_session_cache shared:smiled_tls:10m;
        ssl_session_timeout 1h;

        # Errors nginx answers itself are problem+json (DESIGN §6) and carry the request id.
        error_page 413 @nginx_413;
        error_page 429 @nginx_429;
        error_page 502 @nginx_502;
        error_page 503 @nginx_503;
        error_page 504 @nginx_504;
        location @nginx_413 {
          default_type application/problem+json;
          add_header X-Request-Id $smiled_request_id always;
          return 413 '{"type":"about:blank","title":"Content Too Large","status":413,"detail":"the request body is larger than this route accepts","errors":[]}\n';
        }
        location @nginx_429 {
          default_type application/problem+json;
          add_header X-Request-Id $smiled_request_id always;
          add_header Retry-After 1 always;
          return 429 '{"type":"about:blank","title":"Too Many Requests","status":429,"detail":"rate limit of this client address exceeded; retry later","errors":[]}\n';
        }
        location @nginx_502 {
          default_type application/problem+json;
          add_header X-Request-Id $smiled_request_id always;
          return 502 '{"type":"about:blank","title":"Bad Gateway","status":502,"detail":"no smiled instance answered","errors":[]}\n';
        }
        location @nginx_503 {
          default_type application/problem+json;
          add_header X-Request-Id $smiled_request_id always;
          add_header Retry-After 1 always;
          return 503 '{"type":"about:blank","title":"Service Unavailable","status":503,"detail":"the service is unavailable; retry later","errors":[]}\n';
        }
        location @nginx_504 {
          default_type application/problem+json;
          add_header X-Request-Id $smiled_request_id always;
          return 504 '{"type":"about:blank","title":"Gateway Timeout","status":504,"detail":"the smiled instance did not answer in time","errors":[]}\n';
        }

        # Prometheus scrapes each instance on the internal network, not through here.
        location = /metrics {
          return 404;
        }

        # --- generation and model reads: the replicas (a replica without a model yet answers
        # 503: try the next one)
        location = /v1/smiles {
          limit_req zone=smiled_generation burst=100 nodelay;
          proxy_next_upstream error timeout http_502 http_503;
          proxy_pass http://smiled_generation;
        }
        location = /v1/solve {
          limit_req zone=smiled_generation burst=100 nodelay;
          # A solve changes nothing: safe to retry elsewhere.
          proxy_next_upstream error timeout http_502 http_503 non_idempotent;
          proxy_pass http://smiled_generation;
        }
        location = /v1/predict {
          limit_req zone=smiled_generation burst=100 nodelay;
          # A prediction (GET or POST) changes nothing.
          proxy_next_upstream error timeout http_502 http_503 non_idempotent;
          proxy_pass http://smiled_generation;
        }
        # The runtime calls of a game. A replica that does not serve rigs answers 421: the
        # call goes to the primary (smiled's own 503, e.g. no model yet, passes through).
        location ~ ^/v1/rigs/[^/]+/(smiles|animations|solve)$ {
          limit_req zone=smiled_generation burst=100 nodelay;
          proxy_next_upstream error timeout http_502 http_503 non_idempotent;
          proxy_intercept_errors on;
          error_page 421 = @rig_primary;
          error_page 413 @nginx_413;
          error_page 429 @nginx_429;
          error_page 502 @nginx_502;
          error_page 504 @nginx_504;
          proxy_pass http://smiled_generation;
        }
        location @rig_primary {
          proxy_pass http://smiled_primary;
        }
        location = /v1/model/tradeoff {
          limit_req zone=smiled_generation burst=20 nodelay;
          proxy_next_upstream error timeout http_502 http_503;
          proxy_pass http://smiled_generation;
        }
        location ~ ^/v1/model(/versions/[0-9]+|/calibration)?$ {
          proxy_next_upstream error timeout http_502 http_503;
          proxy_pass http://smiled_generation;
        }
        location = /v1/render.svg {
          limit_req zone=smiled_generation burst=100 nodelay;
          proxy_next_upstream error timeout http_502 http_503;
          proxy_pass http://smiled_generation;
        }

        # --- ingest: the primary, with the batch cap (1000 responses of at most 1 KiB)
        location = /v1/responses {
          client_max_body_size 1m;
          proxy_pass http://smiled_primary;
        }
        # Training can take a while.
        location = /v1/model/retrain {
          proxy_read_timeout 120s;
          proxy_pass http://smiled_primary;
        }
        # Faces, survey, rigs, the version list, web pages, health: the primary.
        location / {
          proxy_pass http://smiled_primary;
        }
      }
    }
