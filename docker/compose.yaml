# DESIGN §10: one primary (owns SQLite and ingest), two stateless replicas (serve
# generation from the primary's published model snapshots), nginx in front (TLS, body
# limits, slow-client buffering, rate limits; docker/nginx.conf).
#
#   mkdir -p docker/certs && openssl req -x509 -newkey rsa:2048 -nodes -days 365 \
#     -subj /CN=localhost -keyout docker/certs/tls.key -out docker/certs/tls.crt
#   SMILED_TOKENS="admin:change-me,ingest:change-me-too,client:change-me-three" \
#     docker compose -f docker/compose.yaml up --build
#   curl -k -H 'Authorization: Bearer change-me-three' \
#     'https://localhost:8443/v1/smiles?level=High&count=3&seed=42'
#
# The certificate and key are read from ${SMILED_CERTS_DIR:-./certs} (relative to this
# file), mounted read-only at /etc/nginx/certs as tls.crt and tls.key.
name: smiled

x-smiled-image: &smiled-image
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: smiled:latest

x-replica: &replica
  <<: *smiled-image
  # A replica opens no database and writes nothing: a read-only root file system.
  command: ["serve", "--replica-of", "http://primary:8080", "--replica-poll", "5"]
  environment:
    SMILED_TOKENS: ${SMILED_TOKENS:?set SMILED_TOKENS to role:token pairs}
    SMILED_REPLICA_TOKEN: ${SMILED_REPLICA_TOKEN:-}
  read_only: true
  tmpfs:
    - /tmp
  healthcheck:
    test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/readyz"]
    interval: 10s
    timeout: 3s
    start_period: 20s
    retries: 3
  depends_on:
    primary:
      condition: service_healthy
  restart: unless-stopped
  stop_grace_period: 20s

services:
  primary:
    <<: *smiled-image
    command: ["serve"]
    environment:
      SMILED_TOKENS: ${SMILED_TOKENS:?set SMILED_TOKENS to role:token pairs}
      SMILED_DEMO: "${SMILED_DEMO:-false}"
    volumes:
      - smiled-data:/var/lib/smiled
    restart: unless-stopped
    stop_grace_period: 20s

  replica1: *replica
  replica2: *replica

  nginx:
    image: nginx:1.26
    ports:
      - "8443:443"
      - "8080:80"
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro
      - ${SMILED_CERTS_DIR:-./certs}:/etc/nginx/certs:ro
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1/nginx-health"]
      interval: 10s
      timeout: 3s
      retries: 3
    depends_on:
      primary:
        condition: service_healthy
      replica1:
        condition: service_started
      replica2:
        condition: service_started
    restart: unless-stopped

volumes:
  smiled-data:
