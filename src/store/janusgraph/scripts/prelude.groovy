// Shared head of every cpmem script. The one binding `p` is a JSON text holding every value
// the script uses (never pasted into the script); the script answers with one JSON text, so
// absent values (null) and number widths never reach the GraphSON layer of the client.
// `p == 'compile-only'`: the store warming the server's script cache at start (nothing runs).
// Every script sends this text with each request, so it holds only what reads need; the
// helpers of writes are in prelude_writes.groovy.
if (p == 'compile-only') { return 'null' }
d = new groovy.json.JsonSlurper().parseText(p)
ns = d.ns
answer = { x -> groovy.json.JsonOutput.toJson(x) }
// A vertex by its server-wide unique id, when it is in this namespace. The namespace is
// checked on the vertex: asked as `has(key, id).has('ns', ns)`, JanusGraph joins the unique
// index with the namespace's index and reads every vertex of the namespace (a CP read took
// 3.5 ms at 209 CPs instead of 1.2 ms, and grows with the namespace).
inNs = { v -> (v != null && v.value('ns') == ns) ? v : null }
byId = { String label, String key, String id -> inNs(g.V().has(label, key, id).tryNext().orElse(null)) }
findCp = { String id -> byId('cp', 'cp_id', id) }
CP_KEYS = ['cp_id', 'status', 'status_reason', 'version', 'created_us', 'updated_us',
           'episode_id', 'content', 'change_seq'] as String[]
cpOut = { v ->
  def m = [:]
  v.properties(CP_KEYS).each { m[it.key()] = it.value() }
  m
}
// The namespace's change counter, raised by every CP write (the change feed's sequence),
// looked up once per script.
counterVertex = null
findCounter = {
  if (counterVertex == null) { counterVertex = g.V().has('counter', 'ns', ns).tryNext().orElse(null) }
}
// The namespace's CP counts by status, on its counter (migration 0009).
COUNT_KEYS = [active: 'active_cps', disabled: 'disabled_cps', pending: 'pending_cps']
countOf = { String status -> counterVertex.property(COUNT_KEYS[status]).orElse(0L) as long }
