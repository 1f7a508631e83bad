# cpmem as a container: `docker compose up` (see docker-compose.yml) runs it on JanusGraph.
FROM rust:1.95-bookworm AS build
# gremlin-client needs native-tls (OpenSSL) to build
RUN apt-get update && apt-get install -y --no-install-recommends libssl-dev pkg-config \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY migrations ./migrations
COPY benches ./benches
RUN cargo build --release --locked --bin cpmem

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends libssl3 ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /var/lib/cpmem cpmem \
    && mkdir -p /var/lib/cpmem && chown cpmem /var/lib/cpmem
COPY --from=build /src/target/release/cpmem /usr/local/bin/cpmem
USER cpmem
WORKDIR /var/lib/cpmem
ENV CPMEM_BIND=0.0.0.0:8080 \
    CPMEM_DATA_DIR=/var/lib/cpmem/data \
    CPMEM_MODEL_DIR=/var/lib/cpmem/models/all-MiniLM-L6-v2
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s --retries=3 CMD curl -fsS http://127.0.0.1:8080/health || exit 1
ENTRYPOINT ["cpmem"]
CMD ["serve"]
