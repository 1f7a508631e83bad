#!/usr/bin/env bash
# A real 3-node Apache Cassandra cluster with a JanusGraph server on it, for development and CI.
#
#   scripts/cluster.sh start [--fresh]  fetch (once), start nodes 1, 2, 3 one after the other, then
#                                       JanusGraph on CQL; wait until every part answers
#                                       (idempotent; --fresh stops everything and wipes the data)
#   scripts/cluster.sh stop             stop JanusGraph, then the nodes (SIGTERM, KILL after 60 s)
#   scripts/cluster.sh status           print each part's state; exit 0 only when all three nodes
#                                       answer CQL and see each other, and JanusGraph answers
#   scripts/cluster.sh kill-node N      kill -9 node N (1..3): a crash
#   scripts/cluster.sh start-node N     start node N again on its data; wait until it answers CQL
#                                       and every node sees it up (UN) again
#   scripts/cluster.sh nodetool N ARGS  nodetool against node N (e.g. `nodetool 1 status`)
#   scripts/cluster.sh fetch            only download the Cassandra and JanusGraph jars
#
# Cassandra 5.0.9 (org.apache.cassandra:cassandra-all from Maven Central, through
# scripts/cluster/pom.xml) on Java 17. Node i listens on 127.0.0.i: storage 7000, CQL 9042;
# JMX on 127.0.0.1:719i; the seed is node 1. JanusGraph 1.1.0 (scripts/janusgraph.sh with
# scripts/cluster/janusgraph-cql.properties.in) on ws://127.0.0.1:8184/gremlin and HTTP POST on
# the same port: keyspace `janusgraph`, SimpleStrategy RF 3, QUORUM reads and writes, strict schema.
#
# Environment:
#   CPMEM_CLUSTER_HOME       run dir: node1..3/ (conf, data, log, pid), janusgraph/
#                            (default ~/.cache/cpmem/cluster)
#   CPMEM_CASSANDRA_HOME     Cassandra jar cache (default ~/.cache/cpmem/cassandra-5.0.9)
#   CPMEM_CLUSTER_HEAP       heap of each node (default 384m), CPMEM_CLUSTER_YOUNG its young
#                            generation (default 96m)
#   CPMEM_CLUSTER_TIMEOUT    seconds to wait for one node to answer (default 180)
#   CPMEM_CLUSTER_JAVA       java for the nodes (default: a Java 17, else 11, else `java`)
#   CPMEM_JANUSGRAPH_PORT    JanusGraph port (default 8184 here: 8182 is janusgraph.sh's own)
#   CPMEM_JANUSGRAPH_HEAP    JanusGraph heap (default 512m here: no storage cache in its JVM)
#   CPMEM_JANUSGRAPH_HOME    JanusGraph jar cache, shared with scripts/janusgraph.sh
set -euo pipefail

C_VERSION=5.0.9
SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
TEMPLATES="$SCRIPT_DIR/cluster"
CLUSTER_HOME="${CPMEM_CLUSTER_HOME:-${HOME}/.cache/cpmem/cluster}"
C_HOME="${CPMEM_CASSANDRA_HOME:-${HOME}/.cache/cpmem/cassandra-${C_VERSION}}"
C_LIB="$C_HOME/lib"
HEAP="${CPMEM_CLUSTER_HEAP:-384m}"
YOUNG="${CPMEM_CLUSTER_YOUNG:-96m}"
TIMEOUT="${CPMEM_CLUSTER_TIMEOUT:-180}"
JG_PORT="${CPMEM_JANUSGRAPH_PORT:-8184}"
JG_HEAP="${CPMEM_JANUSGRAPH_HEAP:-512m}"
JG_RUN_DIR="$CLUSTER_HOME/janusgraph"
NODES=(1 2 3)
CQL_PORT=9042
STORAGE_PORT=7000
JMX_BASE=7190
# One CQL read may wait for the nodes' own 5 s read timeout (a replica that just died).
PROBE_READ_TIMEOUT=8

log() { printf 'cluster.sh: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

node_addr() { echo "127.0.0.$1"; }
node_dir() { echo "$CLUSTER_HOME/node$1"; }
node_jmx() { echo $((JMX_BASE + $1)); }

# ---------------------------------------------------------------------------------------------
# Jars: mvn dependency:copy-dependencies into $C_LIB, once per pom content (as janusgraph.sh).

# shellcheck source=SCRIPTDIR/lib/maven-fetch.sh
source "$SCRIPT_DIR/lib/maven-fetch.sh"
fetch_cassandra() { maven_fetch "$TEMPLATES/pom.xml" "$C_LIB" "Cassandra $C_VERSION"; }

# JanusGraph through its own script: one server yaml, one init script, one jar cache.
jg() {
  CPMEM_JANUSGRAPH_PORT="$JG_PORT" CPMEM_JANUSGRAPH_HOST=127.0.0.1 \
    CPMEM_JANUSGRAPH_RUN_DIR="$JG_RUN_DIR" CPMEM_JANUSGRAPH_HEAP="$JG_HEAP" \
    CPMEM_JANUSGRAPH_FRESH=0 \
    CPMEM_JANUSGRAPH_PROPERTIES_TEMPLATE="$TEMPLATES/janusgraph-cql.properties.in" \
    "$SCRIPT_DIR/janusgraph.sh" "$@" 8>&-
}

cmd_fetch() {
  fetch_cassandra
  jg fetch
}

# ---------------------------------------------------------------------------------------------
# Java: Cassandra 5.0 runs on 11 and 17; prefer 17.

java_major() {
  "$1" -XshowSettings:properties -version 2>&1 \
    | sed -n 's/^ *java\.specification\.version = //p' | head -n1
}

pick_java() {
  if [[ -n "${CPMEM_CLUSTER_JAVA:-}" ]]; then echo "$CPMEM_CLUSTER_JAVA"; return; fi
  local candidates=() c want
  [[ -n "${JAVA_HOME:-}" ]] && candidates+=("$JAVA_HOME/bin/java")
  command -v java >/dev/null && candidates+=("$(command -v java)")
  for c in /usr/lib/jvm/*17*/bin/java /usr/lib/jvm/*11*/bin/java; do
    [[ -x "$c" ]] && candidates+=("$c")
  done
  for want in 17 11; do
    for c in "${candidates[@]}"; do
      [[ -x "$c" && "$(java_major "$c")" == "$want" ]] && { echo "$c"; return; }
    done
  done
  [[ ${#candidates[@]} -gt 0 ]] || die "no java found: install openjdk-17-jre-headless"
  log "warning: no Java 17 or 11 found, using ${candidates[0]} (Cassandra $C_VERSION may fail on it)"
  echo "${candidates[0]}"
}

# Module access Cassandra needs on Java 11+ (the --add-exports/--add-opens of its
# jvm17-server.options): Chronicle, jamm and netty reach into JDK internals.
JPMS_FLAGS=(
  --add-exports java.base/jdk.internal.misc=ALL-UNNAMED
  --add-exports java.base/jdk.internal.ref=ALL-UNNAMED
  --add-exports java.base/sun.nio.ch=ALL-UNNAMED
  --add-exports java.management.rmi/com.sun.jmx.remote.internal.rmi=ALL-UNNAMED
  --add-exports java.rmi/sun.rmi.registry=ALL-UNNAMED
  --add-exports java.rmi/sun.rmi.server=ALL-UNNAMED
  --add-exports java.sql/java.sql=ALL-UNNAMED
  --add-exports java.base/java.lang.ref=ALL-UNNAMED
  --add-exports java.base/jdk.internal.util=ALL-UNNAMED
  --add-exports jdk.unsupported/sun.misc=ALL-UNNAMED
  --add-exports jdk.compiler/com.sun.tools.javac.file=ALL-UNNAMED
  --add-opens java.base/java.lang.module=ALL-UNNAMED
  --add-opens java.base/jdk.internal.loader=ALL-UNNAMED
  --add-opens java.base/jdk.internal.ref=ALL-UNNAMED
  --add-opens java.base/jdk.internal.reflect=ALL-UNNAMED
  --add-opens java.base/jdk.internal.math=ALL-UNNAMED
  --add-opens java.base/jdk.internal.module=ALL-UNNAMED
  --add-opens java.base/jdk.internal.util.jar=ALL-UNNAMED
  --add-opens jdk.management/com.sun.management.internal=ALL-UNNAMED
  --add-opens java.base/sun.nio.ch=ALL-UNNAMED
  --add-opens java.base/java.io=ALL-UNNAMED
  --add-opens java.base/java.nio=ALL-UNNAMED
  --add-opens java.base/java.util.concurrent=ALL-UNNAMED
  --add-opens java.base/java.util=ALL-UNNAMED
  --add-opens java.base/java.util.concurrent.atomic=ALL-UNNAMED
  --add-opens java.base/java.lang=ALL-UNNAMED
  --add-opens java.base/java.math=ALL-UNNAMED
  --add-opens java.base/java.lang.reflect=ALL-UNNAMED
)

# ---------------------------------------------------------------------------------------------
# A CQL probe in bash (native protocol v4 over /dev/tcp): a real request answered by the node,
# without starting a JVM per probe (nodetool costs ~2 s of CPU on a busy 2-core machine) and
# without cqlsh. A TCP connect alone would pass while the node is still joining or wedged.

hex2() { printf '\\x%02x' $(($1 & 255)); }
be16() { hex2 $(($1 >> 8)); hex2 "$1"; }
be32() { hex2 $(($1 >> 24)); hex2 $(($1 >> 16)); hex2 $(($1 >> 8)); hex2 "$1"; }
cql_string() { be16 "${#1}"; printf '%s' "$1"; }       # [string]: ASCII only
cql_long_string() { be32 "${#1}"; printf '%s' "$1"; }  # [long string]

# cql_send STREAM OPCODE BODY: BODY is text with \xHH escapes (printf %b).
cql_send() {
  local len
  len="$(printf '%b' "$3" | wc -c)"
  printf '%b' "\\x04\\x00$(be16 "$1")$(hex2 "$2")$(be32 "$len")$3" >&3
}

# cql_recv: one response frame into R_OP (opcode) and R_BODY (hex, two digits a byte).
cql_recv() {
  local hdr len
  hdr="$(timeout "$PROBE_READ_TIMEOUT" head -c 9 <&3 | od -An -v -tx1 | tr -d ' \n')"
  [[ ${#hdr} -eq 18 ]] || { R_ERR="no answer within ${PROBE_READ_TIMEOUT} s"; return 1; }
  R_OP=$((16#${hdr:8:2}))
  len=$((16#${hdr:10:8}))
  R_BODY=""
  if ((len > 0)); then
    R_BODY="$(timeout "$PROBE_READ_TIMEOUT" head -c "$len" <&3 | od -An -v -tx1 | tr -d ' \n')"
  fi
  [[ ${#R_BODY} -eq $((len * 2)) ]] || { R_ERR="short answer"; return 1; }
}

b_int() { echo $((16#${R_BODY:$(($1 * 2)):8})); }    # [int] at byte offset
b_short() { echo $((16#${R_BODY:$(($1 * 2)):4})); }  # [short] at byte offset
b_text() { # printable text of the bytes at offset, length
  printf '%b' "$(printf '%s' "${R_BODY:$(($1 * 2)):$(($2 * 2))}" | sed 's/../\\x&/g')" | tr -cd '[:print:]'
}

# An ERROR frame's [int code][string message] as text.
cql_error_text() {
  printf 'CQL error 0x%04x: %s' "$(b_int 0)" "$(b_text 6 "$(b_short 4)")"
}

# cql_query STREAM CONSISTENCY QUERY: sets R_ROWS (row count) and R_CELL0 (the first row's first
# cell as text) for a Rows result of simple-typed columns; R_ERR on failure.
cql_query() {
  local body consistency=$2
  body="$(cql_long_string "$3")$(be16 "$consistency")\\x00"
  cql_send "$1" 7 "$body" || { R_ERR="connection lost"; return 1; }
  cql_recv || return 1
  if ((R_OP == 0)); then R_ERR="$(cql_error_text)"; return 1; fi
  ((R_OP == 8)) || { R_ERR="unexpected opcode $R_OP"; return 1; }
  (($(b_int 0) == 2)) || { R_ROWS=0; R_CELL0=""; return 0; } # not Rows
  # Rows metadata: flags, column count, [paging state], [global table spec], column specs.
  local flags cols off=12 i id n
  flags=$(b_int 4); cols=$(b_int 8)
  if ((flags & 2)); then off=$((off + 4 + $(b_int "$off"))); fi
  if ((!(flags & 4))); then
    if ((flags & 1)); then
      for i in 1 2; do off=$((off + 2 + $(b_short "$off"))); done
    fi
    for ((i = 0; i < cols; i++)); do
      if ((!(flags & 1))); then
        off=$((off + 2 + $(b_short "$off"))); off=$((off + 2 + $(b_short "$off")))
      fi
      off=$((off + 2 + $(b_short "$off"))) # column name
      id=$(b_short "$off"); off=$((off + 2))
      ((id > 0 && id < 0x20)) || { R_ERR="column type 0x$id not handled by the probe"; return 1; }
    done
  fi
  R_ROWS=$(b_int "$off"); off=$((off + 4))
  R_CELL0=""
  if ((R_ROWS > 0)); then
    n=$(b_int "$off")
    ((n >= 0 && n < 0x80000000)) && R_CELL0="$(b_text $((off + 4)) "$n")"
  fi
  return 0
}

# probe_node ADDR [full]: prints one line of state; exit 0 when healthy. "full" also asks
# whether the node sees its two peers, and reads at consistency ALL from the RF 3 keyspace
# system_distributed: that read succeeds only when this node, as coordinator, holds all three
# replicas alive (a peer it believes down gives Unavailable, a dead one it has not noticed yet
# a read timeout): the "U" of UN, from each node's own point of view.
probe_node() (
  local addr=$1 mode=${2:-quick} version peers
  { exec 3<>"/dev/tcp/$addr/$CQL_PORT"; } 2>/dev/null || { echo "CQL: connection refused"; return 1; }
  cql_send 1 1 "$(be16 1)$(cql_string CQL_VERSION)$(cql_string 3.0.0)"
  cql_recv || { echo "CQL: $R_ERR"; return 1; }
  if ((R_OP == 0)); then echo "CQL: $(cql_error_text)"; return 1; fi
  ((R_OP == 2)) || { echo "CQL: startup answered with opcode $R_OP"; return 1; }
  cql_query 2 1 "SELECT release_version FROM system.local" || { echo "CQL: $R_ERR"; return 1; }
  version=$R_CELL0
  if [[ "$mode" != full ]]; then echo "CQL ok (Cassandra $version)"; return 0; fi
  cql_query 3 1 "SELECT peer FROM system.peers_v2" || { echo "CQL $version, peers: $R_ERR"; return 1; }
  peers=$R_ROWS
  if ((peers != ${#NODES[@]} - 1)); then
    echo "CQL ok (Cassandra $version), but it knows $peers peers, not $((${#NODES[@]} - 1))"; return 1
  fi
  if ! cql_query 4 5 "SELECT status FROM system_distributed.view_build_status WHERE keyspace_name = 'cpmem' AND view_name = 'probe'"; then
    echo "CQL ok (Cassandra $version), $peers peers, read at ALL failed: $R_ERR"; return 1
  fi
  echo "CQL ok (Cassandra $version), $peers peers, read at ALL ok"
)

# ---------------------------------------------------------------------------------------------
# Node processes.

node_pid() { # prints node N's pid when our process for it is alive
  local f pid
  f="$(node_dir "$1")/cassandra.pid"
  [[ -f "$f" ]] || return 1
  pid="$(cat "$f")"
  [[ -n "$pid" ]] && kill -0 "$pid" 2>/dev/null || return 1
  tr '\0' ' ' <"/proc/$pid/cmdline" 2>/dev/null \
    | grep -q "CassandraDaemon" || return 1
  tr '\0' ' ' <"/proc/$pid/cmdline" 2>/dev/null \
    | grep -q -- "-Dcassandra.storagedir=$(node_dir "$1") " || return 1
  echo "$pid"
}

port_busy() { (exec 3<>"/dev/tcp/$1/$2") 2>/dev/null; }

node_log() { echo "$(node_dir "$1")/cassandra.log"; }

tail_node_log() {
  local f
  f="$(node_log "$1")"
  [[ -f "$f" ]] && { log "last lines of $f:"; tail -n "${2:-40}" "$f" >&2; }
  return 0
}

write_node_conf() { # N
  local dir addr
  dir="$(node_dir "$1")"; addr="$(node_addr "$1")"
  mkdir -p "$dir/conf" "$dir/data" "$dir/commitlog" "$dir/hints" "$dir/saved_caches" "$dir/cdc_raw"
  sed -e "s|@NODE_DIR@|${dir}|g" -e "s|@NODE_ADDR@|${addr}|g" \
    "$TEMPLATES/cassandra.yaml.in" >"$dir/conf/cassandra.yaml"
  cp "$TEMPLATES/logback.xml" "$dir/conf/logback.xml"
}

launch_node() { # N: start the JVM, do not wait
  local n=$1 dir addr jmx java pid
  dir="$(node_dir "$n")"; addr="$(node_addr "$n")"; jmx="$(node_jmx "$n")"
  local p
  for p in "$addr:$CQL_PORT" "$addr:$STORAGE_PORT" "127.0.0.1:$jmx"; do
    if port_busy "${p%:*}" "${p#*:}"; then
      die "node $n: $p is taken by a process this script did not start"
    fi
  done
  write_node_conf "$n"
  java="$(pick_java)"
  log "starting node $n on $addr (heap $HEAP, JMX 127.0.0.1:$jmx, log $(node_log "$n"))"
  printf '==== %s: cluster.sh starts node %s\n' "$(date -Is)" "$n" >>"$(node_log "$n")"
  # Cassandra calls mlockall at start, which faults in every page mapped at that moment: the
  # whole committed heap and the JDK's ~120 MB modules image, for good. It only guards against
  # swapping, which a dev machine without swap never does: a low memlock limit, and for root no
  # CAP_IPC_LOCK (which ignores that limit), make it fail with a warning instead.
  local nolock=()
  if [[ $EUID -eq 0 ]] && command -v setpriv >/dev/null; then nolock=(setpriv --bounding-set -ipc_lock); fi
  # setsid: its own session, so the caller's Ctrl-C or job control does not reach it.
  # 8>&-: the node must not inherit the cluster lock.
  # skip_wait_for_gossip_to_settle=0: a node otherwise polls gossip for >= 5 s until it is
  # stable before serving CQL; start waits for every node's view of the ring itself.
  # ring_delay_ms=5000 (default 30000): how long a restarting node looks for live peers in its
  # shadow gossip round before going on alone (the seed restarting first waited the full 30 s),
  # and the bootstrap waits no node here makes (auto_bootstrap: false).
  # memtable.row_overhead_size=180: what these nodes measure at every start otherwise, by
  # building rows for several CPU-seconds (16 s on a busy 2-core machine).
  # -Xmn: a fixed small young generation keeps the pages G1 cycles through (and so RSS) small.
  (exec 8>&-; ulimit -S -l 64; cd "$dir" && exec setsid nohup "${nolock[@]}" "$java" \
      "-Xms$HEAP" "-Xmx$HEAP" "-Xmn$YOUNG" -Xss256k \
      -XX:+UseG1GC -XX:+ParallelRefProcEnabled -XX:MaxTenuringThreshold=1 -XX:MaxGCPauseMillis=300 \
      -XX:+PerfDisableSharedMem -XX:+ExitOnOutOfMemoryError \
      -Djava.net.preferIPv4Stack=true -Djava.awt.headless=true \
      -Djdk.attach.allowAttachSelf=true -Dio.netty.tryReflectionSetAccessible=true \
      "${JPMS_FLAGS[@]}" \
      "-Dcassandra.config=file://$dir/conf/cassandra.yaml" \
      "-Dcassandra.storagedir=$dir" \
      -Dcassandra-foreground=yes \
      "-Dcassandra.jmx.local.port=$jmx" \
      -Dcassandra.skip_wait_for_gossip_to_settle=0 -Dcassandra.ring_delay_ms=5000 \
      -Dcassandra.memtable.row_overhead_size=180 \
      "-Dlogback.configurationFile=$dir/conf/logback.xml" \
      -cp "$C_LIB/*" org.apache.cassandra.service.CassandraDaemon \
      >>"$(node_log "$n")" 2>&1 </dev/null) &
  pid=$!
  echo "$pid" >"$dir/cassandra.pid"
  # The pid is the subshell's until it has exec'ed java: node_pid checks the command line.
  local i
  for ((i = 0; i < 50; i++)); do
    node_pid "$n" >/dev/null && return 0
    kill -0 "$pid" 2>/dev/null || break
    sleep 0.1
  done
  node_pid "$n" >/dev/null || { tail_node_log "$n" 20; die "node $n did not start (log: $(node_log "$n"))"; }
}

wait_node_cql() { # N: until it answers a CQL query
  local n=$1 t0=$SECONDS pid state
  while ((SECONDS - t0 < TIMEOUT)); do
    if ! pid="$(node_pid "$n")"; then
      rm -f "$(node_dir "$n")/cassandra.pid"
      tail_node_log "$n" 60
      die "node $n exited during start-up (log: $(node_log "$n"))"
    fi
    if state="$(probe_node "$(node_addr "$n")")"; then
      log "node $n answers CQL after $((SECONDS - t0)) s (pid $pid): $state"
      return 0
    fi
    sleep 1
  done
  tail_node_log "$n" 60
  die "node $n (pid $pid) did not answer CQL within ${TIMEOUT} s; still running, stop it with '$0 stop'"
}

# Until every node answers the full probe: each sees both peers and all replicas alive.
wait_ring() {
  local t0=$SECONDS n bad state
  while ((SECONDS - t0 < TIMEOUT)); do
    bad=""
    for n in "${NODES[@]}"; do
      if ! state="$(probe_node "$(node_addr "$n")" full)"; then bad="node $n: $state"; break; fi
    done
    if [[ -z "$bad" ]]; then
      log "ring complete after $((SECONDS - t0)) s: every node sees the other two up"
      return 0
    fi
    sleep 1
  done
  die "the ring did not come together within ${TIMEOUT} s ($bad)"
}

stop_pids() { # label pid...: SIGTERM, wait up to 60 s, then SIGKILL
  local label=$1 t0=$SECONDS pid alive
  shift
  kill -TERM "$@" 2>/dev/null || true
  while :; do
    alive=()
    for pid in "$@"; do kill -0 "$pid" 2>/dev/null && alive+=("$pid"); done
    ((${#alive[@]} == 0)) && break
    if ((SECONDS - t0 >= 60)); then
      log "$label: ${alive[*]} still alive after 60 s, killing"
      kill -KILL "${alive[@]}" 2>/dev/null || true
      sleep 1
      break
    fi
    sleep 0.5
  done
  log "$label stopped after $((SECONDS - t0)) s"
}

# ---------------------------------------------------------------------------------------------
# JanusGraph: janusgraph.sh's own probe only asks whether the graph is open; this one reads from
# the cluster (the instance registry, at QUORUM).

jg_probe() {
  local out
  out="$(curl -sS -m 20 -H 'Content-Type: application/json' \
           -d '{"gremlin":"m = graph.openManagement(); try { m.getOpenInstances().size() } finally { m.rollback() }"}' \
           "http://127.0.0.1:${JG_PORT}/" 2>&1)" || { echo "no answer: $out"; return 1; }
  if [[ "$out" == *'"code":200'* ]]; then echo "answers Gremlin, reads the cluster"; return 0; fi
  echo "answered: ${out:0:300}"
  return 1
}

# ---------------------------------------------------------------------------------------------
# Commands.

take_lock() {
  mkdir -p "$CLUSTER_HOME"
  exec 8>"$CLUSTER_HOME/.lock"
  flock 8 # one start/stop/kill-node/start-node at a time
}

check_node_arg() {
  [[ "${1:-}" =~ ^[1-3]$ ]] || { usage >&2; die "node number must be 1, 2 or 3, not '${1:-}'"; }
}

start_node_if_down() { # N
  if node_pid "$1" >/dev/null; then
    log "node $1 already running (pid $(node_pid "$1"))"
  else
    launch_node "$1"
  fi
  wait_node_cql "$1"
}

cmd_start() {
  local fresh=$1 t0=$SECONDS n
  cmd_fetch
  take_lock
  if [[ "$fresh" == 1 ]]; then
    stop_all
    log "fresh start: wiping the nodes' data and JanusGraph's run dir under $CLUSTER_HOME"
    for n in "${NODES[@]}"; do rm -rf "$(node_dir "$n")"; done
    rm -rf "$JG_RUN_DIR"
  fi
  # One after the other: node 1 is the seed, and a node joins most reliably when the nodes
  # before it already answer.
  for n in "${NODES[@]}"; do start_node_if_down "$n"; done
  wait_ring
  jg start
  local state
  state="$(jg_probe)" || die "JanusGraph runs but does not read from the cluster: $state"
  log "cluster ready after $((SECONDS - t0)) s: CQL on 127.0.0.1-3:$CQL_PORT, ws://127.0.0.1:${JG_PORT}/gremlin"
}

stop_all() { # the lock is held
  jg stop
  local n pid pids=()
  for n in "${NODES[@]}"; do
    if pid="$(node_pid "$n")"; then pids+=("$pid"); log "stopping node $n (pid $pid)"; fi
  done
  if ((${#pids[@]} > 0)); then stop_pids "nodes" "${pids[@]}"; else log "no node running"; fi
  for n in "${NODES[@]}"; do rm -f "$(node_dir "$n")/cassandra.pid"; done
}

cmd_stop() {
  take_lock
  stop_all
}

cmd_status() {
  local n rc=0 pid dir state
  dir="$(mktemp -d)"
  # In parallel: a read at ALL may wait the nodes' 5 s read timeout when a node just died.
  for n in "${NODES[@]}"; do
    (if probe_node "$(node_addr "$n")" full >"$dir/$n" 2>&1; then echo 0; else echo 1; fi >"$dir/$n.rc") &
  done
  wait
  for n in "${NODES[@]}"; do
    if pid="$(node_pid "$n")"; then pid="pid $pid"; else pid="not running"; fi
    echo "node $n $(node_addr "$n"): $pid; $(cat "$dir/$n")"
    [[ "$(cat "$dir/$n.rc")" == 0 ]] || rc=1
  done
  rm -rf "$dir"
  if jg status >/dev/null; then
    if state="$(jg_probe)"; then :; else rc=1; fi
    echo "janusgraph ws://127.0.0.1:${JG_PORT}/gremlin: $state"
  else
    echo "janusgraph ws://127.0.0.1:${JG_PORT}/gremlin: $(jg status)"
    rc=1
  fi
  return "$rc"
}

cmd_kill_node() {
  local n=$1 pid
  take_lock
  if ! pid="$(node_pid "$n")"; then log "node $n is not running"; return 0; fi
  kill -KILL "$pid"
  while kill -0 "$pid" 2>/dev/null; do sleep 0.1; done
  rm -f "$(node_dir "$n")/cassandra.pid"
  log "node $n (pid $pid) killed with SIGKILL"
}

cmd_start_node() {
  local n=$1 t0=$SECONDS
  [[ -f "$(node_dir "$n")/conf/cassandra.yaml" ]] || die "node $n has never run: use '$0 start'"
  fetch_cassandra
  take_lock
  start_node_if_down "$n"
  wait_ring
  log "node $n back in the ring after $((SECONDS - t0)) s"
  nodetool 1 status 2>/dev/null | grep -E '^[UD][NLJM] ' >&2 || true
}

nodetool() { # N ARGS...
  local n=$1 java
  shift
  java="$(pick_java)"
  "$java" -Xmx128m -XX:+UseSerialGC -XX:TieredStopAtLevel=1 "${JPMS_FLAGS[@]}" \
    "-Dlogback.configurationFile=$TEMPLATES/logback.xml" \
    -cp "$C_LIB/*" org.apache.cassandra.tools.NodeTool -h 127.0.0.1 -p "$(node_jmx "$n")" "$@"
}

usage() {
  sed -n '2,32p' "$0" | sed 's/^# \{0,1\}//'
}

main() {
  local cmd="${1:-}" fresh=0
  [[ $# -gt 0 ]] && shift
  case "$cmd" in
    start)
      while [[ $# -gt 0 ]]; do
        case "$1" in
          --fresh) fresh=1 ;;
          *) usage >&2; die "unknown option for start: $1" ;;
        esac
        shift
      done
      cmd_start "$fresh" ;;
    stop) cmd_stop ;;
    status) cmd_status ;;
    kill-node) check_node_arg "${1:-}"; cmd_kill_node "$1" ;;
    start-node) check_node_arg "${1:-}"; cmd_start_node "$1" ;;
    nodetool) check_node_arg "${1:-}"; fetch_cassandra; nodetool "$@" ;;
    fetch) cmd_fetch ;;
    -h|--help|help) usage ;;
    *) usage >&2; exit 2 ;;
  esac
}

main "$@"
