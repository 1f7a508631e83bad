# shellcheck shell=bash
# Sourced by scripts/janusgraph.sh and scripts/cluster.sh (which define `log` and `die`).
#
#   maven_fetch POM LIB_DIR WHAT
#
# Copies POM's runtime dependencies from Maven Central into LIB_DIR with
# `mvn dependency:copy-dependencies`, once per POM content: LIB_DIR/.complete holds the
# POM's SHA-256, and a fetch with the same POM is a no-op. The jars land in a temporary dir
# first, so an interrupted fetch never leaves a half-filled LIB_DIR.

maven_fetch() {
  local pom=$1 lib=$2 what=$3 stamp
  stamp="$(sha256sum "$pom" | cut -d' ' -f1)"
  if [[ -f "$lib/.complete" && "$(cat "$lib/.complete")" == "$stamp" ]]; then
    return 0
  fi
  command -v mvn >/dev/null || die "mvn not found: install Maven (apt-get install maven)"
  mkdir -p "$(dirname "$lib")"
  local build
  build="$(mktemp -d "$(dirname "$lib")/fetch.XXXXXX")"
  cp "$pom" "$build/pom.xml"
  log "fetching $what jars from Maven Central into $lib (once)"
  local t0=$SECONDS
  if ! (cd "$build" && mvn -q -B dependency:copy-dependencies \
          -DincludeScope=runtime -DoutputDirectory="$build/lib" >"$build/mvn.log" 2>&1); then
    tail -n 40 "$build/mvn.log" >&2 || true
    die "mvn dependency:copy-dependencies failed (full log: $build/mvn.log)"
  fi
  echo "$stamp" >"$build/lib/.complete"
  rm -rf "$lib"
  mv "$build/lib" "$lib"
  rm -rf "$build"
  log "fetched $(find "$lib" -name '*.jar' | wc -l) jars in $((SECONDS - t0)) s"
}
