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
// JanusGraph checks every query a transaction makes (and every unique property it sets)
// against each vertex the transaction has added so far, so a script that writes many
// vertices looks each thing up once, before its writes, and keeps it here.
// The namespace's change counter, raised by every CP write (the change feed's sequence).
counterVertex = null
findCounter = {
  if (counterVertex == null) { counterVertex = g.V().has('counter', 'ns', ns).tryNext().orElse(null) }
}
// Raises it by n and answers the first of the n numbers: a batch writes it once.
reserve = { long n ->
  findCounter()
  // A new namespace's CPs all get their `listed` edges as they are written.
  if (counterVertex == null) { counterVertex = graph.addVertex(T.label, 'counter', 'ns', ns, 'seq', 0L, 'listed_all', true, 'counted', true) }
  def s = counterVertex.value('seq') as long
  counterVertex.property('seq', s + n)
  s + 1L
}
bump = { reserve(1L) }
// The namespace's CP counts by status, on its counter (migration 0009).
COUNT_KEYS = [active: 'active_cps', disabled: 'disabled_cps', pending: 'pending_cps']
countOf = { String status -> counterVertex.property(COUNT_KEYS[status]).orElse(0L) as long }
// Moves the counts by `deltas` (status -> CPs more or fewer). Call after bump(), whose lock
// orders the counts' writers too. A namespace not yet `counted` is left as it is: recount()
// sets its counts from the edges.
moveCounts = { Map deltas ->
  if (counterVertex == null || !counterVertex.property('counted').isPresent()) { return }
  deltas.each { status, n ->
    if (n != 0) { counterVertex.property(COUNT_KEYS[status], countOf(status) + (n as long)) }
  }
}
// A CP's status went from `was` to `becomes` (null: it did not exist, or no longer does).
tally = { String was, String becomes ->
  if (was != becomes) { moveCounts([(was): -1, (becomes): 1].findAll { it.key != null }) }
}
recount = {
  def robot = g.V().has('robot', 'ns', ns).tryNext().orElse(null)
  COUNT_KEYS.each { status, k ->
    counterVertex.property(k, robot == null ? 0L : g.V(robot).outE('listed').has('status', status).count().next())
  }
  counterVertex.property('counted', true)
}
// The namespace's participant vertices by name, looked up (or added) once per script.
participants = [:]
findParticipants = { Collection names ->
  def wanted = names.findAll { it != null && !participants.containsKey(it) }.unique()
  if (!wanted.isEmpty()) {
    g.V().has('participant', 'ns', ns).has('name', within(wanted)).toList().each { participants[it.value('name')] = it }
  }
}
participantNamed = { String name ->
  findParticipants([name])
  if (!participants.containsKey(name)) {
    participants[name] = graph.addVertex(T.label, 'participant', 'ns', ns, 'name', name)
  }
  participants[name]
}
audit = { Map a -> setAll(graph.addVertex(T.label, 'audit', 'ns', ns), a) }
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
    participantNamed(gf.participant).addEdge('has_cp', cp)
  }
}
// A CP's `listed` edges, from the robot and from its participant (every `has_cp` source),
// carry the properties the listing and the change feed find CPs by (migration 0008): call
// after every write that changes them or the participant.
relist = { cp ->
  cp.edges(Direction.IN, 'listed').each { it.remove() }
  def props = ['created_us', 'cp_id', 'status', 'change_seq'].collectMany { [it, cp.value(it)] }
  cp.vertices(Direction.IN, 'has_cp').each { from -> from.addEdge('listed', cp, *props) }
}
dropGraph = { cp ->
  g.V(cp).out('has_situation').out().drop().iterate()
  g.V(cp).out('has_situation').drop().iterate()
  g.V(cp).inE('has_cp').where(__.outV().hasLabel('participant')).drop().iterate()
}
