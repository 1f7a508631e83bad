# cpmem on JanusGraph. Docker does not run on the development machines; there
# scripts/janusgraph.sh starts the same server from Maven Central instead.
#
#   docker compose up                       JanusGraph (BerkeleyJE + Lucene) and cpmem
#   CPMEM_JANUS_TEMPLATE=cql-es docker compose --profile cluster up
#                                           JanusGraph on Cassandra + Elasticsearch, for
#                                           more than one machine
#
# Set CPMEM_ADMIN_KEY (cpmem_ followed by 43 characters) for a first admin key.
name: cpmem

services:
  janusgraph:
    image: janusgraph/janusgraph:1.1.0
    environment:
      # berkeleyje (one machine) or cql-es (the cluster profile's Cassandra + Elasticsearch)
      JANUS_PROPS_TEMPLATE: ${CPMEM_JANUS_TEMPLATE:-berkeleyje-lucene}
      # seconds the entrypoint waits for the storage backend before starting
      JANUS_STORAGE_TIMEOUT: "120"
      # strict schema: only what migrations/janusgraph/ declares is accepted
      janusgraph.schema.default: none
      # keeps the unique indexes unique under concurrent writes on BerkeleyJE
      janusgraph.storage.berkeleyje.isolation-level: SERIALIZABLE
      # used by the cql-es template only
      janusgraph.storage.hostname: cassandra
      janusgraph.index.search.hostname: elasticsearch
    ports:
      - "127.0.0.1:8182:8182"
    volumes:
      - janusgraph-data:/var/lib/janusgraph
    healthcheck:
      # the image's own check: a Gremlin Console connects and runs a query
      test: ["CMD", "bin/gremlin.sh", "-e", "scripts/remote-connect.groovy"]
      interval: 15s
      timeout: 60s
      retries: 8
      start_period: 60s

  cpmem:
    build: .
    depends_on:
      janusgraph:
        condition: service_healthy
    environment:
      CPMEM_STORE: janusgraph
      CPMEM_JANUSGRAPH_URL: ws://janusgraph:8182/gremlin
      CPMEM_JANUSGRAPH_NAMESPACE: default
      CPMEM_BIND: 0.0.0.0:8080
      CPMEM_ADMIN_KEY: ${CPMEM_ADMIN_KEY:-}
      CPMEM_LOG_FORMAT: json
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - cpmem-data:/var/lib/cpmem
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/ready"]
      interval: 10s
      timeout: 3s
      retries: 5
    restart: unless-stopped

  cassandra:
    profiles: ["cluster"]
    image: cassandra:4.1.7
    environment:
      MAX_HEAP_SIZE: 1G
      HEAP_NEWSIZE: 256M
    volumes:
      - cassandra-data:/var/lib/cassandra
    healthcheck:
      test: ["CMD-SHELL", "cqlsh -e 'describe keyspaces' >/dev/null"]
      interval: 15s
      timeout: 10s
      retries: 20
      start_period: 60s

  elasticsearch:
    profiles: ["cluster"]
    image: docker.elastic.co/elasticsearch/elasticsearch:8.15.3
    environment:
      discovery.type: single-node
      xpack.security.enabled: "false"
      ES_JAVA_OPTS: -Xms512m -Xmx512m
    volumes:
      - elasticsearch-data:/usr/share/elasticsearch/data
    healthcheck:
      test: ["CMD-SHELL", "curl -fsS http://127.0.0.1:9200/_cluster/health >/dev/null"]
      interval: 10s
      timeout: 5s
      retries: 30

volumes:
  janusgraph-data:
  cpmem-data:
  cassandra-data:
  elasticsearch-data:
