#!/usr/bin/env bash
# A real JanusGraph server for development and CI, without Docker.
#
#   scripts/janusgraph.sh start [--fresh]   fetch (once), configure, start, wait until a Gremlin query answers
#   scripts/janusgraph.sh stop              stop it cleanly and wait for it to exit
#   scripts/janusgraph.sh status            exit 0 when it runs and answers, 1 otherwise
#   scripts/janusgraph.sh fetch             only download the jars into the cache
#
# JanusGraph 1.1.0 (TinkerPop 3.7.3) with BerkeleyJE storage (scripts/cluster.sh runs it on CQL),
# from Maven Central through the pom in scripts/janusgraph/pom.xml. Gremlin Server on
# ws://HOST:PORT/gremlin (GraphSON v3 with the JanusGraph IoRegistry) and HTTP POST on the same port.
#
# Environment:
#   CPMEM_JANUSGRAPH_HOME     jar cache            (default ~/.cache/cpmem/janusgraph-1.1.0)
#   CPMEM_JANUSGRAPH_PORT     port                 (default 8182)
#   CPMEM_JANUSGRAPH_HOST     bind address         (default 127.0.0.1)
#   CPMEM_JANUSGRAPH_RUN_DIR  conf, data, log, pid (default $CPMEM_JANUSGRAPH_HOME/run-$PORT)
#   CPMEM_JANUSGRAPH_FRESH=1  wipe the data dir on start (same as start --fresh)
#   CPMEM_JANUSGRAPH_HEAP     -Xmx value           (default 1g)
#   CPMEM_JANUSGRAPH_TIMEOUT  seconds to wait for the first answer (default 180)
#   CPMEM_JANUSGRAPH_JAVA     java binary to use   (default: a Java 17, else 11, else `java`)
#   CPMEM_JANUSGRAPH_PROPERTIES_TEMPLATE  graph properties template (default: BerkeleyJE,
#                             scripts/janusgraph/janusgraph.properties.in; scripts/cluster.sh
#                             passes its CQL one)
set -euo pipefail

JG_VERSION=1.1.0
SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
TEMPLATES="$SCRIPT_DIR/janusgraph"
PROPERTIES_TEMPLATE="${CPMEM_JANUSGRAPH_PROPERTIES_TEMPLATE:-$TEMPLATES/janusgraph.properties.in}"
HOME_DIR="${CPMEM_JANUSGRAPH_HOME:-${HOME}/.cache/cpmem/janusgraph-${JG_VERSION}}"
PORT="${CPMEM_JANUSGRAPH_PORT:-8182}"
HOST="${CPMEM_JANUSGRAPH_HOST:-127.0.0.1}"
RUN_DIR="${CPMEM_JANUSGRAPH_RUN_DIR:-${HOME_DIR}/run-${PORT}}"
HEAP="${CPMEM_JANUSGRAPH_HEAP:-1g}"
TIMEOUT="${CPMEM_JANUSGRAPH_TIMEOUT:-180}"
FRESH="${CPMEM_JANUSGRAPH_FRESH:-0}"
LIB_DIR="$HOME_DIR/lib"
CONF_DIR="$RUN_DIR/conf"
DATA_DIR="$RUN_DIR/data"
PID_FILE="$RUN_DIR/janusgraph.pid"
LOG_FILE="$RUN_DIR/janusgraph.log"

log() { printf 'janusgraph.sh: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

# ---------------------------------------------------------------------------------------------
# Jars: mvn dependency:copy-dependencies into $LIB_DIR, once per pom content.

# shellcheck source=SCRIPTDIR/lib/maven-fetch.sh
source "$SCRIPT_DIR/lib/maven-fetch.sh"
fetch() { maven_fetch "$TEMPLATES/pom.xml" "$LIB_DIR" "JanusGraph $JG_VERSION server"; }

# ---------------------------------------------------------------------------------------------
# Java: Gremlin Server 3.7 runs on 11 and 17; prefer 17, never a newer one when 17 exists.

java_major() {
  "$1" -XshowSettings:properties -version 2>&1 \
    | sed -n 's/^ *java\.specification\.version = //p' | head -n1
}

pick_java() {
  if [[ -n "${CPMEM_JANUSGRAPH_JAVA:-}" ]]; then echo "$CPMEM_JANUSGRAPH_JAVA"; return; fi
  local candidates=() c
  [[ -n "${JAVA_HOME:-}" ]] && candidates+=("$JAVA_HOME/bin/java")
  command -v java >/dev/null && candidates+=("$(command -v java)")
  for c in /usr/lib/jvm/*17*/bin/java /usr/lib/jvm/*11*/bin/java; do
    [[ -x "$c" ]] && candidates+=("$c")
  done
  local want
  for want in 17 11; do
    for c in "${candidates[@]}"; do
      [[ -x "$c" && "$(java_major "$c")" == "$want" ]] && { echo "$c"; return; }
    done
  done
  [[ ${#candidates[@]} -gt 0 ]] || die "no java found: install openjdk-17-jre-headless"
  log "warning: no Java 17 or 11 found, using ${candidates[0]} (JanusGraph 1.1.0 may fail on it)"
  echo "${candidates[0]}"
}

# ---------------------------------------------------------------------------------------------
# Configuration: render the templates into $CONF_DIR.

render() { # template output
  sed -e "s|@HOST@|${HOST}|g" -e "s|@PORT@|${PORT}|g" \
      -e "s|@CONF_DIR@|${CONF_DIR}|g" -e "s|@DATA_DIR@|${DATA_DIR}|g" "$1" >"$2"
}

write_conf() {
  mkdir -p "$CONF_DIR" "$DATA_DIR"
  render "$TEMPLATES/janusgraph-server.yaml.in" "$CONF_DIR/janusgraph-server.yaml"
  render "$PROPERTIES_TEMPLATE" "$CONF_DIR/janusgraph.properties"
  cp "$TEMPLATES/init.groovy" "$CONF_DIR/init.groovy"
  cp "$TEMPLATES/log4j2.xml" "$CONF_DIR/log4j2.xml"
}

# ---------------------------------------------------------------------------------------------
# Process state.

our_pid() { # prints the pid when our server process is alive
  [[ -f "$PID_FILE" ]] || return 1
  local pid
  pid="$(cat "$PID_FILE")"
  [[ -n "$pid" ]] && kill -0 "$pid" 2>/dev/null || return 1
  tr '\0' ' ' <"/proc/$pid/cmdline" 2>/dev/null | grep -q 'JanusGraphServer' || return 1
  echo "$pid"
}

# A real Gremlin query over HTTP: the graph is open and `g` is bound.
probe() {
  local out
  out="$(curl -sS -m 10 -H 'Content-Type: application/json' \
           -d '{"gremlin":"g.inject(graph.isOpen()).next()"}' "http://${HOST}:${PORT}/" 2>/dev/null)" || return 1
  [[ "$out" == *'"code":200'* && "$out" == *'"@value":[true]'* ]]
}

port_busy() { (exec 3<>"/dev/tcp/${HOST}/${PORT}") 2>/dev/null; }

tail_log() { [[ -f "$LOG_FILE" ]] && { log "last lines of $LOG_FILE:"; tail -n "${1:-40}" "$LOG_FILE" >&2; }; return 0; }

# ---------------------------------------------------------------------------------------------
# Commands.

cmd_start() {
  mkdir -p "$RUN_DIR"
  exec 9>"$RUN_DIR/.lock"
  flock 9 # one start/stop at a time for this run dir
  local pid
  if pid="$(our_pid)"; then
    if probe; then
      log "already running (pid $pid) on ws://${HOST}:${PORT}/gremlin"
      return 0
    fi
    log "pid $pid runs but does not answer yet; waiting for it"
    wait_ready "$pid"
    return 0
  fi
  if port_busy; then
    die "port $PORT on $HOST is taken by a process this script did not start; set CPMEM_JANUSGRAPH_PORT"
  fi
  fetch
  if [[ "$FRESH" == 1 ]]; then
    log "fresh start: wiping $DATA_DIR"
    rm -rf "$DATA_DIR"
  fi
  write_conf
  local java
  java="$(pick_java)"
  log "starting JanusGraph $JG_VERSION with $java (Java $(java_major "$java")), data in $DATA_DIR"
  : >"$LOG_FILE"
  # setsid: its own session, so the caller's Ctrl-C or job control does not reach it.
  # 9>&-: the server must not inherit the start/stop lock.
  (exec 9>&-; cd "$RUN_DIR" && exec setsid nohup "$java" -Xms256m "-Xmx${HEAP}" \
      -XX:+UseG1GC -Djava.awt.headless=true \
      "-Dlog4j.configurationFile=$CONF_DIR/log4j2.xml" \
      -cp "$LIB_DIR/*" org.janusgraph.graphdb.server.JanusGraphServer \
      "$CONF_DIR/janusgraph-server.yaml" >>"$LOG_FILE" 2>&1 </dev/null) &
  pid=$!
  echo "$pid" >"$PID_FILE"
  wait_ready "$pid"
}

wait_ready() { # pid
  local pid=$1 t0=$SECONDS
  while ((SECONDS - t0 < TIMEOUT)); do
    if ! kill -0 "$pid" 2>/dev/null; then
      rm -f "$PID_FILE"
      tail_log 60
      die "JanusGraph exited during start-up (log: $LOG_FILE)"
    fi
    if probe; then
      log "ready after $((SECONDS - t0)) s: ws://${HOST}:${PORT}/gremlin (pid $pid, log $LOG_FILE)"
      return 0
    fi
    sleep 1
  done
  tail_log 60
  die "JanusGraph (pid $pid) did not answer a Gremlin query within ${TIMEOUT} s; still running, stop it with '$0 stop'"
}

cmd_stop() {
  mkdir -p "$RUN_DIR"
  exec 9>"$RUN_DIR/.lock"
  flock 9
  local pid
  if ! pid="$(our_pid)"; then
    rm -f "$PID_FILE"
    log "not running"
    return 0
  fi
  log "stopping pid $pid"
  kill -TERM "$pid" 2>/dev/null || true
  local t0=$SECONDS
  while kill -0 "$pid" 2>/dev/null; do
    if ((SECONDS - t0 >= 60)); then
      log "pid $pid still alive after 60 s, killing it"
      kill -KILL "$pid" 2>/dev/null || true
      sleep 1
      break
    fi
    sleep 0.5
  done
  rm -f "$PID_FILE"
  log "stopped after $((SECONDS - t0)) s"
}

cmd_status() {
  local pid
  if pid="$(our_pid)"; then
    if probe; then
      echo "running: pid $pid, ws://${HOST}:${PORT}/gremlin, run dir $RUN_DIR"
      return 0
    fi
    echo "starting or not answering: pid $pid, port $PORT (log $LOG_FILE)"
    return 1
  fi
  echo "not running (port $PORT, run dir $RUN_DIR)"
  return 1
}

usage() {
  sed -n '2,24p' "$0" | sed 's/^# \{0,1\}//'
}

main() {
  local cmd="${1:-}"
  [[ $# -gt 0 ]] && shift
  case "$cmd" in
    start)
      while [[ $# -gt 0 ]]; do
        case "$1" in
          --fresh) FRESH=1 ;;
          *) usage >&2; die "unknown option for start: $1" ;;
        esac
        shift
      done
      cmd_start ;;
    stop) cmd_stop ;;
    status) cmd_status ;;
    fetch) fetch ;;
    -h|--help|help) usage ;;
    *) usage >&2; exit 2 ;;
  esac
}

main "$@"
