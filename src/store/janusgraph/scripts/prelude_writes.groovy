// Helpers of the scripts that write: sent after prelude.groovy, only with those scripts.
// Sets each non-null value; a null removes the property (an update that clears a field).
setAll = { v, Map props ->
  props.each { k, val ->
    if (val == null) { v.properties(k).each { it.remove() } } else { v.property(k, val) }
  }
  v
}
// JanusGraph checks every query a transaction makes (and every unique property it sets)
// against each vertex the transaction has added so far, so a script that writes many
// vertices looks each thing up once, before its writes, and keeps it: the counter
// (prelude.groovy's findCounter) and the participants below.
// Raises the change counter by n and answers the first of the n numbers: a batch writes it
// once.
reserve = { long n ->
  findCounter()
  // A new namespace's CPs all get their `listed` edges as they are written.
  if (counterVertex == null) { counterVertex = graph.addVertex(T.label, 'counter', 'ns', ns, 'seq', 0L, 'listed_all', true, 'counted', true) }
  def s = counterVertex.value('seq') as long
  counterVertex.property('seq', s + n)
  s + 1L
}
bump = { reserve(1L) }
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
