# cpmem on JanusGraph. Docker does not run on the development machines; there
# scripts/janusgraph.sh starts the same server from Maven Central instead.
#
#   docker compose up                       JanusGraph (BerkeleyJE + Lucene) and cpmem
#   CPMEM_JANUS_TEMPLATE=cql docker compose --profile cluster up
#                                           three Cassandra nodes, JanusGraph on them (RF 3,
#                                           QUORUM) and two cpmem replicas: what
#                                           scripts/cluster.sh runs without Docker
#
# Set CPMEM_ADMIN_KEY (cpmem_ followed by 43 characters) for a first admin key.
name: cpmem

services:
  janusgraph:
    image: janusgraph/janusgraph:1.1.0
    # In the cluster profile it waits for the Cassandra nodes; without it they do not exist.
    depends_on:
      cassandra-1: {condition: service_healthy, required: false}
      cassandra-2: {condition: service_healthy, required: false}
      cassandra-3: {condition: service_healthy, required: false}
    environment:
      # berkeleyje-lucene (one machine) or cql (the cluster profile's three Cassandra nodes)
      JANUS_PROPS_TEMPLATE: ${CPMEM_JANUS_TEMPLATE:-berkeleyje-lucene}
      # seconds the entrypoint waits for the storage backend before starting
      JANUS_STORAGE_TIMEOUT: "120"
      # strict schema: only what migrations/janusgraph/ declares is accepted
      janusgraph.schema.default: none
      # keeps the unique indexes unique under concurrent writes on BerkeleyJE
      janusgraph.storage.berkeleyje.isolation-level: SERIALIZABLE
      # a write waits up to 5 s (not 500 ms) for a reader's range lock before it is retried
      janusgraph.storage.berkeleyje.ext.je.lock.timeout: "5 s"
      # used by the cql template only: as scripts/cluster/janusgraph-cql.properties.in
      janusgraph.storage.hostname: cassandra-1,cassandra-2,cassandra-3
      janusgraph.storage.cql.replication-strategy-class: SimpleStrategy
      janusgraph.storage.cql.replication-factor: "3"
      janusgraph.storage.cql.read-consistency-level: QUORUM
      janusgraph.storage.cql.write-consistency-level: QUORUM
      janusgraph.storage.cql.local-datacenter: datacenter1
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
      CPMEM_REPLICA_ID: cpmem-a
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

  cassandra-1:
    profiles: ["cluster"]
    # the version scripts/cluster.sh runs
    image: cassandra:5.0.9
    environment:
      CASSANDRA_CLUSTER_NAME: cpmem
      CASSANDRA_SEEDS: cassandra-1
      # SimpleSnitch: one datacenter, "datacenter1" (JanusGraph's local-datacenter)
      CASSANDRA_ENDPOINT_SNITCH: SimpleSnitch
      MAX_HEAP_SIZE: 384M
      HEAP_NEWSIZE: 96M
    volumes:
      - cassandra-1-data:/var/lib/cassandra
    healthcheck:
      test: ["CMD-SHELL", "cqlsh -e 'select release_version from system.local' >/dev/null"]
      interval: 15s
      timeout: 10s
      retries: 20
      start_period: 60s

  cassandra-2:
    profiles: ["cluster"]
    # the version scripts/cluster.sh runs
    image: cassandra:5.0.9
    environment:
      CASSANDRA_CLUSTER_NAME: cpmem
      CASSANDRA_SEEDS: cassandra-1
      # SimpleSnitch: one datacenter, "datacenter1" (JanusGraph's local-datacenter)
      CASSANDRA_ENDPOINT_SNITCH: SimpleSnitch
      MAX_HEAP_SIZE: 384M
      HEAP_NEWSIZE: 96M
    volumes:
      - cassandra-2-data:/var/lib/cassandra
    healthcheck:
      test: ["CMD-SHELL", "cqlsh -e 'select release_version from system.local' >/dev/null"]
      interval: 15s
      timeout: 10s
      retries: 20
      start_period: 60s
    depends_on:
      cassandra-1:
        condition: service_healthy

  cassandra-3:
    profiles: ["cluster"]
    # the version scripts/cluster.sh runs
    image: cassandra:5.0.9
    environment:
      CASSANDRA_CLUSTER_NAME: cpmem
      CASSANDRA_SEEDS: cassandra-1
      # SimpleSnitch: one datacenter, "datacenter1" (JanusGraph's local-datacenter)
      CASSANDRA_ENDPOINT_SNITCH: SimpleSnitch
      MAX_HEAP_SIZE: 384M
      HEAP_NEWSIZE: 96M
    volumes:
      - cassandra-3-data:/var/lib/cassandra
    healthcheck:
      test: ["CMD-SHELL", "cqlsh -e 'select release_version from system.local' >/dev/null"]
      interval: 15s
      timeout: 10s
      retries: 20
      start_period: 60s
    depends_on:
      cassandra-1:
        condition: service_healthy

  # A second replica on the same JanusGraph: both serve ticks; one trains at a time (the
  # training lease), and a schedule fires once per period across them.
  cpmem-b:
    profiles: ["cluster"]
    build: .
    depends_on:
      janusgraph:
        condition: service_healthy
    environment:
      CPMEM_STORE: janusgraph
      CPMEM_JANUSGRAPH_URL: ws://janusgraph:8182/gremlin
      CPMEM_JANUSGRAPH_NAMESPACE: default
      CPMEM_REPLICA_ID: cpmem-b
      CPMEM_BIND: 0.0.0.0:8080
      CPMEM_ADMIN_KEY: ${CPMEM_ADMIN_KEY:-}
      CPMEM_LOG_FORMAT: json
    ports:
      - "127.0.0.1:8081:8080"
    volumes:
      - cpmem-b-data:/var/lib/cpmem
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/ready"]
      interval: 10s
      timeout: 3s
      retries: 5
    restart: unless-stopped

volumes:
  janusgraph-data:
  cpmem-data:
  cpmem-b-data:
  cassandra-1-data:
  cassandra-2-data:
  cassandra-3-data:
