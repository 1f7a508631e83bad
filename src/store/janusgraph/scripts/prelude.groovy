// Shared head of every cpmem script. The one binding `p` is a JSON text holding every value
// the script uses (never pasted into the script); the script answers with one JSON text, so
// absent values (null) and number widths never reach the GraphSON layer of the client.
// `p == 'compile-only'`: the store warming the server's script cache at start (nothing runs).
if (p == 'compile-only') { return 'null' }
d = new groovy.json.JsonSlurper().parseText(p)
ns = d.ns
answer = { x -> groovy.json.JsonOutput.toJson(x) }
// Sets each non-null value; a null removes the property (an update that clears a field).
setAll = { v, Map props ->
  props.each { k, val ->
    if (val == null) { v.properties(k).each { it.remove() } } else { v.property(k, val) }
  }
  v
}
// The namespace's change counter, raised by every CP write (the change feed's sequence).
bump = {
  def c = g.V().has('counter', 'ns', ns).tryNext().orElse(null)
  if (c == null) { c = graph.addVertex(T.label, 'counter', 'ns', ns, 'seq', 0L) }
  def s = (c.value('seq') as long) + 1L
  c.property('seq', s)
  s
}
audit = { Map a -> setAll(graph.addVertex(T.label, 'audit', 'ns', ns), a) }
findCp = { String id -> g.V().has('cp', 'cp_id', id).has('ns', ns).tryNext().orElse(null) }
CP_KEYS = ['cp_id', 'status', 'status_reason', 'version', 'created_us', 'updated_us',
           'episode_id', 'content', 'change_seq'] as String[]
cpOut = { v ->
  def m = [:]
  v.properties(CP_KEYS).each { m[it.key()] = it.value() }
  m
}
// The paper's graph of one CP: situation vertex, one vertex per action, has_*_k edges.
writeGraph = { cp, Map gf ->
  def sit = setAll(graph.addVertex(T.label, 'situation', 'ns', ns), gf.situation)
  cp.addEdge('has_situation', sit)
  gf.steps.each { st ->
    ['human', 'robot'].each { side ->
      def a = st[side]
      if (a != null) {
        def v = setAll(graph.addVertex(T.label, side + '_action', 'ns', ns, 'step', st.k as int), a)
        sit.addEdge('has_' + side + '_action_' + st.k, v)
      }
    }
  }
  if (gf.participant != null) {
    def who = g.V().has('participant', 'ns', ns).has('name', gf.participant).tryNext().orElse(null)
    if (who == null) { who = graph.addVertex(T.label, 'participant', 'ns', ns, 'name', gf.participant) }
    who.addEdge('has_cp', cp)
  }
}
dropGraph = { cp ->
  g.V(cp).out('has_situation').out().drop().iterate()
  g.V(cp).out('has_situation').drop().iterate()
  g.V(cp).inE('has_cp').where(__.outV().hasLabel('participant')).drop().iterate()
}
