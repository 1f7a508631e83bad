// The namespace's CPs in order, held by the graph: a `listed` edge to each CP from the
// namespace's robot vertex and from the CP's participant, carrying the CP's created_us,
// cp_id, status and change_seq. Vertex-centric indexes on those edges let a listing page
// (oldest first, of one status or all, of one participant or all) and the change feed read
// only their own edges; as queries on the cp vertices they read and sorted every CP of the
// namespace. A new label, so its indexes are enabled at once (an index on an existing label
// needs a reindex).
//
// `listed_all` on a namespace's counter says every CP of the namespace has its edges: the
// store adds the edges of CPs stored before this step when it opens a namespace without it.
m = graph.openManagement()
if (m.containsEdgeLabel('listed') && m.containsPropertyKey('listed_all')) {
  m.rollback()
  return 'present'
}
// Each element only when missing: a step that stopped half-way finishes here.
if (!m.containsEdgeLabel('listed')) {
  listed = m.makeEdgeLabel('listed').multiplicity(org.janusgraph.core.Multiplicity.MULTI).make()
  def k = { String name -> m.getPropertyKey(name) }
  def out = org.apache.tinkerpop.gremlin.structure.Direction.OUT
  def asc = org.apache.tinkerpop.gremlin.process.traversal.Order.asc
  m.buildEdgeIndex(listed, 'listedByCreated', out, asc, k('created_us'), k('cp_id'))
  m.buildEdgeIndex(listed, 'listedByStatus', out, asc, k('status'), k('created_us'), k('cp_id'))
  m.buildEdgeIndex(listed, 'listedBySeq', out, asc, k('change_seq'))
}
if (!m.containsPropertyKey('listed_all')) {
  m.makePropertyKey('listed_all').dataType(Boolean.class).cardinality(org.janusgraph.core.Cardinality.SINGLE).make()
}
m.commit()
'applied'
