// The namespace's CPs in order, held by the graph: a `listed` edge to each CP from the
// namespace's robot vertex and from the CP's participant, carrying the CP's created_us,
// cp_id, status and change_seq. Vertex-centric indexes on those edges let a listing page
// (oldest first, of one status or all, of one participant or all) and the change feed read
// only their own edges; as queries on the cp vertices they read and sorted every CP of the
// namespace. A new label, so its indexes are enabled at once (an index on an existing label
// needs a reindex).
//
// The edges of CPs stored before this step are added here, 2,000 CPs per run: the step
// answers 'more' until every CP has its edges, and the runner runs it again.
m = graph.openManagement()
labelExisted = m.containsEdgeLabel('listed')
if (labelExisted) {
  m.rollback()
} else {
  listed = m.makeEdgeLabel('listed').multiplicity(org.janusgraph.core.Multiplicity.MULTI).make()
  def k = { String name -> m.getPropertyKey(name) }
  def out = org.apache.tinkerpop.gremlin.structure.Direction.OUT
  def asc = org.apache.tinkerpop.gremlin.process.traversal.Order.asc
  m.buildEdgeIndex(listed, 'listedByCreated', out, asc, k('created_us'), k('cp_id'))
  m.buildEdgeIndex(listed, 'listedByStatus', out, asc, k('status'), k('created_us'), k('cp_id'))
  m.buildEdgeIndex(listed, 'listedBySeq', out, asc, k('change_seq'))
  m.commit()
}

BATCH = 2000
todo = g.V().hasLabel('cp').where(__.not(__.inE('listed'))).limit(BATCH).toList()
todo.each { cp ->
  def props = ['created_us', 'cp_id', 'status', 'change_seq'].collectMany { [it, cp.value(it)] }
  cp.vertices(org.apache.tinkerpop.gremlin.structure.Direction.IN, 'has_cp').each { from ->
    from.addEdge('listed', cp, *props)
  }
}
graph.tx().commit()
if (todo.size() == BATCH) { return 'more' }
labelExisted && todo.isEmpty() ? 'present' : 'applied'
