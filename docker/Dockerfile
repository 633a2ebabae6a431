# syntax=docker/dockerfile:1
# smiled image: multi-stage on Debian 12 (bookworm). Both stages install their packages
# from docker/debian-packages.txt, the one list the build scripts and CI read too.

FROM debian:bookworm AS build
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
WORKDIR /src
COPY docker/debian-packages.txt docker/debian-packages.txt
RUN apt-get update \
 && awk '$1 !~ /^#/ && / build/ {print $1}' docker/debian-packages.txt \
    | xargs apt-get install -y --no-install-recommends \
 && rm -rf /var/lib/apt/lists/*
COPY . .
# three.js for the player page (server/web/package-lock.json), embedded by the build: the
# image's only npm step, from the committed lock; node itself stays out of the runtime stage.
RUN apt-get update \
 && apt-get install -y --no-install-recommends nodejs npm \
 && rm -rf /var/lib/apt/lists/* \
 && (cd server/web && npm ci --ignore-scripts --no-audit --no-fund)
RUN cmake -S . -B /build -DCMAKE_BUILD_TYPE=Release -DSMILED_BUILD_TESTS=OFF \
          -DSMILED_BUILD_BENCH=OFF -DSMILED_REQUIRE_PLAYER=ON \
 && cmake --build /build --target smiled -j "$(nproc)" \
 && strip /build/server/smiled

FROM debian:bookworm AS runtime
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
COPY docker/debian-packages.txt /tmp/debian-packages.txt
RUN apt-get update \
 && awk '$1 !~ /^#/ && / runtime/ {print $1}' /tmp/debian-packages.txt \
    | xargs apt-get install -y --no-install-recommends \
 && rm -rf /var/lib/apt/lists/* /tmp/debian-packages.txt \
 && useradd --system --uid 10001 --home-dir /var/lib/smiled --create-home smiled
COPY --from=build /build/server/smiled /usr/local/bin/smiled
USER smiled
WORKDIR /var/lib/smiled
VOLUME ["/var/lib/smiled"]
ENV SMILED_DB=/var/lib/smiled/smiled.db \
    SMILED_BIND=0.0.0.0 \
    SMILED_PORT=8080 \
    SMILED_LOG_FORMAT=json
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
# Bound to 0.0.0.0 the server refuses to start without tokens: pass SMILED_TOKENS
# ("admin:...,ingest:...,client:...") or SMILED_TOKENS_FILE.
ENTRYPOINT ["/usr/local/bin/smiled"]
CMD ["serve"]
