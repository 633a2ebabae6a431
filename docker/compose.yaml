# A single smiled instance with its database on a named volume.
#   SMILED_TOKENS="admin:change-me,ingest:change-me-too,client:change-me-three" \
#     docker compose -f docker/compose.yaml up --build
name: smiled
services:
  smiled:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: smiled:latest
    environment:
      SMILED_TOKENS: ${SMILED_TOKENS:?set SMILED_TOKENS to role:token pairs}
      SMILED_DEMO: "${SMILED_DEMO:-false}"
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - smiled-data:/var/lib/smiled
    restart: unless-stopped
    stop_grace_period: 20s
volumes:
  smiled-data:
